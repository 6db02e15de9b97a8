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
by termination at t = T).  The final step's ``final_error``, ``success``, ``integration_failed`` and
``overspeed`` and the ``energy`` are in the info dicts as in :class:`rr_env.envs.RRArmEnv`.

Needs the ``train`` extra (``pip install 'rr-underactuated[train]'``); without stable-baselines3 importing
this module raises ``ImportError`` saying so.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as _exc:  # pragma: no cover - exercised by tests/rr_env/test_conformance.py in a subprocess
    raise ImportError(
        "rr_env.sb3 needs stable-baselines3, which is part of the 'train' extra: pip install 'rr-underactuated[train]'"
    ) from _exc

from rr_env import ENV_IDS  # importing the package registers the ids
from rr_env.envs import coerce_task
from rr_env.vector import RRArmVectorEnv

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


class SB3VecEnvAdapter(VecEnv):
    """An SB3 ``VecEnv`` over an :class:`RRArmVectorEnv` created with ``autoreset_mode=AutoresetMode.SAME_STEP``.

    Attributes follow SB3's ``VecEnv`` contract as far as one batched env allows:

    * ``get_attr(name, indices)`` returns one value per index: a per-sub-env value set by ``set_attr`` on a
      subset (below), else the batched env's attribute (the same for every index; ``AttributeError`` if absent).
    * ``set_attr(name, value, indices)``: an attribute of the batched env (``max_torque``, ``sampler``, ...) is
      shared by all sub-envs, so it can only be set for all indices (``indices=None`` or every index), else
      ``ValueError``; any other name is stored per sub-env (as SB3's ``DummyVecEnv`` sets it on each env), so
      user tags such as ``set_attr("stage", 2, indices=[0, 1])`` work.  Negative indices count from the end.
    * ``env_method("get_wrapper_attr", name)``, ``env_method("set_wrapper_attr", name, value, force=True)`` and
      ``env_method("has_wrapper_attr", name)`` act as ``get_attr`` / ``set_attr`` / ``has_attr`` (Gymnasium's
      wrapper-attribute methods, which SB3 recommends); any other method of the batched env is called once per
      requested index.
    * ``seed(s)`` takes None or an integer >= 0; ``set_options`` a dict ``{"task": t}`` or a list of one such
      dict per sub-env (``ValueError`` at once otherwise).  They are used by the next ``reset()`` only; if that
      reset raises (e.g. a task the passive shoulder cannot reach), the options are dropped, the batched env is
      left as it was, and the seeds stay for the next reset.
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
        self._local: list[dict[str, Any]] = [{} for _ in range(venv.num_envs)]
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.metadata = {"render_modes": ["rgb_array"] if venv.render_mode else [], "render_fps": 30}

    # ----------------------------------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(seed, Integral) or seed < 0):
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        return super().seed(None if seed is None else int(seed))

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        items = [] if options is None else ([options] if isinstance(options, dict) else options)
        if not isinstance(items, (list, tuple)) or (
            not isinstance(options, dict) and options is not None and len(items) != self.num_envs
        ):
            raise ValueError(
                f"set_options takes None, a dict or a list of num_envs={self.num_envs} dicts, got {options!r}"
            )
        for o in items:
            if not isinstance(o, dict) or set(o) - {"task"}:
                raise ValueError(f"options may only contain the key 'task', got {o!r}")
        super().set_options(options)

    def reset(self) -> np.ndarray:
        seed = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = None
        try:
            if any(self._options):
                tasks = [o.get("task") for o in self._options]
                if any(t is None for t in tasks):
                    raise ValueError("set_options: give a task to every sub-env (or to none)")
                options = {"tasks": [coerce_task(t, self.venv.passive, self.venv.params) for t in tasks]}
            obs, info = self.venv.reset(seed=seed, options=options)
        except Exception:
            self._reset_options()  # a failed reset must not leave its options behind
            raise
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
                for key, values in fin.items():  # every final info of the env, as plain Python values
                    if not key.startswith("_"):
                        d[key] = _plain(values[i])
                d["energy"] = float(fin["energy"][i])
                d["final_error"] = np.array(fin["final_error"][i], dtype=np.float64)
                for key in ("success", "integration_failed", "overspeed"):
                    d[key] = bool(fin[key][i]) if key in fin else False
                self.reset_infos[i] = {"energy": 0.0}
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ----------------------------------------------------------------------------------------------------
    def _indices(self, indices) -> list[int]:
        out = []
        for i in self._get_indices(indices):
            if (
                isinstance(i, (bool, np.bool_))
                or not isinstance(i, Integral)
                or not -self.num_envs <= i < self.num_envs
            ):
                raise ValueError(
                    f"indices must be None, an int or ints in [-{self.num_envs}, {self.num_envs}), got {indices!r}"
                )
            out.append(int(i) % self.num_envs)
        return out

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        idx = self._indices(indices)
        if all(attr_name in self._local[i] for i in idx):
            return [self._local[i][attr_name] for i in idx]
        value = getattr(self.venv, attr_name)
        return [self._local[i].get(attr_name, value) for i in idx]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        idx = self._indices(indices)
        if not isinstance(attr_name, str) or not attr_name.isidentifier():
            raise ValueError(f"attr_name must be an attribute name, got {attr_name!r}")
        if hasattr(self.venv, attr_name):
            if sorted(set(idx)) != list(range(self.num_envs)):
                raise ValueError(
                    f"{attr_name!r} is an attribute of the batched env, shared by all {self.num_envs} sub-envs: "
                    f"set it for all of them (indices=None), got indices={indices!r}"
                )
            try:
                setattr(self.venv, attr_name, value)
            except AttributeError as exc:
                raise ValueError(f"the batched env's attribute {attr_name!r} cannot be set: {exc}") from None
            return
        for i in idx:
            self._local[i][attr_name] = value

    def has_attr(self, attr_name: str) -> bool:
        return hasattr(self.venv, attr_name) or all(attr_name in d for d in self._local)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        idx = self._indices(indices)
        if method_name == "get_wrapper_attr":
            return self.get_attr(*method_args, indices=idx, **method_kwargs)
        if method_name == "has_wrapper_attr":
            (name,) = method_args
            return [hasattr(self.venv, name) or name in self._local[i] for i in idx]
        if method_name == "set_wrapper_attr":
            name, value = method_args
            force = method_kwargs.pop("force", True)
            if method_kwargs:
                raise ValueError(f"set_wrapper_attr takes (name, value, force=True), got {sorted(method_kwargs)}")
            if not force and not all(hasattr(self.venv, name) or name in self._local[i] for i in idx):
                raise AttributeError(f"{name!r} does not exist and force=False")
            self.set_attr(name, value, indices=idx)
            return [None for _ in idx]
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python scalar, an array as a copy, anything else as it is."""
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, np.generic):
        return v.item()
    return v


def make_sb3_vec_env(
    env_id: str = "RRPassiveElbow-v0",
    num_envs: int = 8,
    seed: int | None = None,
    max_torque: float | None = None,
) -> SB3VecEnvAdapter:
    """``SB3VecEnvAdapter(gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", autoreset_mode=SAME_STEP))``.

    ``env_id``: ``"RRPassiveElbow-v0"`` or ``"RRPassiveShoulder-v0"`` (with or without the ``rr_env:`` prefix);
    ``num_envs`` a positive integer; ``seed`` (None or an integer >= 0) seeds the first ``reset()`` (sub-env
    ``i`` gets ``seed + i``); ``max_torque`` overrides the env's default.  Bad arguments raise ``ValueError``
    before anything is built.  For other options build the :class:`RRArmVectorEnv` yourself and wrap it.
    """
    name = env_id[len("rr_env:") :] if isinstance(env_id, str) and env_id.startswith("rr_env:") else env_id
    if name not in ENV_IDS.values():
        raise ValueError(
            f"env_id must be one of {sorted(ENV_IDS.values())} (optionally with 'rr_env:'), got {env_id!r}"
        )
    if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, Integral) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(seed, Integral) or seed < 0):
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    kwargs: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}
    if max_torque is not None:
        kwargs["max_torque"] = max_torque
    venv = gym.make_vec(name, num_envs=int(num_envs), vectorization_mode="vector_entry_point", **kwargs)
    adapter = SB3VecEnvAdapter(venv)
    if seed is not None:
        adapter.seed(int(seed))
    return adapter
