"""rr_env: the planar horizontal underactuated RR arm of the paper as Gymnasium environments.

Importing the package registers ``RRPassiveElbow-v0`` (shoulder actuated, Section 7.1 of the paper) and
``RRPassiveShoulder-v0`` (elbow actuated, Section 7.2) with Gymnasium, each with a natively batched
``vector_entry_point`` (:class:`rr_env.vector.RRArmVectorEnv`)::

    import gymnasium as gym, rr_env
    env = gym.make("RRPassiveElbow-v0")                      # or "rr_env:RRPassiveElbow-v0" without the import
    venv = gym.make_vec("RRPassiveShoulder-v0", num_envs=64, vectorization_mode="vector_entry_point")
"""

import gymnasium as _gym

from rr_env import dynamics, integrators
from rr_env._kernels import warm_up as warm_up_kernels  # compile (or load from numba's cache) the env's kernels
from rr_env.params import ArmParams
from rr_env.tasks import PAPER_TASK_PASSIVE, Task, TaskSampler, implied_components, paper_task
from rr_env.version import __version__

ENV_IDS: dict[str, str] = {"elbow": "RRPassiveElbow-v0", "shoulder": "RRPassiveShoulder-v0"}
"""Registered environment id for each passive joint."""


def _register() -> None:
    for passive, env_id in ENV_IDS.items():
        if env_id not in _gym.registry:
            _gym.register(
                id=env_id,
                entry_point="rr_env.envs:RRArmEnv",
                vector_entry_point="rr_env.vector:RRArmVectorEnv",
                kwargs={"passive": passive},
                max_episode_steps=None,
                # Gymnasium 1.4's PassiveEnvChecker marks itself checked before the first reset returns: after a
                # first reset that raises (a task of the other joint), the first step fails inside the checker.
                # The env passes gymnasium.utils.env_checker.check_env (tests/rr_env/test_envs.py).
                disable_env_checker=True,
            )


_register()

__all__ = [
    "ArmParams",
    "dynamics",
    "integrators",
    "Task",
    "TaskSampler",
    "PAPER_TASK_PASSIVE",
    "paper_task",
    "implied_components",
    "ENV_IDS",
    "warm_up_kernels",
    "__version__",
]
