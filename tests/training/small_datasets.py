"""The settings of the small datasets the training tests share (fixtures in this directory's conftest.py)."""

from training.datasets import GenerateConfig

SHOULDER = "RRPassiveShoulder-v0"
SHOULDER_DATASET = "rr/passive-shoulder/expert-v1"
SMALL = GenerateConfig(env_id=SHOULDER, episodes=4, seed=3, N=16)
"""Four passive-shoulder episodes of 16 steps at the env's max_torque (400 N m)."""
LOW_TORQUE = GenerateConfig(env_id=SHOULDER, episodes=3, seed=3, N=16, max_torque=1.5)
"""Three episodes with a torque limit below some optima (those are left out): actions are u / 1.5."""
ELBOW = "RRPassiveElbow-v0"
ELBOW_DATASET = "rr/passive-elbow/expert-v1"
SMALL_ELBOW = GenerateConfig(env_id=ELBOW, episodes=3, seed=5, N=16)
"""Three passive-elbow episodes of 16 steps (about 1 s to generate)."""
