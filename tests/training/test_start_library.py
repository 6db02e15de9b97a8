"""``python -m training.start_library``: the expert's library of solved tasks from datasets and plan libraries."""

from __future__ import annotations

import json

import numpy as np

from expert import Problem, SolverOptions, solve
from expert.library import Library
from training.datasets.reader import load_references
from training.learners.plan_library import main as plan_library_main
from training.start_library import main

SHOULDER = "RRPassiveShoulder-v0"


def test_a_library_from_a_dataset_and_a_plan_library_warm_starts_the_datasets_own_tasks(
    tmp_path, small_dataset, capsys
):
    """Every episode of the dataset and every plan-library entry becomes an entry (their controls replay onto their
    targets); a dataset task's cold solve from that library starts at its own optimum and returns its J*."""
    ds_dir, _ = small_dataset
    ds = ["--dataset", "rr/passive-shoulder/expert-v1", "--datasets-path", str(ds_dir)]
    assert plan_library_main(["--env", SHOULDER, *ds, "--out", str(tmp_path / "pl"), "--extra-tasks", "1"]) == 0
    n_plan = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["entries"]
    out = tmp_path / "lib.npz"
    assert main(["--passive", "shoulder", *ds, "--plan-library", str(tmp_path / "pl"), "--out", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    refs = load_references("rr/passive-shoulder/expert-v1", ds_dir)
    assert doc["entries"] == len(refs) + n_plan and doc["passive"] == "shoulder"
    lib = Library.load(out)
    assert lib.identity() == {k: doc[k] for k in ("passive", "N", "entries", "sha256")}
    ref = refs[0]
    start = lib.starts(Problem.from_task(ref.task, "shoulder"), 1)[0]
    assert start.distance < 1e-5
    warm = solve(Problem.from_task(ref.task, "shoulder"), guess=start.guess, options=SolverOptions(library_starts=0))
    assert warm.success and np.isclose(warm.cost, ref.J_star, rtol=1e-6)
    # a dataset of the other arm: one error line, nothing written
    assert main(["--passive", "elbow", *ds, "--out", str(tmp_path / "elbow.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "RRPassiveShoulder-v0" in err[0]
    assert not (tmp_path / "elbow.npz").exists()


def test_command_line_errors_are_one_line_and_status_2(tmp_path, capsys):
    assert main(["--passive", "elbow"]) == 2
    assert capsys.readouterr().err.strip() == "error: give at least one --dataset or --plan-library"
    assert main(["--passive", "elbow", "--plan-library", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --plan-library") and "no plan library" in err[0]
    assert not (tmp_path / "none").exists()
