"""The handover curve: m = 0 is the agent alone, m = N the re-solving expert alone, and a handover only changes
the steps it hands over."""

import numpy as np
import pytest

from training import load_agent
from training.evaluate import evaluate
from training.handover import HandoverAgent, handover_curve
from training.suites import load_suite

ENV = "RRPassiveShoulder-v0"


def test_the_ends_of_the_curve_are_the_agent_and_the_expert():
    su = load_suite("shoulder-heldout", 4)
    zero = load_agent("zero", env_id=ENV)
    pts = handover_curve(zero, ENV, su.tasks, su.references, (0, 64))
    alone = evaluate(zero, ENV, list(su.tasks), list(su.references)).aggregate
    assert pts[0].m == 0 and pts[0].success == alone["success_rate"] == 0.0
    # the expert from rest: on the exact target's optimum, above the box's
    assert pts[1].success == 1.0 and pts[1].median_J_ratio_exact == pytest.approx(1.0, abs=1e-3)
    assert pts[1].median_J_ratio > 1.0


def test_a_handover_acts_as_the_agent_before_its_last_steps():
    su = load_suite("shoulder-heldout", 2)
    zero = load_agent("zero", env_id=ENV)
    h = HandoverAgent(zero, 8)
    h.provide_references(list(su.references))
    h.reset(list(su.tasks))
    obs = np.zeros((2, 18), dtype=np.float32)
    obs[:, 16] = 1.0  # the first step (time to go = T)
    np.testing.assert_array_equal(h.predict(obs)[0], np.zeros((2, 1)))
    with pytest.raises(ValueError, match="m"):
        HandoverAgent(zero, -1)
    with pytest.raises(ValueError, match="at least one"):
        handover_curve(zero, ENV, su.tasks, su.references, ())
