"""Stable-Baselines3 on the natively batched vector env: :class:`SB3VecEnvAdapter`.

```python
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor
from rr_env.sb3 import SB3VecEnvAdapter, make_sb3_vec_env

venv = VecMonitor(make_sb3_vec_env("RRPassiveElbow-v0", num_envs=64, seed=0))
PPO("MlpPolicy", venv, n_steps=64).learn(100_000)
```

SB3's semantics: ``reset()`` returns only the observations (reset infos in ``reset_infos``) and uses the seeds of
``seed()`` and the options of ``set_options()`` once; ``step_wait()`` returns ``(obs, rewards float32, dones,
infos)`` with one info dict per sub-env, a finished sub-env being reset in the same step, its last observation
in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` (always False here: episodes end
by termination at t = T).  The final step's ``final_error``, ``success`` and ``integration_failed`` and the
``energy`` are in the info dicts as in :class:`rr_env.envs.RRArmEnv`.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from rr_env.vector import RRArmVectorEnv

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


class SB3VecEnvAdapter(VecEnv):
    """An SB3 ``VecEnv`` over an :class:`RRArmVectorEnv` created with ``autoreset_mode=AutoresetMode.SAME_STEP``.

    ``get_attr``/``set_attr``/``env_method`` act on the one batched env: ``get_attr(name)`` returns its attribute
    once per requested index, ``set_attr`` requires all indices, ``env_method`` calls the method once per index.
    """

    def __init__(self, venv: RRArmVectorEnv) -> None:
        if not isinstance(venv, RRArmVectorEnv):
            raise ValueError(f"venv must be an rr_env.vector.RRArmVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                "SB3VecEnvAdapter needs an RRArmVectorEnv with autoreset_mode=AutoresetMode.SAME_STEP "
                f"(SB3 resets finished envs in the same step), got {venv.autoreset_mode}"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.metadata = {"render_modes": ["rgb_array"] if venv.render_mode else [], "render_fps": 30}

    # ----------------------------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seed = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = None
        if any(self._options):
            tasks = [o.get("task") for o in self._options]
            unknown = {k for o in self._options for k in o} - {"task"}
            if unknown:
                raise ValueError(f"options may only contain 'task', got {sorted(unknown)}")
            if any(t is None for t in tasks):
                raise ValueError("set_options: give a task to every sub-env (or to none)")
            options = {"tasks": tasks}
        obs, info = self.venv.reset(seed=seed, options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"energy": 0.0} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        energy = info["energy"]
        infos: list[dict[str, Any]] = [{"energy": float(e), "TimeLimit.truncated": False} for e in energy.tolist()]
        if dones.any():
            fin = info["final_info"]
            for i in np.flatnonzero(dones).tolist():
                d = infos[i]
                d["terminal_observation"] = info["final_obs"][i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["energy"] = float(fin["energy"][i])
                d["final_error"] = fin["final_error"][i].copy()
                d["success"] = bool(fin["success"][i])
                d["integration_failed"] = bool(fin["integration_failed"][i])
                self.reset_infos[i] = {"energy": 0.0}
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ----------------------------------------------------------------------------------------------------
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if len(list(self._get_indices(indices))) != self.num_envs:
            raise ValueError("set_attr acts on the whole batched env; pass indices=None")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


def make_sb3_vec_env(
    env_id: str = "RRPassiveElbow-v0",
    num_envs: int = 8,
    seed: int | None = None,
    max_torque: float | None = None,
) -> SB3VecEnvAdapter:
    """``SB3VecEnvAdapter(gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", autoreset_mode=SAME_STEP))``.

    ``seed`` (if given) seeds the first ``reset()`` (sub-env ``i`` gets ``seed + i``); ``max_torque`` overrides the
    env's default.  For other options build the :class:`RRArmVectorEnv` yourself and wrap it.
    """
    import rr_env  # noqa: F401  (registers the ids)

    kwargs: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}
    if max_torque is not None:
        kwargs["max_torque"] = max_torque
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    adapter = SB3VecEnvAdapter(venv)
    if seed is not None:
        adapter.seed(seed)
    return adapter
