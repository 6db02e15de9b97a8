"""The neural plan: a fitted piece reproduces its branch's plans, the gate picks the lowest branch on atlas points,
the model and the agent round-trip through their files, the agent acts on the task's frame and refuses others."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from rr_env import ArmParams, Task
from rr_env.integrators import midpoint_step
from tests.training.small_atlas import TINY
from training.atlas.family import family_of
from training.atlas.store import BranchInfo
from training.common.provenance import settings_hash
from training.common.registry import load_agent
from training.common.spec import EnvSpec, env_spec
from training.evaluate import evaluate
from training.learners.neural_plan.agent import NeuralPlanAgent, neural_plan_spec
from training.learners.neural_plan.fit import BranchData, FitSettings, GateSettings, fit_branch, fit_gate, plan_errors
from training.learners.neural_plan.model import MLP, Gate, NeuralPlan
from training.learners.neural_plan.train import (
    NeuralPlanConfig,
    agent_env,
    atlas_identity,
    atlas_pieces,
    fit_neural_plan,
    train_neural_plan,
)

ELBOW = "RRPassiveElbow-v0"
QUICK = NeuralPlanConfig(
    hidden=[32, 32],
    adam_steps=150,
    lbfgs_steps=150,
    gate_hidden=[32, 32],
    gate_steps=600,
    piece_volume=1.0,
    margin=0.1,
    dtype="float64",
)
"""A small fit (seconds) of the tiny atlas."""


@pytest.fixture(scope="module")
def fitted(tiny_atlas):
    return fit_neural_plan(tiny_atlas, QUICK, workers=0)


@pytest.fixture(scope="module")
def trained(tiny_atlas, tmp_path_factory):
    """``(agent, hist, agent directory, atlas file)`` of the tiny atlas saved and :data:`QUICK` trained on it."""
    tmp = tmp_path_factory.mktemp("neural-plan")
    path = tiny_atlas.save(tmp / "atlas.npz")
    agent, hist = train_neural_plan(path, QUICK, tmp / "agent", workers=0)
    return agent, hist, tmp / "agent", path


def test_a_fitted_piece_reproduces_its_branchs_plans(tiny_atlas):
    """On one branch of the tiny atlas (53 rows near a switching surface) a small tanh network fitted with the
    Sobolev term by the default method gives the held-out points' torques to a fraction of a percent, the training
    rows closer still, and the final state exactly: its components are affine in the key, given by the linear skip
    connection, which the network's output does not touch."""
    a = tiny_atlas
    b = int(np.bincount(a.nodes["branch"]).argmax())
    rows = a.rows_of(b)
    nd = a.nodes
    train = BranchData(
        nd["key"][rows],
        nd["U"][rows],
        nd["X"][rows][:, -1:],
        None,
        nd["gU"][rows].astype(float),
        nd["gX"][rows][:, -1:].astype(float),
    )
    net, hist = fit_branch(train, None, FitSettings(hidden=[32, 32], adam_steps=200, lbfgs_steps=300, seed=1))
    err = plan_errors(net, train)
    assert np.median(err["U"]) < 3e-3
    assert np.max(err["X"]) < 1e-6  # the final state is the target: exact in the linear skip connection
    h = a.heldout
    r = np.flatnonzero(h.rows["branch"] == b)
    held = BranchData(
        h.keys[h.rows["point"][r]],
        h.rows["U"][r],
        h.rows["X"][r][:, -1:],
        None,
        h.rows["gU"][r],
        h.rows["gX"][r][:, -1:],
    )
    assert np.median(plan_errors(net, held)["U"]) < 1e-2


def test_the_gate_picks_the_lowest_branch_at_the_atlas_nodes(tiny_atlas, fitted):
    model, hist = fitted
    nodes = np.flatnonzero(tiny_atlas.lowest >= 0)
    keys = tiny_atlas.grid.keys()[nodes]
    picked = np.array([model.branch_of(k)[0] for k in keys])
    assert np.mean(picked == tiny_atlas.lowest[nodes]) >= 0.9
    assert hist["gate"]["train_accuracy"] >= 0.9
    assert hist["heldout"]["points"] == int(np.sum(tiny_atlas.heldout.lowest() >= 0))


def test_the_gate_chooses_only_branches_with_plan_networks(tiny_atlas):
    """A branch that is lowest nowhere gets no piece, so no plan network: it is no choice of the gate.  On keys over
    the grid and far beyond it the gate picks a branch that has a plan network; a model whose gate could choose a
    branch without one is refused."""
    extra = BranchInfo(len(tiny_atlas.branches), (-1, 1), 1, ("made up",), 0, 0, 0, 1.0, 1.0, {})
    atlas = dataclasses.replace(tiny_atlas, branches=[*tiny_atlas.branches, extra])
    cheap = dataclasses.replace(QUICK, adam_steps=20, lbfgs_steps=0, gate_steps=100)
    model, _ = fit_neural_plan(atlas, cheap, workers=0)
    assert len(model.windings) == 3
    assert model.gate.branches.tolist() == sorted(set(model.piece_branch.tolist())) == [0, 1]
    grid = np.array([[a[0], a[-1]] for a in atlas.grid.axes])
    keys = np.random.default_rng(0).uniform(grid[:, 0] - 3.0, grid[:, 1] + 3.0, (2000, 3))
    assert {model.branch_of(k)[0] for k in keys} <= {0, 1}
    three = Gate(model.gate.in_center, model.gate.in_scale, MLP([np.ones((3, 3))], [np.arange(3.0)]), [0, 1, 2])
    with pytest.raises(ValueError, match=r"^the gate chooses branches \[2\], which have no plan network$"):
        dataclasses.replace(model, gate=three)
    with pytest.raises(ValueError, match=r"^the gate has 3 outputs but 2 branches to choose from$"):
        Gate(model.gate.in_center, model.gate.in_scale, three.mlp, [0, 1])
    with pytest.raises(ValueError, match=r"^the gate's labels name branches \[2\], which are not among its choices"):
        fit_gate(keys[:3], np.array([0, 1, 2]), [0, 1], GateSettings(steps=1))


def test_a_float32_minibatch_gate_learns_what_the_full_batch_one_does_and_bad_settings_are_refused():
    """The gate's fit in float32 on minibatches (the cheap one, ``benchmarks/neural_plan_gate.py``) separates two
    regions of the key space as the default float64 full-batch fit does, and is reproducible from its seed; bad
    settings are refused with a one-line message."""
    rng = np.random.default_rng(0)
    keys = rng.uniform(-1.0, 1.0, (2000, 3))
    labels = np.where(keys[:, 0] + 0.5 * keys[:, 1] > 0.2, 4, 7)
    full, hist = fit_gate(keys, labels, [4, 7], GateSettings(hidden=[32, 32], steps=300))
    cheap, chist = fit_gate(keys, labels, [4, 7], GateSettings(hidden=[32, 32], steps=300, dtype="float32", batch=256))
    again, _ = fit_gate(keys, labels, [4, 7], GateSettings(hidden=[32, 32], steps=300, dtype="float32", batch=256))
    assert hist["train_accuracy"] >= 0.97 and chist["train_accuracy"] >= 0.97
    test = rng.uniform(-1.0, 1.0, (500, 3))
    truth = np.where(test[:, 0] + 0.5 * test[:, 1] > 0.2, 4, 7)
    for gate in (full, cheap):
        assert np.mean(gate.branches[np.argmax(gate.logits(test), 1)] == truth) >= 0.95
    assert all(np.array_equal(a, b) for a, b in zip(cheap.mlp.weights, again.mlp.weights))
    assert cheap.mlp.weights[0].dtype == np.float32
    with pytest.raises(ValueError, match=r"^GateSettings.dtype must be 'float32' or 'float64', got 'half'$"):
        GateSettings(dtype="half")
    with pytest.raises(ValueError, match=r"^GateSettings.batch must be a positive integer or None, got 0$"):
        GateSettings(batch=0)
    with pytest.raises(ValueError, match=r"^NeuralPlanConfig.gate_batch must be a positive integer or None, got True$"):
        NeuralPlanConfig(gate_batch=True)
    with pytest.raises(ValueError, match=r"^NeuralPlanConfig.gate_dtype must be 'float32' or 'float64', got 'x'$"):
        NeuralPlanConfig(gate_dtype="x")


def test_the_model_round_trips_through_its_file_in_both_precisions(fitted, tmp_path):
    model, _ = fitted
    key = np.array([1.15, 0.45, -0.05])
    path = model.save(tmp_path / "m.npz")
    back = NeuralPlan.load(path)
    for a, b in zip(model.plan(key), back.plan(key)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert back.windings == model.windings and back.labels == model.labels
    assert np.array_equal(back.gate.branches, model.gate.branches)
    assert back.parameters == model.parameters and back.nbytes == model.nbytes
    model.dtype = "float32"
    small = NeuralPlan.load(model.save(tmp_path / "m32.npz"))
    model.dtype = "float64"
    assert small.nbytes * 2 == model.nbytes
    _, U, _ = model.plan(key)
    _, U32, _ = small.plan(key)
    assert np.linalg.norm(U32 - U) <= 1e-5 * np.linalg.norm(U)  # float32 weights: a rounding far below a plan's error
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(ValueError, match="not a readable neural plan"):
        NeuralPlan.load(tmp_path / "bad.npz")


def _tasks(keys, T=1.7, theta1=0.4, mirror=False):
    s = -1.0 if mirror else 1.0
    return [Task((theta1, s * k[0], 0.0, 0.0), (theta1 + s * k[1], s * (k[0] + k[2]), 0.0, 0.0), T, 64) for k in keys]


def test_the_agent_acts_in_the_tasks_frame_and_round_trips(tiny_atlas, trained):
    """A saved agent loads (through training.load_agent) to the same actions; a task, its mirror image and its
    time-scaled and rotated copies get the same canonical plan (torques times T^2, mirrored, ...)."""
    agent, hist, out, _ = trained
    again = load_agent(out)
    assert isinstance(again, NeuralPlanAgent)
    keys = tiny_atlas.heldout.keys[:3]
    tasks = _tasks(keys)
    r1 = evaluate(agent, ELBOW, tasks, J_star=[1.0] * 3, J_star_tol=[1.0] * 3)
    r2 = evaluate(again, ELBOW, tasks, J_star=[1.0] * 3, J_star_tol=[1.0] * 3)
    assert [t["J"] for t in r1.tasks] == [t["J"] for t in r2.tasks]
    agent.reset(_tasks(keys[:1], T=1.0, theta1=0.0) + _tasks(keys[:1], T=2.0, theta1=-2.5, mirror=True))
    U1, U2 = agent.plans[0].U, agent.plans[1].U
    assert np.allclose(U2 * 2.0**2, -U1, rtol=1e-12, atol=1e-9)
    assert agent.branches[0] == agent.branches[1]
    meta = json.loads((out / "agent.json").read_text())
    assert meta["kind"] == "neural-plan" and meta["parameters"] == agent.model.parameters


def test_the_saved_config_records_the_atlas_it_was_trained_on(trained):
    """config.json holds the settings the agent's config hash is made of: its own config and the atlas's
    identity (the sha256 of the atlas file), and a second training of the same settings reuses the agent."""
    agent, _, out, atlas_path = trained
    saved = json.loads((out / "config.json").read_text())
    meta = json.loads((out / "agent.json").read_text())
    assert saved["atlas"] == atlas_identity(atlas_path) != meta["config_hash"]
    assert saved["neural_plan"] == dataclasses.asdict(QUICK)
    assert settings_hash(saved) == meta["config_hash"]
    again, hist = train_neural_plan(atlas_path, QUICK, out, workers=0)
    assert hist["reused"] and again.model.parameters == agent.model.parameters


def test_the_feedbacks_states_are_the_plans_own_motion_ending_on_the_target(fitted):
    """The states the feedback tracks are the env's midpoint map run backward from the target under the plan's
    torques: run forward from their first state they land on the target; the gains are TVLQR's along them."""
    model, _ = fitted
    agent = NeuralPlanAgent(model, ELBOW, feedback_from=0.5)
    task = Task((0.3, 1.15, 0.0, 0.0), (0.75, 1.1, 0.0, 0.0), 1.0, 64)
    agent.reset(task)
    plan = agent.plans[0]
    k0 = agent.feedback_step
    x = plan.X[0].copy()
    for k in range(k0, 64):
        x = midpoint_step(ArmParams(), "elbow", x, float(plan.U[k]), task.dt)
    assert np.allclose(x, plan.X[-1], atol=1e-9)
    assert np.allclose(
        plan.X[-1],
        [
            0.75 + 2 * np.pi * agent.model.windings[agent.branches[0]][0],
            1.1 + 2 * np.pi * agent.model.windings[agent.branches[0]][1],
            0.0,
            0.0,
        ],
        atol=1e-9,
    )
    assert plan.K.shape == (64 - k0, 4) and np.all(np.isfinite(plan.K))


def test_the_agent_refuses_tasks_outside_its_family(fitted):
    model, _ = fitted
    agent = NeuralPlanAgent(model, ELBOW)
    with pytest.raises(ValueError, match="rest to rest"):
        agent.reset(Task((0.0, 1.0, 0.5, 0.0), (0.5, 1.0, 0.0, 0.0), 1.0, 64))
    with pytest.raises(ValueError, match="N = 64"):
        agent.reset(Task((0.0, 1.0, 0.0, 0.0), (0.5, 1.0, 0.0, 0.0), 1.0, 32))
    with pytest.raises(ValueError, match="cannot act"):
        NeuralPlanAgent(model, "RRPassiveShoulder-v0")
    with pytest.raises(ValueError, match="feedback_from"):
        NeuralPlanAgent(model, ELBOW, feedback_from=1.5)
    assert family_of("elbow").covers(Task((0.0, 1.0, 0.0, 0.0), (0.5, 1.0, 0.0, 0.0), 1.0, 64)) is None


def test_the_agent_refuses_tasks_outside_the_box_its_atlas_was_built_on(fitted, tmp_path):
    """The model records its atlas's box of keys (the tiny atlas's sub-box of the family): a task whose key (mirrored
    into theta2(0) >= 0) lies outside it is refused at reset, naming the task and the box, where the networks would
    extrapolate; a task on the box's edge and the mirror image of one inside are planned."""
    model, _ = fitted
    assert model.box == tuple(tuple(b) for b in TINY.box)
    assert NeuralPlan.load(model.save(tmp_path / "m.npz")).box == model.box
    agent = NeuralPlanAgent(model, ELBOW)
    agent.reset(_tasks([[1.0, 0.6, -0.2], [1.3, 0.3, 0.1]]) + _tasks([[1.15, 0.45, -0.05]], mirror=True))
    assert len(agent.plans) == 3
    for key, what in (
        ([1.35, 0.45, -0.05], r"theta2\(0\) = 1\.35 lies outside \[1, 1\.3\]"),
        ([1.15, 0.7, -0.05], r"wrap\(theta1f - theta1\(0\)\) = 0\.7 lies outside \[0\.3, 0\.6\]"),
        ([1.15, 0.45, 0.2], r"wrap\(theta2f - theta2\(0\)\) = 0\.2 lies outside \[-0\.2, 0\.1\]"),
    ):
        for mirror in (False, True):
            (task,) = _tasks([key], mirror=mirror)
            with pytest.raises(ValueError, match=r"^task .* is outside the box of keys the neural plan was built on, "):
                agent.reset(task)
            with pytest.raises(ValueError, match=what):
                agent.reset([*_tasks([[1.15, 0.45, -0.05]]), task])
    assert agent.describe()["box"] == [list(b) for b in TINY.box]


HEAVY = ArmParams(m2=2.0)
"""Another arm than the env's default."""


def test_an_atlas_of_another_arm_or_N_trains_no_agent_for_the_env(tiny_atlas, tmp_path):
    """The atlas records its arm: an env of another arm or N than the atlas's gets no neural plan (a ValueError
    naming both, before any fit or file); an env of the atlas's arm does."""
    heavy = dataclasses.replace(tiny_atlas, params=HEAVY)
    both = r"the atlas is for RRPassiveElbow-v0 \(.*ArmParams\(m2 2\).*\) but the env of the agent is RRPassiveElbow-v0"
    with pytest.raises(ValueError, match=both + r".*: ArmParams\.m2 2 vs 1 differ$"):
        fit_neural_plan(heavy, QUICK, workers=0)
    path = heavy.save(tmp_path / "heavy.npz")
    with pytest.raises(ValueError, match=r"ArmParams\.m2 2 vs 1 differ$"):
        train_neural_plan(path, QUICK, tmp_path / "agent", workers=0)
    assert not (tmp_path / "agent" / "agent.json").exists()
    with pytest.raises(ValueError, match=r"N 64 vs 32 differ$"):
        fit_neural_plan(tiny_atlas, QUICK, spec=neural_plan_spec(ELBOW, 32), workers=0)
    with pytest.raises(ValueError, match=r"cannot train an agent of RRPassiveShoulder-v0"):
        fit_neural_plan(tiny_atlas, dataclasses.replace(QUICK, env_id="RRPassiveShoulder-v0"), workers=0)
    env = env_spec(ELBOW, params=HEAVY)
    assert agent_env(heavy, QUICK, env) == env.with_N(64)
    assert agent_env(tiny_atlas, QUICK).params == ArmParams()


def test_a_neural_plan_acts_only_in_an_env_of_its_atlas_arm(fitted, trained, tmp_path):
    """The model records its atlas's arm: an agent of it is refused for an env of another arm or N (built, or
    loaded from an agent.json whose spec says another arm), and acts with its own arm's dynamics where it fits."""
    model, _ = fitted
    assert model.params == ArmParams() and NeuralPlan.load(model.save(tmp_path / "m.npz")).params == ArmParams()
    heavy = dataclasses.replace(model, params=HEAVY)
    with pytest.raises(
        ValueError, match=r"^the neural plan \(its atlas\) is for .* but the env is .*ArmParams\.m2 2 vs 1"
    ):
        NeuralPlanAgent(heavy, ELBOW)
    with pytest.raises(ValueError, match=r"N 64 vs 32 differ$"):
        NeuralPlanAgent(model, env_spec(ELBOW, N=32))
    agent = NeuralPlanAgent(heavy, env_spec(ELBOW, params=HEAVY))
    assert agent.spec.params == HEAVY and agent.spec.N == 64
    _, _, out, _ = trained
    copy = tmp_path / "agent"
    shutil.copytree(out, copy)
    meta = json.loads((copy / "agent.json").read_text())
    assert EnvSpec.from_dict(meta["spec"]).params == ArmParams()
    meta["spec"]["params"] = HEAVY.to_dict()
    (copy / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"ArmParams\.m2 1 vs 2 differ$"):
        load_agent(copy)


def test_a_piece_of_too_few_atlas_nodes_gets_no_network(tiny_atlas):
    """Every piece trains on at least ``min_rows`` nodes (a piece of one node failed the whole fit); a setting
    below 2 is refused."""
    some = atlas_pieces(tiny_atlas, dataclasses.replace(QUICK, min_rows=2))
    need = sorted(len(rows) for _, _, rows in some)[len(some) // 2]
    fewer = atlas_pieces(tiny_atlas, dataclasses.replace(QUICK, min_rows=need))
    assert all(len(rows) >= need for _, _, rows in fewer) and len(fewer) <= len(some)
    with pytest.raises(ValueError, match="min_rows must be an integer >= 2"):
        dataclasses.replace(QUICK, min_rows=1)
