"""``info["is_success"]`` beside ``info["success"]`` (the key SB3's Monitor, EvalCallback and logger read), in the
single env, the vector env and the SB3 adapter alike."""

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import rr_env  # noqa: F401
from rr_env import Task

TASK = Task((0.0, 0.0, 0.0, 0.0), (0.5, None, None, None), T=0.1, N=4)


def test_single_env_final_info_has_is_success_equal_to_success():
    env = gym.make("RRPassiveElbow-v0", task=TASK)
    env.reset(seed=0)
    for _ in range(4):
        _, _, term, _, info = env.step(np.array([0.1], dtype=np.float32))
    assert term and "is_success" in info and info["is_success"] is info["success"]


def test_vector_env_and_sb3_adapter_final_infos_have_is_success():
    v = gym.make_vec(
        "RRPassiveElbow-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        task=TASK,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    v.reset(seed=0)
    for _ in range(4):
        _, _, term, _, info = v.step(np.full((3, 1), 0.1, np.float32))
    fin = info["final_info"]
    assert term.all() and fin["_is_success"].all()
    assert np.array_equal(fin["is_success"], fin["success"])
    from rr_env.sb3 import SB3VecEnvAdapter

    a = SB3VecEnvAdapter(
        gym.make_vec(
            "RRPassiveElbow-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            task=TASK,
            autoreset_mode=AutoresetMode.SAME_STEP,
        )
    )
    a.reset()
    for _ in range(4):
        a.step_async(np.full((2, 1), 0.1, np.float32))
        _, _, dones, infos = a.step_wait()
    assert dones.all() and all(i["is_success"] == i["success"] for i in infos)
