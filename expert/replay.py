"""Independent check of a solution: replay its torques through the environments' stepper and recompute its cost.

:func:`verify_solution` replays ``u`` with :func:`rr_env.integrators.rollout` (implicit midpoint, the same N)
from the problem's ``x0`` and compares the final state with the target over the components the solver
imposes (``Problem.solver_fixed``; a ``"modulo"`` target's angles modulo 2 pi, as the environments score
them), and recomputes ``J = T/N sum u_k^2``:

| field of :class:`Verification` | meaning |
|--------------------------------|---------|
| ``replay_error`` | largest deviation of the replayed final state from the imposed target components (inf if the replay failed) [rad, rad/s] |
| ``cost_error`` | ``|T/N sum u_k^2 - cost| / max(1, |cost|)`` [-] |
| ``ok`` | both errors ``<= tol`` |
| ``message`` | empty when ok, else what failed |

The multistart (:mod:`expert.core.multistart`) uses it to reject spurious roots of the midpoint equations, the
robustness suite (``benchmarks/expert_suite.py``) to check every returned solution.  It depends on :mod:`rr_env` only
(the problem is read through its fields), so it sits below the solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rr_env.integrators import rollout
from rr_env.tasks import angle_errors

__all__ = ["Verification", "verify_solution", "DEFAULT_TOL"]

DEFAULT_TOL = 1e-6
"""Tolerance of the replay and cost checks (the suite's default)."""


@dataclass(frozen=True)
class Verification:
    """Independent check of one solution (see the module docstring)."""

    replay_error: float
    """Max |x_replayed(T)[i] - xf[i]| over the imposed target components (inf if the replay failed)."""
    cost_error: float
    """|T/N sum u^2 - cost| / max(1, |cost|)."""
    ok: bool
    """Both errors <= tol."""
    message: str
    """Empty when ok, else what failed."""


def verify_solution(problem: Any, u: np.ndarray, cost: float, tol: float = DEFAULT_TOL) -> Verification:
    """Replay ``u`` for ``problem`` (an :class:`expert.Problem`) and recompute the cost; the target angles of a
    ``"modulo"`` problem are compared modulo 2 pi, as the environments do."""
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (problem.N,):
        return Verification(math.inf, math.inf, False, f"u has shape {u.shape}, expected ({problem.N},)")
    dt = problem.T / problem.N
    cost_error = abs(dt * float(np.sum(u * u)) - float(cost)) / max(1.0, abs(float(cost)))
    if not np.all(np.isfinite(u)):
        return Verification(math.inf, cost_error, False, "u is not finite")
    try:
        xs = rollout(
            problem.params, problem.passive, np.asarray(problem.x0, dtype=np.float64), u, dt, method="midpoint"
        )
    except Exception as exc:  # noqa: BLE001 - the midpoint iteration may fail on a wild u; that is a finding
        return Verification(math.inf, cost_error, False, f"replay failed: {exc}")
    fixed = getattr(problem, "solver_fixed", problem.fixed)
    target = np.array([0.0 if v is None else float(v) for v in problem.xf])
    e = angle_errors(xs[-1], target, getattr(problem, "angles", "literal"))  # a modulo target: any winding
    errs = [abs(float(e[i])) for i in range(4) if fixed[i]]
    replay_error = max(errs) if errs else 0.0
    if not math.isfinite(replay_error):
        replay_error = math.inf
    msgs = []
    if not replay_error <= tol:
        msgs.append(f"replay misses the target by {replay_error:.3g} > {tol:g}")
    if not cost_error <= tol:
        msgs.append(f"recomputed cost differs by {cost_error:.3g} (relative) > {tol:g}")
    return Verification(replay_error, cost_error, not msgs, "; ".join(msgs))
