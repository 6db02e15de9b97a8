"""The held-out suites: seeded with reserved seeds, disjoint from training streams, their J* a cold solve's."""

import pytest

from rr_env import TaskSampler
from training import evaluate_suite, load_agent
from training.common.references import optimal_references, solution_from_reference
from training.suites import RESERVED_SEEDS, SUITES, check_training_seed, load_suite

ENV = "RRPassiveShoulder-v0"


def test_suites_are_seeded_held_out_and_optimal():
    for name, spec in SUITES.items():
        s = load_suite(name)
        assert len(s) >= 200 and s.seed in RESERVED_SEEDS and s.env_id == spec.env_id
        assert len({t.x0 for t in s.tasks}) == len(s)
    with pytest.raises(ValueError, match="reserved"):
        check_training_seed(7_000_001)
    s = load_suite("shoulder-heldout", 3)
    fresh = optimal_references(list(s.tasks), ENV, cache_dir=None)
    for a, b in zip(s.references, fresh):
        assert abs(a.J_star - b.J_star) <= 1e-6 * b.J_star
        sol = solution_from_reference(a, "shoulder")
        assert sol.success and abs(sol.cost - a.J_star) <= 1e-6 * a.J_star
    train = TaskSampler("shoulder").sample_many(200, seed=0)
    assert not {t.x0 for t in train} & {t.x0 for t in load_suite("shoulder-heldout").tasks}


def test_suite_identity_is_recorded_by_the_evaluation():
    res = evaluate_suite(load_agent("zero", env_id=ENV), "shoulder-heldout", 2)
    s = load_suite("shoulder-heldout", 2)
    assert res.extra["suite"] == {**s.identity, "seed": s.seed} and s.identity["version"] == 2
    assert s.identity["sha256"] and s.identity["n"] == 2
