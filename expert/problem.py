"""The optimal-control problem solved by the expert (Section 4 of the paper).

    minimise  J = int_0^T u^2 dt   subject to  B(theta2) ddtheta + n(theta2, dtheta) = tau(u),
              x(0) = x0,  x_i(T) = xf_i  for every fixed component i

``tau = (u, 0)`` for the passive elbow, ``(0, u)`` for the passive shoulder.  :func:`paper_problem` gives the
paper's four problems (Section 7).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Any, NamedTuple

import numpy as np

from rr_env.dynamics import check_passive
from rr_env.params import ArmParams
from rr_env.tasks import PAPER_TASK_PASSIVE, Task, check_angles, check_N, check_T, implied_components, paper_task

__all__ = ["Problem", "paper_problem", "time_reversed", "TIME_REVERSAL", "MAX_TOLERANCE"]


def _task_error(exc: ValueError) -> ValueError:
    return ValueError(str(exc).replace("Task.", "Problem."))


@dataclass(frozen=True)
class Problem:
    """An energy-optimal trajectory-planning problem for the underactuated RR arm.

    | field | meaning | unit |
    |-------|---------|------|
    | ``passive`` | ``"elbow"`` (shoulder actuated, eq. 40) or ``"shoulder"`` (elbow actuated, eq. 56-57) | - |
    | ``x0`` | initial state (theta1, theta2, dtheta1, dtheta2); ``None`` marks a free initial component (final-value problem, :mod:`expert.variants.final_value`; then every ``xf`` component must be fixed) | rad, rad, rad/s, rad/s |
    | ``xf`` | target state; ``None`` marks a free final component (initial-value problem) | same |
    | ``T`` | horizon t_F - t_I, in ``[1e-3, 1e3]`` | s |
    | ``N`` | number of subintervals of the hat-function discretisation, an integer in ``[2, 100_000]``; ``h = T / N`` | - |
    | ``params`` | arm parameters (any :class:`rr_env.ArmParams`: the solver works in units where alpha = 3.5, :mod:`expert.core.scaling`) | - |
    | ``T_bounds`` | ``(T_min, T_max)`` for a free final time (then ``T`` must be None): :func:`expert.solve` minimises ``J + time_weight T`` over it (:mod:`expert.variants.free_time`) | s |
    | ``time_weight`` | ``w >= 0`` of the free-time objective (only with ``T_bounds``) | J/s |
    | ``max_torque`` | ``None`` or a torque limit ``u_max > 0``: ``|u| <= u_max`` by the paper's excess variables (:mod:`expert.variants.limits`) | N m |
    | ``angles`` | how fixed target angles count: ``"modulo"`` (default, as the environments score them: :func:`expert.solve` returns the lowest-energy winding, :mod:`expert.variants.windings`) or ``"literal"`` (exactly as written, the paper's problems) | - |
    | ``tolerance`` | ``None`` (default: the target exactly) or ``(tol_1, .., tol_4)``, each in ``(0, 1]``: every fixed target component may end anywhere within ``xf_i +- tol_i`` (angles modulo 2 pi as ``angles`` says), the success box of the environments; :func:`expert.solve` returns the least energy over the box (:mod:`expert.variants.tolerance`); not with free initial components or a free final time | rad, rad, rad/s, rad/s |

    Numbers may be Python or numpy scalars; state components must be finite with ``|v| <= 1e6`` (the limits
    of :mod:`rr_env.tasks`).  Construction validates everything and raises ``ValueError`` with a precise
    message: wrong lengths, NaN/inf, values out of range, ``N`` not an integer, no fixed target component, an
    unknown passive joint, and a target that the passive shoulder's conservation laws make unreachable
    (:func:`rr_env.tasks.implied_components`).  The memory and the time of a solve grow about linearly with ``N``
    (``results/expert_large_n.md``; the certificate's dense fallback only up to N = 128,
    :data:`expert.core.certificate.DENSE_MAX_N`; a winding search solves at most
    :data:`expert.variants.windings.MAX_WINDINGS` windings and refuses a plan beyond ``MAX_SPAN`` turns).
    """

    passive: str
    x0: tuple[float, float, float, float]
    xf: tuple[float | None, float | None, float | None, float | None]
    T: float | None = 1.0
    N: int = 64
    params: ArmParams = field(default_factory=ArmParams)
    T_bounds: tuple[float, float] | None = None
    time_weight: float = 0.0
    max_torque: float | None = None
    angles: str = "modulo"
    tolerance: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        check_angles(self.angles, "Problem.angles")
        object.__setattr__(self, "tolerance", _checked_tolerance(self))
        if not isinstance(self.passive, str) or self.passive not in ("elbow", "shoulder"):
            raise ValueError(f"Problem.passive must be 'elbow' or 'shoulder', got {self.passive!r}")
        check_passive(self.passive)
        if not isinstance(self.params, ArmParams):
            raise ValueError(f"Problem.params must be an rr_env.ArmParams, got {type(self.params).__name__}")
        check_N(self.N, "Problem.N", minimum=2)
        # every field is validated by the pure functions below, then stored normalised (floats, tuples)
        horizon = _checked_horizon_and_limit(self)
        object.__setattr__(self, "T_bounds", horizon.T_bounds)
        object.__setattr__(self, "time_weight", horizon.time_weight)
        object.__setattr__(self, "max_torque", horizon.max_torque)
        if _has_free_initial(self.x0):  # a final-value problem: validated as its time reversal
            rev = time_reversed(self)
            x0 = tuple(None if v is None else (rev.xf[i] if i < 2 else -rev.xf[i]) for i, v in enumerate(self.x0))
            xf = tuple(rev.x0[i] if i < 2 else -rev.x0[i] for i in range(4))
            N, T, implied = rev.N, rev.T, ()
        else:
            try:
                task = Task(x0=self.x0, xf=self.xf, T=horizon.T_check, N=self.N, angles=self.angles)
            except ValueError as exc:
                raise _task_error(exc) from None
            # raises ValueError when unreachable
            x0, xf, N, T, implied = (
                task.x0,
                task.xf,
                task.N,
                task.T,
                implied_components(task, self.passive, self.params),
            )
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "xf", xf)
        if self.T is not None:
            object.__setattr__(self, "T", T)
        object.__setattr__(self, "N", N)
        object.__setattr__(self, "_implied", implied)  # cached (the dataclass is frozen)

    # ------------------------------------------------------------------------------------------------
    @property
    def free_time(self) -> bool:
        """True when the final time is free (``T`` is None, ``T_bounds`` given)."""
        return self.T is None

    def _fixed_T(self) -> float:
        if self.T is None:
            raise ValueError(
                "this Problem has a free final time (T = None, T_bounds given): it has no fixed grid "
                "until solved; use solve(problem).problem"
            )
        return self.T

    @property
    def h(self) -> float:
        """Step of the time grid T / N [s]."""
        return self._fixed_T() / self.N

    @functools.cached_property
    def t(self) -> np.ndarray:
        """Node times ``(N + 1,)`` [s] (one read-only array per problem, shared by its solutions)."""
        t = np.linspace(0.0, self._fixed_T(), self.N + 1)
        t.setflags(write=False)
        return t

    @functools.cached_property
    def fixed(self) -> tuple[bool, bool, bool, bool]:
        """Which target components are fixed in ``xf`` (computed once per problem: the frozen fields decide it)."""
        return tuple(v is not None for v in self.xf)  # type: ignore[return-value]

    @property
    def implied(self) -> tuple[int, ...]:
        """Fixed target components implied by the conservation laws (passive shoulder); the solver frees them."""
        return self._implied  # type: ignore[attr-defined]

    @functools.cached_property
    def solver_fixed(self) -> tuple[bool, bool, bool, bool]:
        """Components the solver imposes at t = T: fixed and not implied (the others get transversality;
        computed once per problem)."""
        imp = self.implied
        return tuple(f and i not in imp for i, f in enumerate(self.fixed))  # type: ignore[return-value]

    @property
    def final_value(self) -> bool:
        """True for a final-value problem: some initial component is None (free), solved by time reversal
        (:mod:`expert.variants.final_value`)."""
        return any(v is None for v in self.x0)

    def task(self) -> Task:
        """The same problem as an :class:`rr_env.tasks.Task` (without the passive joint and the arm); a
        final-value problem has no full initial state: use :func:`expert.variants.final_value.env_task` on its Solution."""
        if self.final_value:
            raise ValueError(
                "a final-value problem (free initial components) is no env Task: solve it and use "
                "expert.variants.final_value.env_task(solution), whose x0 is the solved initial state"
            )
        return Task(x0=self.x0, xf=self.xf, T=self._fixed_T(), N=self.N, angles=self.angles)

    @classmethod
    def from_task(
        cls,
        task: Task | str,
        passive: str | Task,
        params: ArmParams | None = None,
        tolerance: tuple[float, float, float, float] | None = None,
    ) -> Problem:
        """The problem of reaching ``task``'s target with the named ``passive`` joint (its angles counted as the
        task counts them; within ``tolerance``, e.g. an env's ``EnvConfig.tolerances``, if given).
        ``Problem.from_task(passive, task)``, in the order of ``Problem(passive, ...)``, is the same."""
        if isinstance(task, str) and isinstance(passive, Task):
            task, passive = passive, task
        if not isinstance(task, Task):
            raise ValueError(f"task must be an rr_env.tasks.Task, got {type(task).__name__}")
        return cls(
            passive=passive,
            x0=task.x0,
            xf=task.xf,
            T=task.T,
            N=task.N,
            params=ArmParams() if params is None else params,
            angles=task.angles,
            tolerance=tolerance,
        )

    def exact(self) -> Problem:
        """The same problem with its target exactly (``tolerance`` None)."""
        return self if self.tolerance is None else dataclasses.replace(self, tolerance=None)

    def with_N(self, N: int) -> Problem:
        """The same problem on another grid."""
        return dataclasses.replace(self, N=N)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (free target components as ``None``)."""
        d = {
            "passive": self.passive,
            "x0": list(self.x0),
            "xf": list(self.xf),
            "T": self.T,
            "N": self.N,
            "params": self.params.to_dict(),
            "angles": self.angles,
        }
        # free-time and torque-limit fields only when set (dicts of plain problems are unchanged)
        if self.T_bounds is not None:
            d["T_bounds"], d["time_weight"] = list(self.T_bounds), self.time_weight
        if self.max_torque is not None:
            d["max_torque"] = self.max_torque
        if self.tolerance is not None:
            d["tolerance"] = list(self.tolerance)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, dict):
            raise ValueError(f"a problem dict must be a dict, got {type(d).__name__}")
        keys = {
            "passive",
            "x0",
            "xf",
            "T",
            "N",
            "params",
            "T_bounds",
            "time_weight",
            "max_torque",
            "angles",
            "tolerance",
        }
        unknown = sorted(set(d) - keys)
        if unknown:
            raise ValueError(f"unknown problem keys {unknown}; a problem dict has the keys {sorted(keys)}")
        missing = sorted({"passive", "x0", "xf"} - set(d))
        if missing:
            raise ValueError(f"problem dict is missing the keys {missing}")
        params = d.get("params")
        if params is None:
            params = ArmParams()
        elif isinstance(params, dict):
            names = set(ArmParams().to_dict())
            if set(params) - names:
                raise ValueError(f"unknown params keys {sorted(set(params) - names)}; ArmParams has {sorted(names)}")
            params = ArmParams(**params)
        tb = d.get("T_bounds")
        return cls(
            passive=d["passive"],
            x0=d["x0"],
            xf=d["xf"],
            T=d.get("T", None if tb is not None else 1.0),
            N=d.get("N", 64),
            params=params,
            T_bounds=None if tb is None else tuple(tb),
            time_weight=d.get("time_weight", 0.0),
            max_torque=d.get("max_torque"),
            angles=d.get("angles", "modulo"),
            tolerance=None if d.get("tolerance") is None else tuple(d["tolerance"]),
        )

    def describe(self) -> str:
        """One line: passive joint, x0 -> xf (free as 'free'), T, N."""
        f = lambda v: "free" if v is None else f"{v:.6g}"  # noqa: E731
        if self.T is None:
            horizon = f"T free in [{self.T_bounds[0]:g}, {self.T_bounds[1]:g}] s (w = {self.time_weight:g} J/s)"
        else:
            horizon = f"T = {self.T:g} s"
        lim = "" if self.max_torque is None else f", |u| <= {self.max_torque:g} N m"
        mod = " (angles mod 2 pi)" if self.angles == "modulo" and any(v is not None for v in self.xf[:2]) else ""
        box = "" if self.tolerance is None else f" within +-({', '.join(f'{v:g}' for v in self.tolerance)})"
        return (
            f"passive {self.passive}, x0 = ({', '.join(f(v) for v in self.x0)}) -> "
            f"xf = ({', '.join(f(v) for v in self.xf)}){box}{mod}, {horizon}, N = {self.N}{lim}"
        )


TIME_REVERSAL = np.array([1.0, 1.0, -1.0, -1.0])
"""``R``: time reversal of a state (angles kept, velocities negated).  With ``x~_j = R x_{N-j}``,
``u~_k = u_{N-1-k}`` the discrete trajectories of the arm (no gravity, no friction) map onto discrete
trajectories with the same energy (:mod:`expert.variants.final_value`)."""


def _reversed_state(v) -> tuple[float | None, ...]:
    return tuple(None if c is None else float(c) * float(TIME_REVERSAL[i]) for i, c in enumerate(v))


def _has_free_initial(x0) -> bool:
    """True when ``x0`` is a 4-sequence with a None (free) component: a final-value problem."""
    try:
        x0 = tuple(x0)
    except TypeError:
        return False
    return len(x0) == 4 and any(v is None for v in x0)


def time_reversed(problem: Problem) -> Problem:
    """The time-reversed problem of a final-value ``problem``: ``x0~ = R xf`` (all fixed), ``xf~ = R x0``
    (its free components free), the same horizon, grid, arm, torque limit and angle semantics.

    A final-value problem is validated through it (``ValueError`` with the reversed problem's message, e.g. a
    target the passive shoulder cannot reach); free components at both ends are not supported."""
    xf = tuple(problem.xf)
    if len(xf) != 4 or any(v is None for v in xf):
        raise ValueError(
            "Problem.x0 has free (None) components, so Problem.xf must fix all four components: free "
            f"components at both ends are not supported, got xf = {problem.xf!r}"
        )
    for i, v in enumerate(problem.x0):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer))):
            raise ValueError(f"Problem.x0[{i}] must be a number or None (free), got {v!r}")
    try:
        return Problem(
            problem.passive,
            _reversed_state(xf),
            _reversed_state(problem.x0),
            problem.T,
            problem.N,
            problem.params,
            problem.T_bounds,
            problem.time_weight,
            problem.max_torque,
            problem.angles,
        )
    except ValueError as exc:
        raise ValueError(
            f"{exc} (final-value problem, validated as its time reversal x0' = R xf, xf' = R x0)"
        ) from None


MAX_TOLERANCE = 1.0
"""Largest accepted ``Problem.tolerance`` component (rad or rad/s): a box well inside one turn of an angle."""


def _checked_tolerance(p: Problem) -> tuple[float, float, float, float] | None:
    """``Problem.tolerance`` validated and normalised (``ValueError`` naming the field)."""
    tol = p.tolerance
    if tol is None:
        return None
    try:
        vals = tuple(tol)
    except TypeError:
        raise ValueError(
            f"Problem.tolerance must be None or 4 numbers (one per state component), got {tol!r}"
        ) from None
    if len(vals) != 4 or not all(_number(v) for v in vals):
        raise ValueError(f"Problem.tolerance must be None or 4 numbers (one per state component), got {tol!r}")
    vals = tuple(float(v) for v in vals)
    if not all(math.isfinite(v) and 0.0 < v <= MAX_TOLERANCE for v in vals):
        raise ValueError(f"Problem.tolerance components must lie in (0, {MAX_TOLERANCE:g}], got {tol!r}")
    if p.T is None or p.T_bounds is not None:
        raise ValueError("Problem.tolerance is not supported with a free final time (T_bounds): give a fixed T")
    if _has_free_initial(p.x0):
        raise ValueError("Problem.tolerance is not supported with free initial components (a final-value problem)")
    return vals  # type: ignore[return-value]


class _Horizon(NamedTuple):
    """The validated, normalised horizon and limit fields of a Problem."""

    T_bounds: tuple[float, float] | None
    time_weight: float
    max_torque: float | None
    T_check: float
    """The horizon the task is validated with: ``T``, or the geometric mean of ``T_bounds`` for a free T."""


def _number(v) -> bool:
    return type(v) is float or type(v) is int or (isinstance(v, Real) and not isinstance(v, (bool, np.bool_)))


def _checked_horizon_and_limit(p: Problem) -> _Horizon:
    """Validate ``T`` / ``T_bounds`` / ``time_weight`` / ``max_torque`` (``ValueError`` naming the field)."""
    tb = p.T_bounds
    w = p.time_weight
    if tb is None:
        if p.T is None:
            raise ValueError(
                "Problem.T is None (free final time) but Problem.T_bounds is not given: pass "
                "T_bounds=(T_min, T_max), or a fixed T"
            )
        if not (_number(w) and float(w) == 0.0):
            raise ValueError(
                f"Problem.time_weight = {w!r} needs a free final time: pass T=None and T_bounds=(T_min, T_max)"
            )
        check_T(p.T, "Problem.T")
        T_check = p.T
    else:
        if p.T is not None:
            raise ValueError(
                f"Problem.T must be None when Problem.T_bounds is given (free final time), got T = {p.T!r}"
            )
        try:
            lo, hi = tb
        except (TypeError, ValueError):
            raise ValueError(f"Problem.T_bounds must be a pair (T_min, T_max), got {tb!r}") from None
        if not (_number(lo) and _number(hi)):
            raise ValueError(f"Problem.T_bounds must be two numbers, got {tb!r}")
        lo, hi = float(lo), float(hi)
        check_T(lo, "Problem.T_bounds[0]")
        check_T(hi, "Problem.T_bounds[1]")
        if not lo < hi:
            raise ValueError(f"Problem.T_bounds must satisfy T_min < T_max, got {tb!r}")
        if not _number(w) or not math.isfinite(float(w)) or float(w) < 0.0:
            raise ValueError(f"Problem.time_weight must be a finite number >= 0, got {w!r}")
        tb = (lo, hi)
        T_check = math.sqrt(lo * hi)
    if not _number(w):
        raise ValueError(f"Problem.time_weight must be a number, got {w!r}")
    m = p.max_torque
    if m is not None:
        if not _number(m) or not math.isfinite(float(m)) or not 0.0 < float(m) <= 1e9:
            raise ValueError(f"Problem.max_torque must be None or a number in (0, 1e9] N m, got {m!r}")
        m = float(m)
    return _Horizon(tb, float(w), m, T_check)


def paper_problem(k: int, N: int = 64, params: ArmParams | None = None) -> Problem:
    """The paper's problem ``k`` = 1..4 (eq. 54, 55, 59, 77; T = 1 s) on ``N`` subintervals.

    | k | passive | x0 | xf | paper's result (N = 64) |
    |---|---------|----|----|-------------------------|
    | 1 | elbow    | (0, -pi/2, 0, 0) | (pi/2, -pi/2, 0, 0)     | J = 34518.5 |
    | 2 | elbow    | (0, -pi/2, 0, 0) | (pi/2, -pi/2, free, 0)  | J = 5647.2 |
    | 3 | shoulder | (0, 0, 0, 0)     | (free, pi, 0, 0)        | theta1(T) = -1.10248 |
    | 4 | shoulder | (0, 0, 5, 0)     | (free, pi, free, 0)     | theta1(T) = 6.17172, dtheta1(T) = 9.00163 |
    """
    check_N(N, "Problem.N", minimum=2)
    task = paper_task(k, N=N)
    return Problem.from_task(task, PAPER_TASK_PASSIVE[int(k)], params)
