"""The evaluator: J against J*_tol (the optimum of the task the env scores) and J* task by task, failures never
counted as low energy, its command line (passive shoulder: fast solves)."""

import json

import numpy as np
import pytest

from rr_env import TaskSampler
from training import Agent, load_agent
from training.agents.experts import ClosedLoopExpertAgent
from training.evaluate import aggregate, evaluate_suite
from training.evaluate import main as evaluate_main

ENV = "RRPassiveShoulder-v0"


class _BoxOptimum(Agent):
    """Replays each task's tolerance-box optimum u*_tol (the suite's reference): it lands on the box's faces."""

    name = "box-optimum"

    def provide_references(self, refs):
        self.u = np.stack([r.u_star_tol for r in refs])

    def act(self, obs, deterministic):
        k = np.minimum(self.step_index(obs), self.u.shape[1] - 1)
        return (self.u[np.arange(len(obs)), k] / self.max_torque)[:, None]


def test_open_loop_expert_is_optimal_and_zero_torque_fails():
    res = evaluate_suite(load_agent("open-loop-expert", env_id=ENV), "shoulder-heldout", 20)
    ag = res.aggregate
    assert ag["n_tasks"] == 20 and ag["success_rate"] == 1.0
    # on the exact target's optimum; the env's tolerance box has a cheaper success: J / J*_tol above 1
    assert all(abs(t["J_ratio_exact"] - 1.0) <= 1e-6 for t in res.tasks)
    assert all(t["J_ratio"] > 1.0 and t["J_regret"] > 0 for t in res.tasks)
    assert ag["J_ratio"]["n"] == 20 and ag["below_optimum"] == 0
    box = evaluate_suite(_BoxOptimum(ENV), "shoulder-heldout", 20)  # the box's own optimum: exactly 1
    assert box.aggregate["success_rate"] == 1.0 and box.aggregate["below_optimum"] == 0
    assert all(abs(t["J_ratio"] - 1.0) <= 1e-6 and t["J_ratio_exact"] < 1.0 for t in box.tasks)
    zero = evaluate_suite(load_agent("zero", env_id=ENV), "shoulder-heldout", 20).aggregate
    assert zero["success_rate"] == 0.0 and zero["J_ratio"] is None  # failures never count as low energy
    assert zero["J_median_all"] == 0.0


class _Wasteful(Agent):
    """The closed-loop expert with a torque kick in the first steps: it recovers, spending extra energy."""

    name = "wasteful"

    def __init__(self, env_id):
        super().__init__(env_id)
        self.inner = ClosedLoopExpertAgent(env_id)

    def provide_references(self, refs):
        self.inner.provide_references(refs)

    def reset(self, task):
        super().reset(task)
        self.inner.reset(task)

    def act(self, obs, deterministic):
        a, _ = self.inner.predict(obs)
        return a + np.where(self.step_index(obs) < 4, 0.004, 0.0)[:, None]


def test_extra_energy_gives_ratio_above_one():
    res = evaluate_suite(_Wasteful(ENV), "shoulder-heldout", 8)
    ok = [t for t in res.tasks if t["success"]]
    assert len(ok) >= 6
    assert all(t["J_ratio"] > 1.0 and t["J_regret"] > 0 for t in ok)


def test_aggregate_counts_failures_as_failures():
    rows = [
        {
            "success": True,
            "success_3x": True,
            "success_10x": True,
            "J": 2.0,
            "J_ratio": 1.0,
            "J_regret": 0.0,
            "scaled_error": 0.5,
            "overspeed": False,
        },
        {
            "success": False,
            "success_3x": False,
            "success_10x": True,
            "J": 0.1,
            "J_ratio": 0.05,
            "J_regret": -1.9,
            "scaled_error": 5.0,
            "overspeed": False,
        },
        {
            "success": False,
            "success_3x": False,
            "success_10x": False,
            "J": 9.0,
            "J_ratio": 4.5,
            "J_regret": 7.0,
            "scaled_error": None,
            "overspeed": True,
        },
    ]
    ag = aggregate(rows)
    assert ag["success_rate"] == pytest.approx(1 / 3) and ag["success_rate_10x"] == pytest.approx(2 / 3)
    assert ag["J_ratio"]["median"] == 1.0 and ag["J_ratio"]["n"] == 1  # the cheap failure is not in it
    assert ag["J_ratio_10x"]["n"] == 2
    m, s = ag["success_vs_tolerance"]["multiples"], ag["success_vs_tolerance"]["success"]
    assert s == sorted(s) and s[-1] == pytest.approx(2 / 3) and len(m) == len(s)


def test_cli_on_a_task_file_solves_and_caches_j_star(tmp_path):
    tasks = TaskSampler("shoulder").sample_many(3, seed=123)
    f = tmp_path / "tasks.json"
    f.write_text(
        json.dumps([t.to_dict() for t in tasks[:2]] + [{**tasks[2].to_dict(), "J_star": 1e9, "J_star_tol": 2e9}])
    )
    out = tmp_path / "r.json"
    cache = tmp_path / "cache"
    assert (
        evaluate_main(
            [
                "--agent",
                "open-loop-expert",
                "--env",
                ENV,
                "--tasks",
                str(f),
                "--out",
                str(out),
                "--cache-dir",
                str(cache),
            ]
        )
        == 0
    )
    doc = json.loads(out.read_text())
    assert set(doc) >= {"agent", "env", "tasks", "aggregate"} and doc["env"] == ENV
    row = doc["tasks"][0]
    assert set(row) >= {
        "task",
        "J",
        "J_star",
        "J_star_tol",
        "J_ratio",
        "J_regret",
        "J_ratio_exact",
        "success",
        "success_3x",
        "success_10x",
        "final_error",
        "scaled_error",
        "overspeed",
        "integration_failed",
        "steps",
    }
    assert row["success"] and abs(row["J_ratio_exact"] - 1) < 1e-6 and row["J_ratio"] >= 1 and row["steps"] == 64
    assert row["final_error"][0] is None and row["final_error"][2] is None  # free components
    assert doc["tasks"][2]["J_star"] == 1e9 and doc["tasks"][2]["J_star_tol"] == 2e9  # given optima used as they are
    assert len(list(cache.glob("*.npz"))) == 3  # the open-loop agent's u* of the third task is cached too
    assert set(doc["aggregate"]) >= {
        "n_tasks",
        "success_rate",
        "success_rate_3x",
        "success_rate_10x",
        "J_ratio",
        "J_regret",
        "scaled_error",
        "success_vs_tolerance",
    }
