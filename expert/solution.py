"""The result and option types every layer of the expert shares: :class:`Solution`, :class:`StartReport`,
:class:`SolverOptions`, the status codes and the signature :class:`SolveFn` of a solve.

They are pure data (frozen dataclasses and named tuples) and import nothing of the expert but
:mod:`expert.problem`, so the core (:mod:`expert.core.multistart`), the problem classes (:mod:`expert.variants`) and
the driver (:func:`expert.solve`) all build on them.

## Status codes (``Solution.status``)

| code | meaning |
|------|---------|
| 0 | converged: ``||R||_inf <= tol (1 + max |u|)`` |
| 1 | no start converged; best attempt stopped at the iteration limit |
| 2 | no start converged; best attempt's line search stalled |
| 3 | no start converged; best attempt hit a singular or non-finite Newton system |
| 4 | starts converged, but every one to a spurious root: its controls, replayed by the env's midpoint rule, miss the target (:data:`expert.core.multistart.REPLAY_TOL`) |

``success`` is ``status == 0``.  A non-converged Solution still carries the last iterate of the attempt
with the smallest residual, clearly flagged; it is never returned as a success.  The problem classes use
status 1 for their own failures (a free-time search or a torque-limit continuation that did not succeed, a
winding search stopped at its limit, :data:`expert.variants.windings.MAX_WINDINGS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from numbers import Integral, Real
from typing import Any, NamedTuple, Protocol

import numpy as np

from expert.problem import Problem
from rr_env.dynamics import actuated_index
from rr_env.integrators import rollout

__all__ = [
    "SolverOptions",
    "Solution",
    "StartReport",
    "STATUS_MEANING",
    "SPURIOUS",
    "SolveFn",
    "check_arguments",
    "LIBRARY_STARTS",
    "RECORDED_NAMES",
    "guess_from_controls",
]

STATUS_MEANING = {
    0: "converged",
    1: "no start converged (iteration limit)",
    2: "no start converged (line search stalled)",
    3: "no start converged (singular Newton system)",
    4: "every converged start is a spurious root (its controls do not replay onto the target)",
}
SPURIOUS = 4


_INT_LIMITS = {
    "max_iter": (1, 10_000),
    "n_starts": (1, 1000),
    "max_starts": (1, 1000),
    "seed": (0, None),
    "library_starts": (0, 64),
}
"""Allowed ranges of :class:`SolverOptions`' integer fields (None: no upper bound)."""
LIBRARY_STARTS = {"elbow": 16, "shoulder": 2}
"""The library starts of a cold solve per passive joint when ``SolverOptions.library_starts`` is None (the
default): the fewest that keep every held-out task at its lowest known J (``benchmarks/suite_optimality.py``,
``results/suite_optimality.md``)."""
RECORDED_NAMES = {"library_starts": "library"}
"""Fields of :class:`SolverOptions` recorded under another name (:meth:`SolverOptions.to_dict`): their name when
datasets first recorded them, so that a dataset's recorded settings and hash do not change with a rename."""


@dataclass(frozen=True)
class SolverOptions:
    """Options of :func:`expert.solve` (defaults in brackets).

    | field | meaning |
    |-------|---------|
    | ``tol`` [1e-10] | convergence: ``||R||_inf <= tol * (1 + max_k |u_k|)`` (R of eq. 38-39) |
    | ``max_iter`` [200] | Newton iterations per start |
    | ``n_starts`` [16] | default starts always tried when there is no guess (the 7 of :data:`expert.core.initial.LADDER`, then random bumps) |
    | ``max_starts`` [24] | if none of them converges, further (random) starts up to this total |
    | ``seed`` [0] | seed of the random starts beyond the ladder |
    | ``fallback`` [True] | after a failed warm start, try the default starts |
    | ``library_starts`` [None] | cold solve of a sampler-like task with angles modulo 2 pi (N = 64, the default arm): warm starts from this many nearest solved tasks of :func:`expert.library.default_library` first (less the redundant ones, :func:`expert.library.redundant`), then one winding from the best toward the neighbours' windings (:func:`expert.variants.windings.search`); the winding search's multistarts only when none converges (0: the multistart search alone; None: the arm's :data:`LIBRARY_STARTS`). How often each setting finds the lowest known J of the held-out suites, and in what time: ``results/suite_optimality.md`` |

    Limits (``ValueError`` naming the field otherwise; numpy scalars accepted): ``tol`` in [1e-15, 1e-2],
    ``max_iter`` in [1, 10000], ``n_starts`` and ``max_starts`` in [1, 1000], ``seed`` an integer >= 0,
    ``library_starts`` None or in [0, 64].  Datasets record the options as :meth:`to_dict` gives them.
    """

    tol: float = 1e-10
    max_iter: int = 200
    n_starts: int = 16
    max_starts: int = 24
    seed: int = 0
    fallback: bool = True
    library_starts: int | None = None

    def library_starts_for(self, passive: str) -> int:
        """The library starts of a cold solve of the passive ``passive`` arm: ``library_starts``, or the arm's
        default (:data:`LIBRARY_STARTS`)."""
        return LIBRARY_STARTS[passive] if self.library_starts is None else self.library_starts

    def to_dict(self) -> dict[str, Any]:
        """The options as datasets record them (JSON-able, in field order): each field under its name, or under
        its name of :data:`RECORDED_NAMES` (``library_starts`` as ``"library"``); :meth:`from_dict` reads it."""
        return {RECORDED_NAMES.get(f.name, f.name): getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SolverOptions:
        """Inverse of :meth:`to_dict` (``ValueError`` for an unknown key)."""
        names = {RECORDED_NAMES.get(f.name, f.name): f.name for f in fields(cls)}
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ValueError(f"unknown SolverOptions keys {unknown}; known: {sorted(names)}")
        return cls(**{names[k]: v for k, v in d.items()})

    def __post_init__(self) -> None:
        # Limits: tol in [1e-15, 1e-2]; max_iter in [1, 10_000]; n_starts, max_starts in [1, 1000]; seed an
        # integer >= 0 (numpy's generators take no negative seeds); fallback a bool.  numpy scalars are accepted.
        # Plain Python values (the common case) are checked by type() first: the number ABCs are slow.
        tol = self.tol
        if not (type(tol) is float and 1e-15 <= tol <= 1e-2) and (
            isinstance(tol, (bool, np.bool_)) or not isinstance(tol, Real) or not 1e-15 <= float(tol) <= 1e-2
        ):
            raise ValueError(f"SolverOptions.tol must be a number in [1e-15, 1e-2], got {tol!r}")
        object.__setattr__(self, "tol", float(tol))
        for name, (lo, hi) in _INT_LIMITS.items():
            v = getattr(self, name)
            if type(v) is int and lo <= v and (hi is None or v <= hi) or (v is None and name == "library_starts"):
                continue
            if (
                isinstance(v, (bool, np.bool_))
                or not isinstance(v, Integral)
                or int(v) < lo
                or (hi is not None and int(v) > hi)
            ):
                allowed = "an integer >= 0" if hi is None else f"an integer in [{lo}, {hi}]"
                raise ValueError(f"SolverOptions.{name} must be {allowed}, got {v!r}")
            object.__setattr__(self, name, int(v))
        if not isinstance(self.fallback, (bool, np.bool_)):
            raise ValueError(f"SolverOptions.fallback must be True or False, got {self.fallback!r}")
        object.__setattr__(self, "fallback", bool(self.fallback))


class StartReport(NamedTuple):
    """What one start did."""

    label: str
    method: str
    """``"newton"`` (damped Newton, warm starts) or ``"regularized"`` (globalised Newton)."""
    converged: bool
    status: int
    iterations: int
    cost: float
    """J of the last iterate (meaningful when converged)."""
    residual_norm: float
    seconds: float


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of :func:`expert.solve`.

    | field | meaning | unit |
    |-------|---------|------|
    | ``problem`` | the Problem solved: for a request with ``angles="modulo"``, the literal problem of the winding reached (its target turned by ``winding``) | - |
    | ``winding`` | ``(k1, k2)``: whole turns added to the requested target angles (:mod:`expert.variants.windings`; ``(0, 0)`` for a literal request) | - |
    | ``t`` | node times ``(N+1,)`` | s |
    | ``x`` | states ``(N+1, 4)`` at the nodes | rad, rad/s |
    | ``u`` | torque ``(N,)``, constant on each interval (``X5'``) | N m |
    | ``cost`` | ``J = sum_k h u_k^2`` (eq. 7 by the midpoint rule) | J (N^2 m^2 s) |
    | ``success``, ``status``, ``message`` | outcome (status codes in the module docstring) | - |
    | ``iterations`` | Newton iterations of the returned attempt | - |
    | ``residual_norm``, ``residual_history`` | ``||R||_inf`` at the end / per iteration | - |
    | ``multipliers`` | ``X6..X9`` at the nodes ``(N+1, 4)`` | - |
    | ``lam`` | ``X6'..X9'`` per interval ``(N, 4)``; ``lam`` of the actuated row is ``2 u`` | - |
    | ``implied`` | target components freed because the conservation laws imply them | - |
    | ``implied_error`` | reached minus target value for each of them (discrete O(h^2) drift) | - |
    | ``how`` | how the solution was found | - |
    | ``starts`` | one :class:`StartReport` per attempt | - |
    | ``seconds`` | wall time of the solve | s |
    | ``local_minimum`` | second-order certificate (:mod:`expert.core.certificate`): ``True`` strict local minimum of the discrete problem, ``False`` saddle/maximum, ``None`` undecided | - |
    | ``info`` | extra results (JSON-able): ``"certificate"`` (verdict, inertia, method, ...), ``"free_time"`` (free-T summary), ``"on_limit"`` / ``"limits"`` (torque limits) | - |
    """

    problem: Problem
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    cost: float
    success: bool
    status: int
    message: str
    iterations: int
    residual_norm: float
    residual_history: tuple[float, ...]
    multipliers: np.ndarray
    lam: np.ndarray
    implied: tuple[int, ...]
    implied_error: tuple[float, ...]
    how: str
    starts: tuple[StartReport, ...] = field(default_factory=tuple)
    seconds: float = 0.0
    local_minimum: bool | None = None
    info: dict = field(default_factory=dict)
    winding: tuple[int, int] = (0, 0)

    @property
    def x_final(self) -> np.ndarray:
        """State at t = T."""
        return self.x[-1]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (arrays as nested lists)."""
        return {
            "problem": self.problem.to_dict(),
            "t": self.t.tolist(),
            "x": self.x.tolist(),
            "u": self.u.tolist(),
            "cost": _finite(self.cost),
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "iterations": self.iterations,
            "residual_norm": _finite(self.residual_norm),
            "residual_history": [_finite(v) for v in self.residual_history],
            "multipliers": self.multipliers.tolist(),
            "lam": self.lam.tolist(),
            "implied": list(self.implied),
            "implied_error": list(self.implied_error),
            "how": self.how,
            "starts": [{k: _finite(v) for k, v in r._asdict().items()} for r in self.starts],
            "seconds": self.seconds,
            "local_minimum": self.local_minimum,
            "info": self.info,
            "winding": list(self.winding),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Solution:
        """Inverse of :meth:`to_dict`."""
        arr = lambda k: np.asarray(d[k], dtype=np.float64)  # noqa: E731
        return cls(
            problem=Problem.from_dict(d["problem"]),
            t=arr("t"),
            x=arr("x"),
            u=arr("u"),
            cost=_nan(d["cost"]),
            success=bool(d["success"]),
            status=int(d["status"]),
            message=str(d["message"]),
            iterations=int(d["iterations"]),
            residual_norm=_nan(d["residual_norm"]),
            residual_history=tuple(_nan(v) for v in d["residual_history"]),
            multipliers=arr("multipliers"),
            lam=arr("lam"),
            implied=tuple(int(i) for i in d["implied"]),
            implied_error=tuple(float(v) for v in d["implied_error"]),
            how=str(d["how"]),
            starts=tuple(
                StartReport(**{k: (_nan(v) if k in ("cost", "residual_norm") else v) for k, v in r.items()})
                for r in d.get("starts", [])
            ),
            seconds=float(d.get("seconds", 0.0)),
            local_minimum=d.get("local_minimum"),
            info=dict(d.get("info") or {}),
            winding=tuple(int(k) for k in d.get("winding", (0, 0))),
        )


def _finite(v: Any) -> Any:
    """Non-finite floats as None (strict JSON)."""
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


class SolveFn(Protocol):
    """The signature of a solve: ``solve(problem, *, guess=None, options=None) -> Solution``.

    :func:`expert.solve` has it; the problem classes of :mod:`expert.variants` take such a callable for their
    sub-problems (a winding's literal problem, a horizon of a free-time search, a reversed final-value
    problem, the unconstrained start of a torque-limit continuation) instead of importing the driver."""

    def __call__(
        self, problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None
    ) -> Solution: ...


_DEFAULT_OPTIONS = SolverOptions()
"""The defaults, built (and validated) once: the options are frozen."""


def check_arguments(problem: Any, guess: Any, options: Any) -> SolverOptions:
    """Validate the arguments of a solve (``ValueError`` naming the argument) and return the options, defaults
    filled in (``SolverOptions()`` for None)."""
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an expert.Problem, got {type(problem).__name__}")
    if guess is not None and not isinstance(guess, Solution):
        raise ValueError(f"guess must be an expert.Solution or None, got {type(guess).__name__}")
    opts = _DEFAULT_OPTIONS if options is None else options
    if not isinstance(opts, SolverOptions):
        raise ValueError(f"options must be an expert.SolverOptions or None, got {type(opts).__name__}")
    return opts


def guess_from_controls(problem: Problem, u: np.ndarray, x: np.ndarray | None = None) -> Solution:
    """A warm-start :class:`~expert.solution.Solution` of ``problem`` from its controls ``u`` [N m] (the states
    their midpoint rollout unless ``x`` is given; multipliers zero but the actuated row's ``2 u``).  Not a
    solution: ``success`` False, for ``expert.solve(problem, guess=...)`` only."""
    u = np.asarray(u, dtype=np.float64)
    if x is None:
        x = rollout(problem.params, problem.passive, np.asarray(problem.x0, dtype=np.float64), u, problem.h)
    lam = np.zeros((problem.N, 4))
    lam[:, actuated_index(problem.passive)] = 2.0 * u
    return Solution(
        problem=problem,
        t=problem.t,
        x=np.asarray(x, dtype=np.float64),
        u=u,
        cost=float(problem.h * np.dot(u, u)),
        success=False,
        status=1,
        message="a guess from controls",
        iterations=0,
        residual_norm=math.inf,
        residual_history=(),
        multipliers=np.zeros((problem.N + 1, 4)),
        lam=lam,
        implied=problem.implied,
        implied_error=(),
        how="from controls",
    )
