"""The plan network: it fits a plan library's plans (and, with the Sobolev loss, their sensitivities), acts on its
plans with the library's feedback, round-trips through its directory, and refuses bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from training.evaluate import evaluate
from training.learners.plan_library import PlanLibraryConfig, build_library, train_plan_library
from training.learners.plan_network import (
    PlanNetworkAgent,
    PlanNetworkConfig,
    _library_data,
    fit_plan_network,
    main,
    plan_error,
    train_plan_network,
)

SHOULDER = "RRPassiveShoulder-v0"
ELBOW = "RRPassiveElbow-v0"
SMALL = dict(hidden=[64, 64], gate_hidden=[16], batch_size=8, lr=3e-3, select=False)  # fit the training entries


@pytest.fixture(scope="module")
def shoulder_library(shoulder_references):
    lib, _ = build_library(shoulder_references[:5], PlanLibraryConfig(env_id=SHOULDER))
    assert lib.n == 5
    return lib


def _jacobian_error(net, data, rows, N):
    key = torch.as_tensor(data.key[rows], dtype=torch.float32)
    onehot = torch.nn.functional.one_hot(torch.as_tensor(data.cls[rows]), net.n_classes).float()
    with torch.no_grad():
        jac = torch.func.vmap(torch.func.jacfwd(lambda k, o: net(k, o)[:N]))(key, onehot) * net.y_std[:N, None]
    g = data.gU[rows]
    return float(np.linalg.norm(jac.numpy() - g) / np.linalg.norm(g))


def test_the_network_fits_its_training_plans_and_the_sobolev_loss_fits_their_sensitivities(shoulder_library):
    """On its training entries (each also mirrored) the fitted plans are within a few percent of the expert's, and
    the derivative loss brings the network's dU/dp toward the library's sensitivities."""
    lib = shoulder_library
    data, classes = _library_data(lib)
    assert data.key.shape[0] == 2 * lib.n and len(classes) >= 1
    errors = {}
    for sob in (0.0, 1.0):
        net, _, hist = fit_plan_network(lib, PlanNetworkConfig(env_id=SHOULDER, epochs=1000, sobolev=sob, **SMALL))
        val = set(hist["val_entries"])
        rows = np.array([i for i in range(2 * lib.n) if i % lib.n not in val])
        assert np.median(plan_error(net, data, rows, lib.N)) < 0.05
        errors[sob] = _jacobian_error(net, data, rows, lib.N)
    assert errors[1.0] < 0.5 * errors[0.0]


def test_an_exact_plan_drives_the_arm_home_and_the_agent_round_trips(tmp_path, shoulder_references):
    """Fitted to two entries, the network's plan of a training task is close enough that the library's feedback
    brings the arm to that task's target at its optimal energy; the saved agent acts the same."""
    refs = shoulder_references[:2]
    train_plan_library(refs, PlanLibraryConfig(env_id=SHOULDER), tmp_path / "pl")
    cfg = PlanNetworkConfig(env_id=SHOULDER, epochs=1500, sobolev=0.0, seed=1, **SMALL)
    agent, hist = train_plan_network(tmp_path / "pl", cfg, tmp_path / "pn")
    train = [r for i, r in enumerate(refs) if i not in hist["val_entries"]]
    res = evaluate(
        agent, SHOULDER, [r.task for r in train], J_star=[r.J_star for r in train], J_star_tol=[r.J_star for r in train]
    )  # the exact target's optimum: no box solved
    row = res.tasks[0]
    assert row["scaled_error"] < 1.0 and row["J_ratio_exact"] == pytest.approx(1.0, abs=0.02)
    loaded = PlanNetworkAgent.load(tmp_path / "pn")
    tasks = [r.task for r in refs]
    obs = np.zeros((2, 18), dtype=np.float32)
    agent.reset(tasks)
    loaded.reset(tasks)
    np.testing.assert_array_equal(agent.predict(obs)[0], loaded.predict(obs)[0])
    assert json.loads((tmp_path / "pn" / "agent.json").read_text())["kind"] == "plan-network"
    again, hist2 = train_plan_network(tmp_path / "pl", cfg, tmp_path / "pn")  # the same settings: loaded
    assert hist2["reused"]


def test_bad_settings_and_command_lines_are_refused(tmp_path, capsys, shoulder_library):
    for bad, match in (
        ({"hidden": []}, "hidden"),
        ({"sobolev": -1.0}, "sobolev"),
        ({"epochs": 0}, "epochs"),
        ({"validation": 0.6}, "validation"),
        ({"feedback_from": 2.0}, "feedback_from"),
    ):
        with pytest.raises(ValueError, match=match):
            PlanNetworkConfig(**bad)
    assert main(["--library", str(tmp_path / "none"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "no plan library" in err[0]
    shoulder_library.save(tmp_path / "library.npz", {})
    assert main(["--library", str(tmp_path / "library.npz"), "--out", str(tmp_path / "y"), "--env", ELBOW]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "passive shoulder" in err[0]
    assert not (tmp_path / "y" / "agent.json").exists()
    with pytest.raises(SystemExit) as exc:
        main(["--library", "x", "--out", str(tmp_path / "z"), "--sobolev", "-1"])
    assert exc.value.code == 2
