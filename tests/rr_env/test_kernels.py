"""The compiled kernels (rr_env._kernels) against the NumPy reference formulas, their failure statuses, and the env
core (rr_env.core) they implement."""

import math

import numpy as np
import pytest

from rr_env import ArmParams, Task, core
from rr_env import _kernels as K
from rr_env import integrators as I
from rr_env.tasks import TaskSampler, wrap_angle
from tests.rr_env.integrators_reference import midpoint_reference, refinement_reference, rk4_reference

P = ArmParams()
ODD = ArmParams(m1=2.0, m2=0.7, l1=1.3, l2=0.8, r1=0.4, r2=0.3, Iz1=0.5, Iz2=0.2)


def _states(n, seed, speed=8.0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(-speed, speed, (n, 2))]), rng.uniform(-300, 300, n)


def _close(a, b, tol=1e-12):
    return np.all(np.abs(a - b) <= tol * (1.0 + np.abs(b)))


@pytest.mark.parametrize("params", [P, ODD])
@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_midpoint_kernel_agrees_with_the_reference_to_1e12_per_step(params, passive):
    """One state at a time the kernel runs the reference's exact iteration (bit for bit here); on a batch the
    reference stops on the batch's largest Newton step, the kernel per state: still within 1e-12."""
    x, u = _states(300, 0, speed=20.0)
    for dt, substeps in [(1 / 64, 1), (3 / 64, 1), (0.1, 3)]:
        res = I.advance(params, passive, x, u, dt, substeps=substeps)
        ok = res.status == 0
        assert ok.mean() > 0.98
        assert _close(res.x[ok], midpoint_reference(params, passive, x[ok], u[ok], dt, substeps))
        for i in list(range(0, 300, 37)) + np.flatnonzero(~ok).tolist():
            if not ok[i]:  # the reference fails on the same states
                with pytest.raises(I.MidpointDidNotConverge):
                    midpoint_reference(params, passive, x[i], float(u[i]), dt, substeps)
                continue
            single = midpoint_reference(params, passive, x[i], float(u[i]), dt, substeps)
            assert np.array_equal(I.midpoint_step(params, passive, x[i], u[i], dt, substeps), single)


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_rk4_kernel_and_refinement_agree_with_the_reference(passive):
    x, u = _states(200, 1, speed=30.0)
    assert _close(I.rk4_step(ODD, passive, x, u, 0.02, 4), rk4_reference(ODD, passive, x, u, 0.02, 4))
    for dt in (1 / 64, 3 / 64, 0.3):
        m = I.refinement(P, passive, x, u, dt, 1.0)
        assert np.array_equal(m, refinement_reference(P, passive, x, u, dt, 1.0))
    assert m.max() > 10
    assert I.refinement(P, passive, x[0], u[0], 0.3, None) == 1


def test_refined_step_equals_explicit_substeps():
    """``max_step_angle`` splits a step into refinement(...) equal midpoint substeps, per state."""
    x, u = _states(50, 2, speed=40.0)
    dt = np.linspace(0.01, 0.1, 50)
    m = I.refinement(P, "elbow", x, u, dt, 1.0)
    refined = I.step(P, "elbow", x, u, dt, max_step_angle=1.0)
    for i in range(50):
        assert np.array_equal(refined[i], I.midpoint_step(P, "elbow", x[i], u[i], dt[i], int(m[i])))


def test_parallel_and_serial_kernels_give_identical_results():
    x, u = _states(K.PARALLEL_MIN_STATES + 77, 3, speed=40.0)
    dt = np.full(len(x), 3 / 64)
    outs = []
    for kernel in (K.advance_serial, K.advance_parallel):
        out, status = np.empty_like(x), np.zeros(len(x), dtype=np.int8)
        kernel(P.alpha, P.beta, P.delta, 0, K.MIDPOINT, 1, 1.0, x, u, dt, np.ones(len(x), dtype=bool), out, status)
        outs.append((out, status))
    assert np.array_equal(outs[0][0], outs[1][0]) and np.array_equal(outs[0][1], outs[1][1])


def test_rollout_kernel_equals_repeated_steps():
    x, _ = _states(3, 4)
    u = np.random.default_rng(5).uniform(-50, 50, (20, 3))
    X = I.rollout(P, "shoulder", x, u, 0.05, max_step_angle=1.0)
    y = x
    for k in range(20):
        y = I.step(P, "shoulder", y, u[k], 0.05, max_step_angle=1.0)
        assert np.array_equal(X[k + 1], y)
    assert I.rollout(P, "elbow", x[0], u[:, 0], 0.05, "rk4", 2).shape == (21, 4)


def test_failures_are_statuses_and_one_exception_class():
    """Absurd speeds: the kernel reports a status and returns the state unchanged; step/rollout raise
    IntegrationFailed (MidpointDidNotConverge for the midpoint rule), and so does the scipy reference."""
    x = np.array([[0.0, 0.5, 1.0, 0.0], [0.0, 0.5, 1e200, 0.0], [0.0, 0.5, 1e20, 0.0]])
    res = I.advance(P, "elbow", x, 100.0, 1 / 64, max_step_angle=1.0)
    assert res.status.tolist() == [I.OK, I.NON_FINITE, I.NOT_CONVERGED] and not res.success
    assert np.array_equal(res.x[1:], x[1:]) and not np.array_equal(res.x[0], x[0])
    with pytest.raises(I.MidpointDidNotConverge, match="1 of 1 states"):
        I.step(P, "elbow", x[1], 100.0, 1 / 64)
    assert issubclass(I.MidpointDidNotConverge, I.IntegrationFailed) and issubclass(I.IntegrationFailed, RuntimeError)
    with pytest.raises(I.IntegrationFailed):
        I.rollout(P, "elbow", x[1], np.zeros(3), 1 / 64, "rk4")
    with pytest.raises(I.IntegrationFailed):
        I.reference_step(P, "elbow", x[1], 100.0, 1 / 64)
    assert I.advance(P, "elbow", x[1:2], 1.0, 0.1, "reference").status.tolist() != [I.OK]


@pytest.mark.parametrize(
    "bad, name",
    [
        ((np.array([0.0, np.nan, 0.0, 0.0]), 1.0, 0.1), "x must be finite"),
        ((np.zeros(4), np.inf, 0.1), "u must be finite"),
        ((np.zeros(4), 1.0, -0.1), "dt must be positive"),
        ((np.zeros(4), 1.0, np.nan), "dt must be finite"),
        ((np.zeros(3), 1.0, 0.1), "4 components"),
        ((np.zeros((2, 4)), np.zeros(3), 0.1), "broadcast"),
        ((np.array(["a"] * 4), 1.0, 0.1), "real numbers"),
        ((np.zeros(4, dtype=complex), 1.0, 0.1), "real numbers"),
    ],
)
def test_bad_input_raises_value_error_before_the_kernel(bad, name):
    for method in ("midpoint", "rk4", "reference"):
        with pytest.raises(ValueError, match=name):
            I.step(P, "elbow", *bad, method=method)
    with pytest.raises(ValueError, match="max_step_angle"):
        I.step(P, "elbow", np.zeros(4), 0.0, 0.1, max_step_angle=0.0)


def test_absurd_scales_end_as_integration_failure_not_a_crash():
    """Huge horizons or parameters never raise 'math domain error' inside a step: the env ends the episode with
    integration_failed (or, if the input layer rejects them, ValueError before any work)."""
    from rr_env.envs import RRArmEnv

    cases = [
        ({}, dict(x0=(0, 0, 0, 0), xf=(1.0, 0, 0, 0), T=1e300, N=64)),
        ({"params": "absurd"}, dict(x0=(0, 0, 0, 0), xf=(1.0, 0, 0, 0), T=1.0, N=64)),
    ]
    for kwargs, task in cases:
        try:
            if kwargs:
                kwargs = {"params": ArmParams(m1=1e300, m2=1e300)}
            env = RRArmEnv("elbow", task=Task(**task), **kwargs)
        except ValueError:
            continue  # rejected up front: also fine
        env.reset()
        for _ in range(64):
            obs, r, term, trunc, info = env.step(np.array([1.0], np.float32))
            if term:
                break
        assert term and (info["integration_failed"] or info["overspeed"] or not info["success"])


def test_wrap_angle_kernel_equals_tasks_wrap_angle():
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [
            rng.uniform(-100, 100, 2000),
            [
                math.pi,
                -math.pi,
                3 * math.pi,
                -3 * math.pi,
                0.0,
                -0.0,
                2 * math.pi,
                1e6,
                -1e6,
                math.nextafter(math.pi, 4),
            ],
        ]
    )
    for v in values:
        assert K.wrap_angle(float(v)) == wrap_angle(float(v)), v


def test_unchecked_sampler_tasks_equal_validated_ones():
    sampler = TaskSampler("shoulder")
    rng = np.random.default_rng(1)
    draws = np.stack([sampler.draw(rng) for _ in range(5)])
    ep = core.Episodes(5)
    ep.set_sampled(np.arange(5), sampler, draws)
    rng = np.random.default_rng(1)
    for i in range(5):
        ref = sampler.sample(rng)
        assert ep.task[i] == ref and vars(ep.task[i]) == vars(ref) and hash(ep.task[i]) == hash(ref)


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_fused_step_is_the_composition_of_the_pure_functions(passive):
    """core.step = transition, terminal, final_error, reward, observation, row by row (bit for bit)."""
    cfg = core.EnvConfig(passive, max_speed=6.0)
    tasks = TaskSampler(passive, N=5).sample_many(64, seed=0)
    ep = core.initial(tasks)
    rng = np.random.default_rng(0)
    partial = False
    for _ in range(5):
        a = rng.uniform(-1, 1, 64)
        act = ep.active.copy()
        x, k, energy = ep.x.copy(), ep.k.copy(), ep.energy.copy()
        obs = core.step(cfg, ep, a)
        res = core.transition(cfg, x, a, ep.dt)
        status = np.where(act, res.status, 0)
        x_new = np.where((act & (status == 0))[:, None], res.x, x)
        k_new = k + act
        term, over = core.terminal(cfg, x_new, status, k_new, ep.N)
        term, over = term & act, over & act
        err, pen, within = core.final_error(cfg, x_new, ep.xf, ep.fixed)
        assert np.array_equal(ep.x, x_new) and np.array_equal(ep.k, k_new) and np.array_equal(ep.status, status)
        assert np.array_equal(ep.terminated, term) and np.array_equal(ep.overspeed, over)
        assert np.array_equal(ep.error, np.where(term[:, None], err, 0.0))
        assert np.array_equal(ep.success, term & within & ~over & (status == 0))
        assert np.array_equal(ep.fixed_end, ep.fixed & term[:, None]) and ep.ended == term.sum()
        assert np.array_equal(ep.reward, np.where(act, core.reward(cfg, a, ep.dt, term, pen), 0.0))
        assert np.array_equal(ep.energy, energy + np.where(act, (a * cfg.max_torque) ** 2 * ep.dt, 0.0))
        assert np.array_equal(obs, core.observation(ep))
        partial = partial or (0 < ep.terminated.sum() < ep.active.sum())
        ep.active &= ~ep.terminated
    assert partial and not ep.active.any()
    with pytest.raises(ValueError, match="max_torque must be positive"):
        core.EnvConfig(passive, max_torque=-1.0)


# ---------------------------------------------------------------------------------------------------------
# The batch kernels' interleaved midpoint lanes, the generators' compiled draws and the episode starts
# ---------------------------------------------------------------------------------------------------------
def _advance_rows_one_by_one(args, x, u, dt, active):
    out, status = np.empty_like(x), np.zeros(len(x), dtype=np.int8)
    for i in range(len(x)):
        y1, y2, y3, y4, st = x[i, 0], x[i, 1], x[i, 2], x[i, 3], K.OK
        if active[i]:
            y1, y2, y3, y4, st = K.advance_state(*args, *x[i], u[i], dt[i])
        out[i], status[i] = (y1, y2, y3, y4), st
    return out, status


@pytest.mark.parametrize(
    "method, substeps, max_step_angle",
    [(K.MIDPOINT, 1, 1.0), (K.MIDPOINT, 2, 0.3), (K.MIDPOINT, 1, 0.0), (K.RK4, 3, 0.0)],
)
@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_batch_kernels_equal_advance_state_row_by_row(passive, method, substeps, max_step_angle):
    """advance_serial / advance_parallel run two rows' Newton iterations interleaved: bit for bit advance_state of
    each row, with refined steps (up to MAX_REFINE substeps), failures (absurd speeds, NaN), inactive rows and an
    odd number of rows."""
    n = 301
    x, u = _states(n, 3, speed=40.0)
    x[::17, 2] = 1e200  # cannot be integrated
    x[5, 3] = math.nan
    rng = np.random.default_rng(4)
    dt = rng.uniform(0.005, 0.2, n)
    active = rng.random(n) > 0.2
    args = (ODD.alpha, ODD.beta, ODD.delta, 0 if passive == "elbow" else 1, method, substeps, max_step_angle)
    ref, ref_status = _advance_rows_one_by_one(args, x, u, dt, active)
    assert len(set(ref_status.tolist())) > 1 or method == K.RK4
    for kernel in (K.advance_serial, K.advance_parallel):
        out, status = np.full_like(x, -7.0), np.full(n, 9, dtype=np.int8)
        kernel(*args, x, u, dt, active, out, status)
        assert np.array_equal(out, ref, equal_nan=True) and np.array_equal(status, ref_status)
    if method == K.MIDPOINT and max_step_angle > 0:
        assert (
            I.refinement(
                ODD, passive, x[active & (ref_status == 0)], u[active & (ref_status == 0)], 0.2, max_step_angle
            ).max()
            > 1
        )


@pytest.mark.parametrize("make", [np.random.PCG64, np.random.Philox, np.random.SFC64, np.random.MT19937])
def test_uniform_draws_are_the_generators_own(make):
    """uniform_draws calls each bit generator's own next_double: the numbers of lo + width * g.random(k), in order,
    and the generators end in the same states as after those calls (any numpy bit generator)."""
    n, k = 12, 6
    mine = [np.random.Generator(make(s)) for s in range(n)]
    theirs = [np.random.Generator(make(s)) for s in range(n)]
    entry = np.array([K.bit_generator_entry(g) for g in mine], dtype=np.uint64).T.copy()
    lo, width = np.linspace(-3.0, 1.0, k), np.linspace(0.5, 7.0, k)
    rng = np.random.default_rng(0)
    for _ in range(20):
        rows = np.flatnonzero(rng.random(n) < 0.5)
        rows = rng.permutation(rows)  # any order of rows
        out = np.empty((len(rows), k))
        K.uniform_draws(entry[0], entry[1], rows, lo, width, out)
        expected = np.array([lo + width * theirs[i].random(k) for i in rows.tolist()]).reshape(-1, k)
        assert np.array_equal(out, expected)
    assert [repr(g.bit_generator.state) for g in mine] == [repr(g.bit_generator.state) for g in theirs]


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_generators_and_set_drawn_equal_the_samplers_sample(passive):
    """Episodes.set_drawn (one compiled pass for the draws, the tasks and the episode starts) gives what single envs
    get from sampler.sample(rng) and Episodes.set_tasks: the same Task objects (fields, vars, hash), the same episode
    arrays bit for bit (targets' observation entries included), and the generators in the same states."""
    sampler = TaskSampler(passive, T_range=(0.5, 2.5), N=17)
    n = 9
    gens, ep = core.Generators(n), core.Episodes(n)
    for i in range(n):
        gens.set(i, np.random.default_rng(100 + i))
    singles = [np.random.default_rng(100 + i) for i in range(n)]
    ref = core.Episodes(n)
    rng = np.random.default_rng(5)
    for _ in range(6):
        rows = np.flatnonzero(rng.random(n) < 0.6).astype(np.int64)
        ep.set_drawn(rows, sampler, gens)
        tasks = [sampler.sample(singles[i]) for i in rows.tolist()]
        ref.set_tasks(rows, tasks)
        for i, t in zip(rows.tolist(), tasks):
            assert type(ep.task[i]) is Task and ep.task[i] == t and vars(ep.task[i]) == vars(t)
            assert hash(ep.task[i]) == hash(t) and ep.task[i].angles == "modulo"
        for name in ("x", "xf", "fixed", "wrap", "T", "N", "dt", "k", "energy", "target", "active"):
            assert np.array_equal(getattr(ep, name), getattr(ref, name)), name
    assert [repr(g.bit_generator.state) for g in gens.rngs] == [repr(g.bit_generator.state) for g in singles]
    # Generators.draw: the stacked sampler.draw of each row's generator
    rows = np.array([3, 0, 7], dtype=np.int64)
    d = gens.draw(sampler, rows)
    assert np.array_equal(d, np.stack([sampler.draw(singles[i]) for i in rows.tolist()]))
    with pytest.raises(ValueError, match="numpy Generator"):
        gens.set(0, np.random.PCG64(0))


def test_generators_create_missing_ones_and_survive_copies():
    import copy
    import pickle

    sampler = TaskSampler("shoulder")
    gens = core.Generators(4)
    gens.set(1, np.random.default_rng(1))
    d = gens.draw(sampler, np.array([0, 1, 2], dtype=np.int64))  # rows 0 and 2 get fresh-entropy generators
    assert d.shape == (3, 6) and gens.rngs[3] is None and all(g is not None for g in gens.rngs[:3])
    rows = np.arange(3, dtype=np.int64)
    for clone in (copy.deepcopy, lambda g: pickle.loads(pickle.dumps(g))):
        c = clone(gens)
        assert c.rngs[0] is not gens.rngs[0] and c.rngs[3] is None
        assert np.array_equal(c.draw(sampler, rows), gens.draw(sampler, rows))  # own generators, same streams
        assert [repr(g.bit_generator.state) for g in c.rngs[:3]] == [repr(g.bit_generator.state) for g in gens.rngs[:3]]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_parse_actions_hot_path_equals_the_general_one(dtype):
    rng = np.random.default_rng(0)
    a = (rng.uniform(-2, 2, (50, 1)) * np.array([1.0] * 49 + [-0.0])[:, None]).astype(dtype)
    a[3, 0], a[4, 0] = -1.0, 1.0
    fast = core.parse_actions(a, 50)
    general = np.clip(a[:, 0].astype(np.float64), -1.0, 1.0)
    assert fast.dtype == np.float64 and np.array_equal(fast, general)
    assert np.array_equal(np.signbit(fast), np.signbit(general))  # -0.0 stays -0.0
    assert np.array_equal(core.parse_actions(a[:, 0].copy(), 50), general)
    assert np.array_equal(core.parse_actions(np.asfortranarray(np.repeat(a, 2, axis=1))[:, :1], 50), general)
    a[7, 0] = np.nan
    with pytest.raises(ValueError, match=r"sub-env 7 got .*nan.*\(1 bad\); nothing was stepped"):
        core.parse_actions(a, 50)


def test_target_observation_is_the_numpy_formula():
    rng = np.random.default_rng(0)
    xf = rng.uniform(-7, 7, (40, 4))
    fixed = rng.random((40, 4)) < 0.6
    xf[~fixed] = np.nan
    x0 = np.where(fixed, xf, 0.0)
    expected = np.zeros((40, 10))
    expected[:, 0:4:2] = np.where(fixed[:, :2], np.cos(x0[:, :2]), 0.0)
    expected[:, 1:4:2] = np.where(fixed[:, :2], np.sin(x0[:, :2]), 0.0)
    expected[:, 4:6] = x0[:, 2:]
    expected[:, 6:10] = fixed
    assert np.array_equal(core.target_observation(xf, fixed), expected)


def test_observation_angles_are_libms_cos_and_sin():
    """The observations take each angle's cos and sin in one sincos call; its values are libm's cos and sin (as the
    kernels computed them before), bit for bit, for angles over many turns."""
    rng = np.random.default_rng(0)
    n = 4000
    x = np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-7, 7, n), rng.normal(0, 5, (n, 2))])
    x[:10, :2] = [
        [0.0, -0.0],
        [math.pi, -math.pi],
        [1e-9, 0.855],
        [2.43, -2.42],
        [1e5, 3e7],
        [0.5, 0.8554],
        [0.8555, 2.4262],
        [2.4263, 1.0],
        [-1e3, 7.0],
        [3.0, -3.0],
    ]
    ep = core.Episodes(n)
    ep.x[:] = x
    obs = core.observation(ep)
    expected = np.array([[math.cos(a), math.sin(a), math.cos(b), math.sin(b)] for a, b in x[:, :2]], dtype=np.float32)
    assert np.array_equal(obs[:, :4], expected)


@pytest.mark.parametrize(
    "params", [P, ODD, ArmParams(m1=1.0, m2=3.0, l1=0.5, l2=2.0, r1=0.25, r2=1.0, Iz1=0.0, Iz2=0.0)]
)
def test_surely_resolved_implies_refinements_own_test(params):
    """refinement skips its cos/sin where surely_resolved holds: there its own prediction (any th2) is resolved, so
    the result is the one it would compute; near the threshold and with the paper's and odd arms."""
    rng = np.random.default_rng(7)
    n = 20000
    w = rng.uniform(-30, 30, (n, 2)) * rng.choice([1e-3, 0.1, 1.0], (n, 1))
    u = rng.uniform(-500, 500, n)
    dt = rng.uniform(1e-3, 0.2, n)
    th2 = rng.uniform(-4, 4, n)
    hits = 0
    for passive in ("elbow", "shoulder"):
        act = 0 if passive == "elbow" else 1
        for i in range(n):
            args = (params.alpha, params.beta, params.delta, act)
            msa = 1.0
            if not K.surely_resolved(*args, w[i, 0], w[i, 1], u[i], dt[i], msa):
                continue
            hits += 1
            a1, a2 = K.accelerations(*args, th2[i], w[i, 0], w[i, 1], u[i])
            est = max(
                abs(w[i, 0]) * dt[i] + 0.5 * abs(a1) * dt[i] * dt[i],
                abs(w[i, 1]) * dt[i] + 0.5 * abs(a2) * dt[i] * dt[i],
            )
            assert est <= msa
        x = np.column_stack([rng.uniform(-4, 4, n), th2, w])
        for msa in (1.0, 0.1):
            assert np.array_equal(
                I.refinement(params, passive, x, u, dt, msa), refinement_reference(params, passive, x, u, dt, msa)
            )
    assert hits > n // 10
    assert not K.surely_resolved(3.5, 0.5, 1.25, 0, math.nan, 0.0, 0.0, 0.01, 1.0)
    assert not K.surely_resolved(3.5, 0.5, 1.25, 0, 0.0, 0.0, 0.0, 0.01, 1e-300)
    assert not K.surely_resolved(1.0, 0.5, 1.0, 0, 0.0, 0.0, 0.0, 0.01, 1.0)  # det_min = -0.25: no bound
