"""The held-out suites: seeded with reserved seeds, disjoint from training streams, their J* a cold solve's or a
lower optimum found by refinement (replayed by the env within its torque limit), their J*_tol the optimum over the
env's tolerance box (at most J*, replayed by the env as a success), computed by a resumable command."""

import json

import numpy as np
import pytest

from rr_env import TaskSampler, integrators
from rr_env.core import DEFAULT_MAX_STEP_ANGLE
from rr_env.params import ArmParams
from training import evaluate_suite, load_agent
from training.common.references import optimal_references, solution_from_reference
from training.common.spec import passive_of
from training.learners.plan_library import PlanLibraryConfig, train_plan_library
from training.suite_refine import main as refine_main
from training.suites import (
    RESERVED_SEEDS,
    SUITE_DIR,
    SUITES,
    add_tolerance_optima,
    check_training_seed,
    load_suite,
    refine_suite,
    write_suite,
)
from training.suites import main as suites_main

ENV = "RRPassiveShoulder-v0"


def test_suites_are_seeded_held_out_and_optimal():
    for name, spec in SUITES.items():
        s = load_suite(name)
        assert len(s) >= 200 and s.seed in RESERVED_SEEDS and s.env_id == spec.env_id
        assert len({t.x0 for t in s.tasks}) == len(s)
    with pytest.raises(ValueError, match="reserved"):
        check_training_seed(7_000_001)
    s = load_suite("shoulder-heldout", 3)
    rows = json.loads((SUITE_DIR / f"{SUITES['shoulder-heldout'].stem}.json").read_text())["tasks"]
    fresh = optimal_references(list(s.tasks), ENV, cache_dir=None)
    for a, b, row in zip(s.references, fresh, rows):
        assert abs(row["J_cold"] - b.J_star) <= 1e-6 * b.J_star and a.J_star <= row["J_cold"] * (1 + 1e-12)
        sol = solution_from_reference(a, "shoulder")
        assert sol.success and abs(sol.cost - a.J_star) <= 1e-6 * a.J_star
    for name in SUITES:  # a refined J* is below the cold one, and says so
        doc = json.loads((SUITE_DIR / f"{SUITES[name].stem}.json").read_text())
        for row in doc["tasks"]:
            assert row["J_star"] <= row["J_cold"] * (1 + 1e-12)
            assert (row["source"] == "continuation") == (row["J_star"] < row["J_cold"] * (1 - 1e-9))
    train = TaskSampler("shoulder").sample_many(200, seed=0)
    assert not {t.x0 for t in train} & {t.x0 for t in load_suite("shoulder-heldout").tasks}


def test_suite_identity_is_recorded_by_the_evaluation():
    res = evaluate_suite(load_agent("zero", env_id=ENV), "shoulder-heldout", 2)
    s = load_suite("shoulder-heldout", 2)
    assert res.extra["suite"] == {**s.identity, "seed": s.seed} and s.identity["version"] == 4
    assert s.identity["sha256"] and s.identity["n"] == 2


def _copy_suite(tmp_path, n):
    """The first ``n`` tasks of the shoulder suite in ``tmp_path``, task 0's J* raised by half (as if its cold
    solve had missed the optimum)."""
    stem = SUITES["shoulder-heldout"].stem
    doc = json.loads((SUITE_DIR / f"{stem}.json").read_text())
    rows = doc.pop("tasks")[:n]
    doc.pop("sha256")
    rows[0]["J_star"] *= 1.5
    rows[0]["J_cold"] = rows[0]["J_star"]
    z = np.load(SUITE_DIR / f"{stem}.npz")
    write_suite(tmp_path, stem, doc, rows, z["u_star"][:n], z["u_star_tol"][:n])
    return load_suite("shoulder-heldout", suite_dir=tmp_path)


def test_refinement_keeps_only_lower_energies_the_env_replays(tmp_path):
    truth = load_suite("shoulder-heldout", 3)
    raised = _copy_suite(tmp_path, 3)
    answers = {
        0: truth.references[0].u_star,  # the true optimum: 1 / 1.5 of the raised J*
        1: 0.9 * truth.references[1].u_star,
    }  # lower energy, but misses the target: rejected
    r = refine_suite(
        "shoulder-heldout",
        lambda t: answers.get(raised.tasks.index(t)),
        {"by": "test"},
        suite_dir=tmp_path,
        progress=False,
    )
    assert r.improved == (0,) and r.rejected == 1 and r.tried == 2
    assert r.ratios[0] == pytest.approx(1 / 1.5, rel=1e-6)
    again = load_suite("shoulder-heldout", suite_dir=tmp_path)  # the rewritten file loads (its hash is right)
    assert again.references[0].J_star == pytest.approx(truth.references[0].J_star, rel=1e-9)
    assert again.references[1].J_star == truth.references[1].J_star
    assert again.identity["sha256"] != raised.identity["sha256"]
    doc = json.loads((tmp_path / f"{SUITES['shoulder-heldout'].stem}.json").read_text())
    assert doc["tasks"][0]["source"] == "continuation" and doc["refinement"]["runs"][-1]["improved"] == [0]
    r2 = refine_suite(
        "shoulder-heldout",
        lambda t: answers.get(raised.tasks.index(t)),
        {"by": "test"},
        suite_dir=tmp_path,
        progress=False,
    )  # a second run finds nothing lower, keeps the first
    runs = json.loads((tmp_path / f"{SUITES['shoulder-heldout'].stem}.json").read_text())["refinement"]["runs"]
    assert r2.improved == () and len(runs) == len(doc["refinement"]["runs"]) + 1


def test_refine_cli_rejects_bad_input_before_work(tmp_path, capsys):
    assert refine_main(["--suite", "shoulder-heldout"]) == 2
    assert capsys.readouterr().err.strip().startswith("error:")
    assert refine_main(["--suite", "shoulder-heldout", "--library", str(tmp_path / "none")]) == 2
    assert "no plan library" in capsys.readouterr().err


def test_refinement_from_a_plan_library_maps_its_canonical_optimum_onto_the_task(tmp_path):
    """A library holding task 0's optimum (in the canonical frame theta1(0) = 0, T = 1) recovers it for the raised
    J*: the controls u / T**2 replay to success at the true J*, through the same command users run."""
    truth = load_suite("shoulder-heldout", 3)
    (tmp_path / "suite").mkdir()
    _copy_suite(tmp_path / "suite", 3)
    train_plan_library(list(truth.references), PlanLibraryConfig(env_id=ENV), tmp_path / "pl")
    assert (
        refine_main(
            [
                "--suite",
                "shoulder-heldout",
                "--suite-dir",
                str(tmp_path / "suite"),
                "--library",
                str(tmp_path / "pl"),
                "--candidates",
                "1",
            ]
        )
        == 0
    )
    doc = json.loads((tmp_path / "suite" / f"{SUITES['shoulder-heldout'].stem}.json").read_text())
    assert [r["source"] for r in doc["tasks"]] == ["continuation", "cold", "cold"]
    assert doc["tasks"][0]["J_star"] == pytest.approx(truth.references[0].J_star, rel=1e-6)
    assert doc["refinement"]["runs"][-1]["libraries"][0]["entries"] == 3


def test_the_tolerance_optimum_is_at_most_j_star_inside_the_box_and_the_env_replays_it():
    import gymnasium as gym

    for name in SUITES:
        s = load_suite(name)
        doc = json.loads((SUITE_DIR / f"{SUITES[name].stem}.json").read_text())
        tol = np.array(doc["tolerances"])
        assert doc["version"] == 4 and doc["upgraded_from"]["version"] == 3
        for ref, row in zip(s.references, doc["tasks"]):
            assert 0.0 <= ref.J_star_tol <= ref.J_star * (1 + 1e-12)
            assert ref.tolerances == tuple(tol)
            err = np.array(row["x_final_tol"]) - np.array([np.nan if v is None else v for v in ref.task.xf])
            err[:2] = (err[:2] + np.pi) % (2 * np.pi) - np.pi
            fixed = ~np.isnan(err)
            assert np.all(np.abs(err[fixed]) <= tol[fixed])
        for ref in s.references[:3]:  # the env's own test accepts the stored controls, at the stored energy
            env = gym.make(s.env_id)
            env.reset(options={"task": ref.task})
            for u in ref.u_star_tol:
                _, _, term, _, info = env.step(np.array([u / env.unwrapped.max_torque]))
            assert term and info["success"]
            assert env.unwrapped.energy == pytest.approx(ref.J_star_tol, rel=1e-9)


def _v3_copy(tmp_path, n):
    """The first ``n`` shoulder tasks as a version-3 suite (tasks, J*, u*) named ``mini`` in ``tmp_path``."""
    stem = SUITES["shoulder-heldout"].stem
    doc = json.loads((SUITE_DIR / f"{stem}.json").read_text())
    rows = [{k: v for k, v in r.items() if not k.endswith("_tol")} for r in doc["tasks"][:n]]
    meta = {
        k: v
        for k, v in doc.items()
        if k not in ("tasks", "sha256", "tolerances", "tolerance_solver", "tolerance_seconds", "upgraded_from")
    }
    meta["version"] = 3
    (tmp_path / "mini-v3.json").write_text(json.dumps({**meta, "tasks": rows}))
    np.savez(tmp_path / "mini-v3.npz", u_star=np.load(SUITE_DIR / f"{stem}.npz")["u_star"][:n])


def test_the_tolerance_command_upgrades_a_stored_suite_and_resumes_from_its_journal(tmp_path):
    _v3_copy(tmp_path, 3)
    seen = []

    def stop_after_two(i, row):
        seen.append(i)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        add_tolerance_optima("mini", from_version=3, suite_dir=tmp_path, progress=False, on_result=stop_after_two)
    journal = tmp_path / "mini-v4.tolerance-partial.jsonl"
    assert len(journal.read_text().splitlines()) == 2 and not (tmp_path / "mini-v4.json").exists()
    again = []
    add_tolerance_optima(
        "mini", from_version=3, suite_dir=tmp_path, progress=False, on_result=lambda i, r: again.append(i)
    )
    assert len(again) == 1 and not journal.exists()  # only the task that was not finished
    s = load_suite("mini", suite_dir=tmp_path)
    truth = load_suite("shoulder-heldout", 3)
    for a, b in zip(s.references, truth.references):
        assert a.J_star == b.J_star and a.J_star_tol == pytest.approx(b.J_star_tol, rel=1e-9)
    assert s.identity["version"] == 4


def test_the_tolerance_command_rejects_bad_input(capsys):
    assert suites_main(["tolerance", "--suite", "shoulder-heldout", "--workers", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: --workers must be at least 1"
    assert suites_main(["tolerance", "--suite", "shoulder-heldout", "--from-version", "1"]) == 2
    assert "no stored version 1" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(SUITES))
def test_the_suites_optima_are_motions_the_env_integrates_as_the_expert_does(name):
    """No step of any suite optimum (J*'s and J*_tol's controls) turns a joint more than the env's step-refinement
    threshold: the env integrates them with the expert's own one midpoint step per control interval, so J* and
    J*_tol are optima of the env's dynamics, not of a transcription the env departs from (fast motions, e.g.
    high windings, are refined by the env and would be)."""
    s = load_suite(name)
    passive = passive_of(s.env_id)
    worst = 0.0
    for task, ref in zip(s.tasks, s.references):
        for u in (ref.u_star, ref.u_star_tol):
            x = integrators.rollout(
                ArmParams(), passive, np.asarray(task.x0, float), np.asarray(u, float), task.T / task.N
            )
            worst = max(worst, float(np.abs(np.diff(x[:, :2], axis=0)).max()))
    assert worst < DEFAULT_MAX_STEP_ANGLE, worst
