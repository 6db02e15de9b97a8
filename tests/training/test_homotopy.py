"""The passive elbow's homotopy class of a motion, and DAgger's labels kept in the demonstration's class."""

import math

import numpy as np
import pytest

from rr_env import TaskSampler
from training.agents.experts import ResolvingExpertAgent
from training.common.agent import Agent
from training.common.homotopy import motion_class
from training.common.rollout import collect
from training.learners.dagger import DAggerConfig


def _motion(theta1_end: float, bump: float, n: int = 65) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    x = np.zeros((n, 4))
    x[:, 0] = theta1_end * t
    x[:, 1] = 0.3 + 0.5 * t + bump * np.sin(math.pi * t)
    return x


def test_the_class_is_the_winding_and_the_passive_links_swing():
    assert motion_class(_motion(1.0, 0.4), 1.0) == (0, 1)
    assert motion_class(_motion(1.0 + 2 * math.pi, -0.4), 1.0) == (1, -1)
    assert motion_class(_motion(1.0 - 4 * math.pi, 0.4), 1.0) == (-2, 1)
    assert motion_class(_motion(1.0, 0.0), 1.0) == (0, 0)  # the straight path has no swing
    mirrored = -_motion(1.0 + 2 * math.pi, 0.4)  # the mirror maps (k, s) to (-k, -s)
    assert motion_class(mirrored, -1.0) == (-1, -1)
    with pytest.raises(ValueError, match="at least two states"):
        motion_class(np.zeros((1, 4)), 0.0)
    with pytest.raises(ValueError, match=r"\(M \+ 1, 4\)"):
        motion_class(np.zeros((5, 3)), 0.0)


class _Flagging(Agent):
    """A zero-torque oracle that marks the labels of every second row out of class."""

    name = "flagging"

    def act(self, obs, deterministic):
        self.last_in_class = np.arange(len(obs)) % 2 == 0
        return np.zeros((len(obs), 1))


def test_collect_keeps_only_the_labels_the_oracle_marks_in_class():
    tasks = TaskSampler("shoulder").sample_many(4, seed=3)
    oracle = _Flagging("RRPassiveShoulder-v0")
    kept = collect("RRPassiveShoulder-v0", tasks, oracle, oracle, 1.0, in_class_only=True)
    every = collect("RRPassiveShoulder-v0", tasks, oracle, oracle, 1.0)
    assert set(kept.episode.tolist()) == {0, 2} and set(every.episode.tolist()) == {0, 1, 2, 3}
    assert len(kept) == len(every) // 2 and kept.source["label_fraction"] == pytest.approx(0.5)


def test_the_resolving_expert_on_its_own_optimum_keeps_every_label_in_class():
    task = TaskSampler("elbow").sample_many(1, seed=21)[0]
    oracle = ResolvingExpertAgent("RRPassiveElbow-v0")
    demos = collect("RRPassiveElbow-v0", [task], oracle, oracle, 1.0, in_class_only=True)
    assert len(demos) == task.N and demos.source["rollout_success"] == 1.0
    assert oracle.last_in_class.tolist() == [True]


def test_class_consistent_labels_need_the_resolving_oracle():
    DAggerConfig(class_consistent_labels=True)
    with pytest.raises(ValueError, match="class_consistent_labels needs oracle='resolving-expert'"):
        DAggerConfig(class_consistent_labels=True, oracle="closed-loop-expert")
