"""The plan library: its frames (base rotation, mirror, time scaling), the order of its expansion, storage, resume,
and its errors."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import expert
from expert import Problem
from expert.solution import guess_from_controls
from rr_env import ArmParams, Task
from rr_env.integrators import rollout
from tests.symmetries import transformed
from training.evaluate import evaluate
from training.learners.plan_library import (
    PlanLibraryAgent,
    PlanLibraryConfig,
    build_library,
    canonical_key,
    main,
    solve_by_continuation,
    train_plan_library,
)
from training.suites import load_suite

ELBOW = "RRPassiveElbow-v0"
SHOULDER = "RRPassiveShoulder-v0"


@pytest.fixture(scope="module")
def elbow_refs():
    return list(load_suite("elbow-heldout", 2).references)


@pytest.mark.parametrize(
    "rotate, mirror, scale",
    [(0.0, False, 1.0), (1.3, False, 1.0), (0.0, True, 1.0), (0.0, False, 1.7), (-2.0, True, 0.6)],
)
def test_one_entry_reproduces_its_optimum_in_every_frame_of_the_arms_symmetries(elbow_refs, rotate, mirror, scale):
    """Base rotation, mirror and time scaling map an optimum onto an optimum (energy times scale^-3): a library of
    one demonstration drives each transformed task to its target at the transformed optimal energy."""
    ref = elbow_refs[0]
    lib, hist = build_library([ref], PlanLibraryConfig(env_id=ELBOW))
    assert hist["demonstrations_kept"] == 1 and lib.n == 1
    agent = PlanLibraryAgent(lib, PlanLibraryConfig(env_id=ELBOW))
    task = transformed(ref.task, rotate, mirror, scale)  # its T may leave the sampler's range: asked for explicitly
    # the exact target's optimum (this test is about it; J_star_tol given so that no box is solved)
    J = ref.J_star * scale**-3
    res = evaluate(agent, ELBOW, [task], J_star=[J], J_star_tol=[J], allow_mismatch=True)
    row = res.tasks[0]
    assert row["success"] and row["scaled_error"] < 0.05
    assert row["J_ratio_exact"] == pytest.approx(1.0, abs=1e-5)


def test_the_expansion_is_second_order_in_the_task_offset(elbow_refs):
    """The predicted controls at a task offset d from the entry differ from the expert's optimum there by O(d^3):
    halving d divides the error by about 8."""
    ref = elbow_refs[1]
    lib, _ = build_library([ref], PlanLibraryConfig(env_id=ELBOW))
    key, T = canonical_key(ref.task, "elbow")
    errors = []
    direction = np.array([0.6, -0.5, 0.62])
    for d in (0.1, 0.05):
        pred = lib.predict(key + d * direction, 1, "nearest")
        task = Task(
            (0.0, pred.p[0], 0.0, 0.0), (pred.p[1], pred.p[0] + pred.p[2], 0.0, 0.0), 1.0, ref.task.N, angles="literal"
        )
        problem = Problem.from_task(task, "elbow")
        x = rollout(ArmParams(), "elbow", np.asarray(problem.x0), pred.U, problem.h)
        exact = expert.resolve(problem, guess_from_controls(problem, pred.U, x))  # the optimum of the entry's class
        assert exact.success
        errors.append(np.max(np.abs(pred.U - exact.u)) / np.max(np.abs(exact.u)))
    assert errors[1] < 5e-3
    assert errors[0] / errors[1] > 6.0  # 8 for an exact third-order remainder


def test_shoulder_library_round_trips_and_acts_on_its_own_tasks(tmp_path, shoulder_references):
    refs = shoulder_references[:3]
    cfg = PlanLibraryConfig(env_id=SHOULDER)
    agent, hist = train_plan_library(refs, cfg, tmp_path / "pl")
    assert hist["demonstrations_kept"] == 3
    loaded = PlanLibraryAgent.load(tmp_path / "pl")
    tasks = [r.task for r in refs]
    res = evaluate(loaded, SHOULDER, tasks, J_star=[r.J_star for r in refs], J_star_tol=[r.J_star for r in refs])
    assert all(t["success"] for t in res.tasks)
    assert res.aggregate["J_ratio_exact"]["max"] == pytest.approx(1.0, abs=1e-4)
    obs = np.zeros((3, 18), dtype=np.float32)
    agent.reset(tasks)
    loaded.reset(tasks)
    np.testing.assert_array_equal(agent.predict(obs)[0], loaded.predict(obs)[0])
    assert json.loads((tmp_path / "pl" / "agent.json").read_text())["kind"] == "plan-library"


def test_an_interrupted_build_resumes_to_the_same_library(tmp_path, elbow_refs):
    cfg = PlanLibraryConfig(env_id=ELBOW, extra_tasks=4, checkpoint_every=2, candidates=1, neighbours=2)
    whole, _ = build_library(elbow_refs[:1], cfg)
    partial = tmp_path / "library.partial.npz"

    def stop(done, total, entries):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_library(elbow_refs[:1], cfg, partial=partial, progress=stop)
    assert partial.exists()
    resumed, hist = build_library(elbow_refs[:1], cfg, partial=partial)
    assert resumed.n == whole.n
    np.testing.assert_array_equal(resumed.key[: whole.n], whole.key[: whole.n])
    np.testing.assert_array_equal(resumed.arrays["U"][: whole.n], whole.arrays["U"][: whole.n])


def test_tasks_outside_the_library_and_bad_settings_are_refused(elbow_refs):
    lib, _ = build_library(elbow_refs[:1], PlanLibraryConfig(env_id=ELBOW))
    agent = PlanLibraryAgent(lib, PlanLibraryConfig(env_id=ELBOW))
    moving = dataclasses.replace(elbow_refs[0].task, x0=(0.0, 1.0, 0.5, 0.0))
    with pytest.raises(ValueError, match="rest-to-rest"):
        agent.reset(moving)
    with pytest.raises(ValueError, match="N = 64"):
        agent.reset(dataclasses.replace(elbow_refs[0].task, N=32))
    with pytest.raises(ValueError, match="cannot act in"):
        PlanLibraryAgent(lib, PlanLibraryConfig(env_id=SHOULDER))
    for bad, match in (
        ({"extra_tasks": -1}, "extra_tasks"),
        ({"selection": "best"}, "selection"),
        ({"feedback_from": 1.5}, "feedback_from"),
        ({"seed": 7_000_001}, "reserved"),
    ):
        with pytest.raises(ValueError, match=match):
            PlanLibraryConfig(**bad)


def test_command_line_errors_are_one_line_and_status_2(tmp_path, capsys):
    assert main(["--dataset", "rr/none/expert-v1", "--out", str(tmp_path / "x"), "--datasets-path", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    with pytest.raises(SystemExit) as exc:
        main(["--dataset", "d", "--out", str(tmp_path / "x"), "--feedback-from", "2"])
    assert exc.value.code == 2


def test_continuation_from_a_neighbour_reaches_the_neighbours_optimum_and_a_prefix_is_a_smaller_build(elbow_refs):
    """solve_by_continuation (how the extra tasks are solved) from an entry at distance 0 is the entry's optimum
    (energy J* T^3 in the canonical frame); the library of fewer extra tasks is a prefix of a bigger build."""
    ref = elbow_refs[0]
    lib, _ = build_library([ref], PlanLibraryConfig(env_id=ELBOW, extra_tasks=2, candidates=1, neighbours=1))
    sol = solve_by_continuation(lib.prefix(1), ref.task, candidates=1)
    assert sol is not None and sol.cost == pytest.approx(ref.J_star * ref.task.T**3, rel=1e-9)
    small, _ = build_library([ref], PlanLibraryConfig(env_id=ELBOW, extra_tasks=1, candidates=1, neighbours=1))
    assert lib.prefix(small.n).n == small.n
    np.testing.assert_array_equal(lib.prefix(small.n).arrays["hU"], small.arrays["hU"][: small.n])


def test_the_command_line_builds_an_agent_and_a_second_run_reuses_it(tmp_path, small_dataset, capsys):
    ds_dir, _ = small_dataset
    out = tmp_path / "pl"
    args = [
        "--env",
        SHOULDER,
        "--dataset",
        "rr/passive-shoulder/expert-v1",
        "--datasets-path",
        str(ds_dir),
        "--out",
        str(out),
        "--extra-tasks",
        "1",
    ]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert first["entries"] >= 4 and not first["reused"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["reused"]
    assert PlanLibraryAgent.load(out).library.n == first["entries"]
