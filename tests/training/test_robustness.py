"""training.robustness: the perturbed episodes are the nominal evaluation at size zero (bit for bit), the agent is
told the nominal task while the env runs the perturbed one, a perturbed episode's reference is the optimum of its
true arm and start, and the sweep runs, resumes, reports and refuses bad input before any work."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import training.robustness.__main__ as robustness_cli
from rr_env import ArmParams
from rr_env.perturbations import FAMILIES, mismatched_arm
from tests.cli_errors import run_expecting_usage_error
from training.common.agent import Agent
from training.common.registry import load_agent
from training.evaluate import evaluate_suite
from training.learners.plan_library import PlanLibraryConfig, train_plan_library
from training.robustness import (
    NOMINAL,
    draw_setups,
    episode_seed,
    load_config,
    perturbed_reference,
    run_episodes,
    run_robustness,
)
from training.suites import load_suite

ENV = "RRPassiveShoulder-v0"
TOL = (0.01, 0.01, 0.01, 0.01)


@pytest.fixture(scope="module")
def suite():
    return load_suite("shoulder-heldout", 3)


@pytest.fixture(scope="module")
def seeds():
    return [episode_seed(0, i) for i in range(3)]


def test_size_zero_of_every_family_is_the_nominal_evaluation_bit_for_bit(suite, seeds):
    agent = load_agent("closed-loop-expert", env_id=ENV)  # feedback on the observations, told the suite's optima
    nominal = evaluate_suite(agent, "shoulder-heldout", 3)
    for family in (NOMINAL, *FAMILIES):
        rows, setups = run_episodes(agent, ENV, suite.tasks, suite.references, family, 0, seeds)
        for row, want, s in zip(rows, nominal.tasks, setups):
            for k in ("J", "success", "success_10x", "final_error", "scaled_error", "steps", "clipped_steps"):
                assert row[k] == want[k], (family, k)
            assert s.task == s.told and s.arm == ArmParams() and s.drawn == {}


class _Told(Agent):
    """Zero torque; records what it was told."""

    name = "told"

    def provide_references(self, references):
        self.references = list(references)

    def act(self, obs, deterministic):
        return np.zeros((len(obs), 1))


def test_the_agent_is_told_the_nominal_task_and_arm_while_the_env_runs_the_perturbed_ones(suite, seeds):
    agent = _Told(ENV)
    rows, setups = run_episodes(agent, ENV, suite.tasks, suite.references, "start", 0.05, seeds)
    assert agent.tasks == list(suite.tasks) and agent.references == list(suite.references)
    for s, told in zip(setups, suite.tasks):
        assert s.told == told and s.task != told and s.task.xf == told.xf
        assert np.allclose(np.abs(np.subtract(s.task.x0, told.x0)), 0.05, rtol=1e-12)
        assert s.record(ArmParams())["task"] == s.task.to_dict()
    rows, setups = run_episodes(agent, ENV, suite.tasks, suite.references, "mismatch", 0.02, seeds)
    assert agent.spec.params == ArmParams() and all(s.arm != ArmParams() for s in setups)
    assert len({s.arm for s in setups}) == 3  # an arm per episode
    # the same seeds draw the same episodes for every agent, without running them
    assert draw_setups(ENV, "mismatch", 0.02, suite.tasks, seeds) == setups


def test_the_reference_of_a_perturbed_episode_is_the_optimum_of_its_true_arm_and_start(suite, expert_jit_warm):
    task, ref = suite.tasks[0], suite.references[0]
    same = perturbed_reference(task, "shoulder", ArmParams(), ref, tolerances=TOL, max_torque=400.0, cold=False)
    assert same["J_star"] == pytest.approx(ref.J_star, rel=1e-8)  # the continuation of the suite's own optimum
    assert same["J_star_tol"] == pytest.approx(ref.J_star_tol, rel=1e-6) and same["replay_success"]
    arm = mismatched_arm(ArmParams(), 0.05, np.array([1, -1, 1, -1, 1, 1, -1, 1]))
    other = perturbed_reference(task, "shoulder", arm, ref, tolerances=TOL, max_torque=400.0, cold=True)
    assert other["success"] and other["replay_success"]  # the box optimum is a success of the env on that arm
    assert other["J_star_tol"] <= other["J_star"] and abs(other["J_star"] / ref.J_star - 1) > 1e-3
    warm, cold = other["candidates"]["warm"], other["candidates"]["cold"]
    assert other["J_star"] == min(v for v in other["candidates"].values() if v is not None)
    assert warm == pytest.approx(cold, rel=1e-6)  # one optimum, two routes


@pytest.fixture(scope="module")
def benchmark_run(tmp_path_factory, expert_jit_warm):
    """A benchmark run's layout with one saved agent (a plan library of one shoulder optimum) and one made for
    another arm beside it, elsewhere."""
    root = tmp_path_factory.mktemp("bench")
    agents = root / "run" / "agents" / ENV
    train_plan_library(
        list(load_suite("shoulder-heldout", 1).references), PlanLibraryConfig(env_id=ENV), agents / "plan-library"
    )
    (agents / ".plan-library.staging-1").mkdir()  # a staging copy: not an agent
    other = root / "other" / "agents" / ENV / "heavier"
    shutil.copytree(agents / "plan-library", other)
    meta = json.loads((other / "agent.json").read_text())
    meta["spec"]["params"]["m2"] = 1.01
    (other / "agent.json").write_text(json.dumps(meta))
    return root / "run", root / "other"


def zero_policy(obs):
    """An agent of one's own (``module:function``): zero torque."""
    return np.zeros((len(obs), 1))


def _cfg(*more):
    return load_config(
        "quick",
        [
            "envs=[RRPassiveShoulder-v0]",
            "suite_tasks=2",
            "workers=0",
            "families={delay: [1], start: [0.05, 0.5]}",
            "baselines=[resolving-expert]",
            "external={mine: {RRPassiveShoulder-v0: 'tests.training.test_robustness:zero_policy'}}",
            *more,
        ],
    )


def test_a_sweep_runs_resumes_and_reports(benchmark_run, tmp_path):
    bench, _ = benchmark_run
    out = tmp_path / "rob"
    res = run_robustness(_cfg(), bench, out, progress=False)
    assert res["errors"] == []
    episodes = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    cells = {
        (c["agent"], c["family"], c["size"]): {
            **c,
            "rows": [
                e for e in episodes if (e["agent"], e["family"], e["size"]) == (c["agent"], c["family"], c["size"])
            ],
        }
        for c in res["cells"]
    }
    assert set(cells) == {
        (a, f, s)
        for a in ("plan-library", "mine", "resolving-expert")
        for f, s in ((NOMINAL, 0.0), ("delay", 1.0), ("start", 0.05), ("start", 0.5))
    }
    journal = [json.loads(line) for line in (out / "references.jsonl").read_text().splitlines()]
    assert len(journal) == 4 and all(e["success"] and e["replay_success"] for e in journal)
    for (_agent, fam, size), c in cells.items():  # every episode scored against its own reference
        for row in c["rows"]:
            if fam == "start":
                entry = next(e for e in journal if e["size"] == size and e["index"] == row["index"])
                assert row["task"] == entry["task"] and row["J_star_tol"] == entry["J_star_tol"]
            else:
                assert row["J_star_tol"] == load_suite("shoulder-heldout", 2).references[row["index"]].J_star_tol
    assert cells[("resolving-expert", NOMINAL, 0.0)]["aggregate"]["success_rate"] == 1.0
    assert all(c["aggregate"]["below_optimum"] == 0 for c in cells.values())  # no success beats its optimum
    fig = {f["family"]: f for f in res["figures"]}
    assert set(fig) == {"delay", "start"} and set(fig["start"]["learners"]) == {"plan-library", "mine"}
    assert fig["start"]["learners"]["mine"]["nominal"] == 0.0  # zero torque reaches nothing: no half point
    table = (out / "table.md").read_text()
    assert "| resolving-expert |" in table and "re-solving expert >= 95 % up to" in table
    assert (out / "plots" / f"robustness_{ENV}.png").stat().st_size > 1000
    # a rerun does nothing again (a line cut by a kill in the journal is skipped); another size runs only itself
    with open(out / "references.jsonl", "a") as fh:
        fh.write('{"id": "cut')
    logs = []
    again = run_robustness(_cfg(), bench, out, progress=False, log=logs.append)
    assert "(0 to run)" in logs[0] and "(0 to solve)" in logs[0]
    assert [c["aggregate"] for c in again["cells"]] == [c["aggregate"] for c in res["cells"]]
    logs = []
    run_robustness(_cfg("families={delay: [1], start: [0.05, 0.2]}"), bench, out, progress=False, log=logs.append)
    assert "(3 to run)" in logs[0] and "(2 to solve)" in logs[0]


@pytest.mark.parametrize(
    "argv, what",
    [
        (["--config", "nope"], "no robustness config"),
        (["--set", "colour=1"], "unknown keys"),
        (["--set", "families={wind: [1]}"], "unknown perturbation family"),
        (["--set", "families={delay: [1.5]}"], "whole steps"),
        (["--set", "families={push: [-1]}"], "positive numbers"),
        (["--set", "suite_tasks=0"], "suite_tasks must be a positive"),
        (["--set", "suite_tasks=500"], "has 200 tasks"),
        (["--set", "baselines=[zero]"], "baselines"),
        (["--set", "per_env.CartPole-v1.families={}"], "per_env.CartPole-v1"),
        (["--set", "per_env.RRPassiveShoulder-v0.cold_references=maybe"], "cold_references must be true or false"),
        (["--set", "external={mine: {RRPassiveElbow-v0: x.zip}}"], "external.mine.RRPassiveElbow-v0"),
        (["--set", "external={mine: {RRPassiveShoulder-v0: nowhere.zip}}"], "external.mine.RRPassiveShoulder-v0"),
        (["--workers", "-1"], "--workers must be"),
        (["--benchmark", "nowhere"], "no such directory"),
        (["--out", "/proc/nope"], "cannot write in /proc"),
    ],
)
def test_bad_input_is_one_error_line_and_status_2_before_any_work(argv, what, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bench" / "agents" / ENV).mkdir(parents=True)

    def forbidden(*a, **k):
        raise AssertionError("work started")

    monkeypatch.setattr(robustness_cli, "run_robustness", forbidden)
    base = ["--benchmark", "bench", "--out", "o", "--set", "envs=[RRPassiveShoulder-v0]"]
    err = run_expecting_usage_error(robustness_cli.main, base + argv, capsys)
    assert err.startswith("error:") and what in err, err
    assert not (tmp_path / "o").exists()


def test_missing_or_refused_agents_are_one_error_line_before_any_work(benchmark_run, capsys, tmp_path, monkeypatch):
    bench, other = benchmark_run
    monkeypatch.setattr(robustness_cli, "run_robustness", lambda *a, **k: pytest.fail("work started"))
    out = tmp_path / "o"
    base = ["--out", str(out), "--set", "envs=[RRPassiveShoulder-v0]"]
    err = run_expecting_usage_error(robustness_cli.main, base + ["--benchmark", str(other)], capsys)
    assert "ArmParams.m2" in err and "heavier" in err
    err = run_expecting_usage_error(
        robustness_cli.main, base + ["--benchmark", str(bench), "--set", "agents=[bc]"], capsys
    )
    assert "agents ['bc']: not in" in err and "plan-library" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    err = run_expecting_usage_error(robustness_cli.main, base + ["--benchmark", str(empty)], capsys)
    assert "no agents of RRPassiveShoulder-v0" in err
    assert not out.exists()


def test_ctrl_c_says_how_to_resume(monkeypatch, tmp_path, capsys):
    (tmp_path / "bench" / "agents" / ENV).mkdir(parents=True)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(robustness_cli, "run_robustness", interrupted)
    argv = [
        "--benchmark",
        str(tmp_path / "bench"),
        "--out",
        str(tmp_path / "o"),
        "--set",
        "envs=[RRPassiveShoulder-v0]",
        "--set",
        "baselines=[closed-loop-expert]",
    ]
    assert robustness_cli.main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("interrupted;") and "rerun the same command" in err[0]
