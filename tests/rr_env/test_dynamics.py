"""Physics of rr_env.dynamics: structure of the model, invariants, the holonomic relation, parameter validation."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from rr_env import ArmParams
from rr_env import dynamics as D

P = ArmParams()
ODD = ArmParams(m1=2.0, m2=0.7, l1=1.3, l2=0.8, r1=0.4, r2=0.3, Iz1=0.5, Iz2=0.2)


def _states(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(-10, 10, (n, 2))])


def test_default_params_are_the_papers():
    assert (P.alpha, P.beta, P.delta) == (3.5, 0.5, 1.25)


@pytest.mark.parametrize("params", [P, ODD])
def test_mass_matrix_symmetric_positive_definite(params):
    B = D.mass_matrix(params, np.linspace(-7, 7, 301))
    assert np.allclose(B, np.swapaxes(B, -1, -2))
    assert np.all(np.linalg.eigvalsh(B) > 0)


@pytest.mark.parametrize("params", [P, ODD])
def test_bdot_minus_2c_is_skew_symmetric(params):
    x = _states()
    s = np.sin(x[:, 1])
    Bdot = np.zeros((len(x), 2, 2))  # d/dt B(theta2) = dB/dtheta2 * dtheta2
    Bdot[:, 0, 0] = -2 * params.beta * s * x[:, 3]
    Bdot[:, 0, 1] = Bdot[:, 1, 0] = -params.beta * s * x[:, 3]
    N = Bdot - 2 * D.coriolis_matrix(params, x)
    assert np.allclose(N, -np.swapaxes(N, -1, -2), atol=1e-12)
    # and C dtheta is the bias force vector
    assert np.allclose(np.einsum("nij,nj->ni", D.coriolis_matrix(params, x), x[:, 2:]), D.bias_forces(params, x))


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_forward_dynamics_solves_the_equations_of_motion(passive):
    x = _states()
    u = np.linspace(-300, 300, len(x))
    acc = D.accelerations(ODD, passive, x, u)
    lhs = np.einsum("nij,nj->ni", D.mass_matrix(ODD, x[:, 1]), acc) + D.bias_forces(ODD, x)
    assert np.allclose(lhs, D.joint_torques(passive, u), atol=1e-9)
    tau = D.joint_torques(passive, u)
    assert np.all(tau[:, 1 - D.actuated_index(passive)] == 0.0)


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_power_balance_and_momentum(passive):
    """dE/dt = tau . dtheta (no gravity, no friction); with a passive shoulder dp/dt = 0 for any elbow torque."""
    x = _states()
    u = np.linspace(-300, 300, len(x))
    xdot = D.state_derivative(ODD, passive, x, u)
    h = 1e-6
    dE = (D.kinetic_energy(ODD, x + h * xdot) - D.kinetic_energy(ODD, x - h * xdot)) / (2 * h)
    power = np.sum(D.joint_torques(passive, u) * x[:, 2:], axis=1)
    assert np.allclose(dE, power, rtol=1e-6, atol=1e-5)
    dp = (D.shoulder_momentum(ODD, x + h * xdot) - D.shoulder_momentum(ODD, x - h * xdot)) / (2 * h)
    if passive == "shoulder":
        assert np.allclose(dp, 0.0, atol=1e-5)
    else:
        assert np.allclose(dp, u, rtol=1e-6, atol=1e-5)  # dp/dt = tau1 for the actuated shoulder


def test_batched_and_single_state_agree():
    x = _states(20)
    u = np.linspace(-50, 50, 20)
    for passive in ("elbow", "shoulder"):
        batched = D.state_derivative(P, passive, x, u)
        single = np.stack([D.state_derivative(P, passive, xi, float(ui)) for xi, ui in zip(x, u)])
        assert np.allclose(batched, single, rtol=0, atol=1e-12)
        # float kernels (the single-env fast path) agree with the array path
        a1, a2 = D.accelerations_c(P, passive, float(x[3, 1]), float(x[3, 2]), float(x[3, 3]), float(u[3]))
        assert np.allclose([a1, a2], batched[3, 2:], atol=1e-12)
    assert np.allclose(D.kinetic_energy(P, x), [D.kinetic_energy(P, xi) for xi in x])
    assert D.kinetic_energy(P, x.reshape(4, 5, 4)).shape == (4, 5)


@pytest.mark.parametrize("params", [P, ODD])
def test_holonomic_offset_matches_quadrature(params):
    a, b, d = params.alpha, params.beta, params.delta
    for t in [-9.0, -math.pi, -1.0, 0.3, math.pi / 2, math.pi, 2.5, 7.0]:
        q, _ = quad(
            lambda s: -(d + b * math.cos(s)) / (a + 2 * b * math.cos(s)), 0.0, t, epsabs=1e-13, epsrel=1e-13, limit=200
        )
        assert float(D.holonomic_offset(params, t)) == pytest.approx(q, abs=1e-11)


def test_eq62_at_theta2_pi():
    """The paper: from rest at theta = 0, theta2 = pi gives theta1 = -1.10248 rad (after eq. 62)."""
    assert float(D.holonomic_theta1(P, np.zeros(4), math.pi)) == pytest.approx(-1.10248, abs=5e-6)
    # the paper's closed form (62) with c2 = 0, valid for |theta2| < pi (tanh^-1 of an imaginary argument)
    a, b, d = P.alpha, P.beta, P.delta
    for t in (-2.0, 0.5, 3.0):
        r = np.sqrt(complex(4 * b * b - a * a))
        paper = ((a - 2 * d) * np.arctanh((2 * b - a) / r * math.tan(t / 2)) / r - t / 2).real
        assert float(D.holonomic_offset(P, t)) == pytest.approx(paper, abs=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"m1": 0.0}, "m1"),
        ({"l2": -1.0}, "l2"),
        ({"Iz1": math.nan}, "Iz1"),
        ({"r2": 1.5}, "r2"),
        ({"r1": -0.1}, "r1"),
        ({"m2": "1"}, "m2"),
        ({"Iz2": math.inf}, "Iz2"),
    ],
)
def test_arm_params_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"ArmParams\.{field}"):
        ArmParams(**kwargs)


def test_passive_validation():
    with pytest.raises(ValueError, match="passive must be"):
        D.accelerations(P, "wrist", np.zeros(4), 0.0)
    with pytest.raises(ValueError, match="4 components"):
        D.kinetic_energy(P, np.zeros(3))
