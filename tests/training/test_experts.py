"""training.agents.experts: angle unwrapping, open-loop replay, the closed-loop expert recovering from perturbations where
the open-loop replay fails, the re-solving oracle, and the batched experts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rr_env  # noqa: F401
from expert import Problem, solve
from rr_env import integrators
from rr_env.params import ArmParams
from rr_env.tasks import Task, TaskSampler, paper_task
from training.agents.experts import ClosedLoopExpertAgent, OpenLoopExpertAgent, ResolvingExpertAgent
from training.common.observation import state_from_obs
from training.common.references import OptimalReference
from training.common.spec import EnvSpec

P = ArmParams()


@pytest.fixture(scope="module")
def shoulder():
    task = TaskSampler("shoulder", N=32).sample_many(1, 5)[0]
    return task, solve(Problem.from_task(task, "shoulder"))


@pytest.fixture(scope="module")
def elbow():
    task = paper_task(1, N=32)
    return task, solve(Problem.from_task(task, "elbow"))


def test_state_from_obs_unwraps_angles_to_the_nominal():
    x_true = np.array([7.1, -4.0, 0.3, -2.0])  # beyond (-pi, pi]
    obs = np.zeros((1, 18), dtype=np.float32)
    obs[0, :6] = [np.cos(x_true[0]), np.sin(x_true[0]), np.cos(x_true[1]), np.sin(x_true[1]), 0.3, -2.0]
    obs[0, 16] = 0.75
    nom = np.tile([7.0, -3.8, 0.0, 0.0], (17, 1))
    x, k = state_from_obs(obs, 16, nom)
    assert k[0] == 4 and np.allclose(x[0], x_true, atol=1e-6)


def _episode(agent, env_id, task, x0_offset=None, action_noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    env = gym.make(env_id)
    start = task
    if x0_offset is not None:  # perturbed start: the env runs the task from x0 + offset; the agent knows the task
        start = Task(x0=tuple(np.array(task.x0) + x0_offset), xf=task.xf, T=task.T, N=task.N)
    obs, info = env.reset(options={"task": start})
    while True:
        a, _ = agent.predict(obs)
        if action_noise:
            a = (a + action_noise * rng.standard_normal(1)).astype(np.float32)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            return info


def test_open_loop_expert_replays_the_optimum(shoulder):
    task, sol = shoulder
    agent = OpenLoopExpertAgent("RRPassiveShoulder-v0")
    agent.reset(task, solutions=[sol])
    info = _episode(agent, "RRPassiveShoulder-v0", task)
    assert info["success"] and info["energy"] == pytest.approx(sol.cost, rel=1e-6)
    with pytest.raises(ValueError, match="not a solution of this task"):
        agent.reset(Task(x0=(0, 0, 0, 0), xf=task.xf, T=task.T, N=task.N), solutions=[sol])


@pytest.mark.parametrize(
    "which, env_id, offset",
    [
        ("shoulder", "RRPassiveShoulder-v0", [0.02, -0.02, 0.05, 0.0]),
        ("elbow", "RRPassiveElbow-v0", [0.02, -0.02, 0.0, 0.05]),
    ],
)
def test_closed_loop_recovers_from_a_perturbed_start_where_open_loop_fails(which, env_id, offset, request):
    task, sol = request.getfixturevalue(which)
    off = np.array(offset)
    ol = OpenLoopExpertAgent(env_id)
    ol.reset(task, solutions=[sol])
    assert not _episode(ol, env_id, task, off)["success"]
    cl = ClosedLoopExpertAgent(env_id)
    cl.reset(task, solutions=[sol])
    info = _episode(cl, env_id, task, off)
    assert info["success"] and info["energy"] < 1.5 * sol.cost


def test_closed_loop_re_solves_outside_the_trusted_region(shoulder):
    task, sol = shoulder
    off = np.array([0.3, -0.3, 0.5, 0.5])
    cl = ClosedLoopExpertAgent("RRPassiveShoulder-v0")
    cl.reset(task, solutions=[sol])
    info = _episode(cl, "RRPassiveShoulder-v0", task, off)
    assert cl.resolves >= 1 and info["success"]
    no = ClosedLoopExpertAgent("RRPassiveShoulder-v0", resolve=False)
    no.reset(task, solutions=[sol])
    _episode(no, "RRPassiveShoulder-v0", task, off)
    assert no.resolves == 0


def test_a_batch_of_tasks_acts_as_each_task_alone_and_errors(shoulder):
    task, sol = shoulder
    env_id = "RRPassiveShoulder-v0"
    tasks = TaskSampler("shoulder", N=32).sample_many(3, 5)
    sols = [sol] + [solve(Problem.from_task(t, "shoulder")) for t in tasks[1:]]
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"tasks": tasks})
    for k in range(3):
        obs, *_ = venv.step(np.array([[s.u[k] / 400.0 + 1e-4] for s in sols]))
    batch = ClosedLoopExpertAgent(env_id)
    batch.reset(tasks, solutions=sols)
    actions, state = batch.predict(obs)
    assert state is None and actions.shape == (3, 1) and actions.dtype == np.float64
    for i, (t, s) in enumerate(zip(tasks, sols)):
        alone = ClosedLoopExpertAgent(env_id)
        alone.reset(t, solutions=[s])
        single, _ = alone.predict(obs[i])
        assert single.shape == (1,) and single[0] == actions[i, 0]
        assert single[0] == np.float32(single[0])  # the expert's actions are float32 values, as always
    with pytest.raises(ValueError, match="reset with 3 tasks"):
        batch.predict(obs[:2])
    with pytest.raises(ValueError, match="shape"):
        batch.predict(np.zeros((3, 17)))
    with pytest.raises(ValueError, match="unknown env id"):
        ClosedLoopExpertAgent("NoSuch-v0")


def test_resolving_expert_labels_a_state_off_the_plan_with_the_optimum_posed_there(shoulder):
    """The DAgger oracle's action from an off-plan state is the first control of the optimum from that state
    (same function of the state as the demonstrations); the closed-loop expert's TVLQR action is not."""
    task, sol = shoulder
    env_id = "RRPassiveShoulder-v0"
    env = gym.make(env_id)
    obs, _ = env.reset(options={"task": task})
    k = 10
    for j in range(k):
        obs, *_ = env.step(np.array([sol.u[j] / 400.0 + (0.002 if j == 0 else 0.0)], dtype=np.float32))
    x = env.unwrapped.state.copy()
    rest = solve(Problem("shoulder", tuple(x), task.xf, task.T - k * task.dt, task.N - k, P))
    assert rest.success
    ref = OptimalReference(
        task=task, J_star=sol.cost, u_star=np.asarray(sol.u), success=True, peak_torque=float(np.abs(sol.u).max())
    )
    actions = {}
    for cls in (ResolvingExpertAgent, ClosedLoopExpertAgent):
        agent = cls(env_id)
        agent.provide_references([ref])
        agent.reset(task)
        actions[cls.name] = float(agent.predict(obs[None])[0][0, 0]) * 400.0
        trusted = bool(agent.last_trusted[0])
    assert actions["resolving-expert"] == pytest.approx(rest.u[0], rel=1e-5, abs=1e-4)
    assert abs(actions["closed-loop-expert"] - rest.u[0]) > 1e-3 * max(1.0, abs(rest.u[0]))
    assert trusted  # the closed-loop expert is inside its trusted region here: its label would be kept


def _actions(agent, env_id, task, action_noise, seed=0):
    """The agent's actions along one noisy episode."""
    rng = np.random.default_rng(seed)
    env = gym.make(env_id)
    obs, _ = env.reset(options={"task": task})
    out = []
    while True:
        a, _ = agent.predict(obs)
        out.append(float(a[0]))
        obs, _, term, trunc, _ = env.step((a + action_noise * rng.standard_normal(1)).astype(np.float32))
        if term or trunc:
            return np.array(out)


def _act_state_before(self, x, k, adopt=True, plan=None):
    """TVLQRController.act_state as it was before the lean re-solve: every plan's gains applied, also at the
    step of its re-solve (where the deviation from it is zero or rounding)."""
    if plan is None:
        plan = self.plan if k >= self.plan.k0 else self.root
    if self.resolve and self.deviation(x, k, plan) > 1.0:
        new = self._resolve(plan, k, x)
        if new is not None:
            plan = new
            if adopt:
                self.plan = new
    j = min(max(k - plan.k0, 0), plan.u.shape[0] - 1)
    dx = np.asarray(x, dtype=np.float64) - plan.x[j]
    return float(plan.u[j] - plan.K[j] @ dx)


@pytest.mark.parametrize("which, env_id", [("shoulder", "RRPassiveShoulder-v0"), ("elbow", "RRPassiveElbow-v0")])
def test_re_solving_experts_act_as_with_the_certified_solve(which, env_id, request, monkeypatch):
    """The experts re-solve by expert.resolve (no certificate; a re-solved plan acts by its first control, its
    gains computed when first needed): the same actions as re-solving by expert.solve with the gains applied."""
    import training.common.tvlqr as tv

    task, sol = request.getfixturevalue(which)
    runs = {}
    for name in ("lean", "before"):
        if name == "before":
            monkeypatch.setattr(tv, "resolve", lambda p, g, o: solve(p, guess=g, options=o))
            monkeypatch.setattr(tv.TVLQRController, "act_state", _act_state_before)
        for cls in (ResolvingExpertAgent, ClosedLoopExpertAgent):
            agent = cls(env_id)
            agent.reset(task, solutions=[sol])
            runs[name, cls.name] = (_actions(agent, env_id, task, 0.05), agent.resolves)
    assert runs["lean", "resolving-expert"][1] > 0
    for cls in (ResolvingExpertAgent, ClosedLoopExpertAgent):
        lean, before = runs["lean", cls.name], runs["before", cls.name]
        assert lean[1] == before[1]
        np.testing.assert_array_equal(lean[0], before[0])


def test_a_re_solved_plan_computes_its_gains_when_first_read(shoulder):
    from training.common.tvlqr import TrackingPlan, tvlqr_gains

    task, sol = shoulder
    agent = ResolvingExpertAgent("RRPassiveShoulder-v0")
    agent.reset(task, solutions=[sol])
    c = agent.controllers[0]
    x = sol.x[3] + np.array([1e-3, 0.0, 0.0, 0.0])  # off the plan at step 3: re-solved from there
    u = c.act_state(x, 3)
    plan = c.plan
    assert c.resolves == 1 and plan.k0 == 3 and u == plan.u[0] and plan._K is None
    c.act_state(plan.x[1], 4)  # on the new plan: TVLQR, which needs the gains
    assert c.resolves == 1 and plan._K is not None
    Ak, Bk = integrators.midpoint_jacobians(P, "shoulder", plan.x, plan.u, task.dt)
    np.testing.assert_array_equal(plan.K, tvlqr_gains(Ak, Bk, task.dt, c._qf(plan.solution), c.weights))
    with pytest.raises(ValueError, match="gains"):
        TrackingPlan(0, plan.x, plan.u, None, plan.solution)


@pytest.mark.parametrize("cls", [ClosedLoopExpertAgent, ResolvingExpertAgent])
def test_the_feedback_experts_take_the_envs_tolerances(cls):
    """The terminal weight's scale is the spec's env tolerances unless given (one setting, in one place)."""
    assert cls("RRPassiveShoulder-v0").tolerances.tolist() == [1e-2] * 4
    tight = EnvSpec("RRPassiveShoulder-v0", "shoulder", 400.0, settings={"angle_tol": 3e-3, "velocity_tol": 2e-3})
    assert cls(tight).tolerances.tolist() == [3e-3, 3e-3, 2e-3, 2e-3]
    assert cls(tight, angle_tol=0.05).tolerances.tolist() == [0.05, 0.05, 2e-3, 2e-3]
    for bad in (0.0, -1.0, float("nan"), True, "0.01"):
        with pytest.raises(ValueError, match="angle_tol must be a positive finite number"):
            cls("RRPassiveShoulder-v0", angle_tol=bad)
