"""The expert's driver: :func:`solve` a :class:`~expert.problem.Problem` and get a :class:`Solution`.

## Algorithm

1. The discrete system (38)-(39) of :mod:`expert.discretization` (paper's hat-function scheme; components
   implied by the passive shoulder's conservation laws are freed and get transversality conditions).
2. With ``guess`` (a previous Solution, e.g. of a neighbouring task or another N): a warm start
   (:func:`expert.initial.warm_start`) and damped Newton (:func:`expert.newton.damped_newton_compiled`: the
   loop of :func:`expert.newton.damped_newton` in one compiled call, with chord steps that reuse the LU factorisation
   once the residual falls fast; ``iterations`` counts factorisations, the message the chord steps); if that
   fails, the globalised Newton from the same start, and if that fails too, the default starts.
3. Without a guess: ``n_starts`` default starts (:func:`expert.initial.default_starts`; more, up to
   ``max_starts``, while none has converged), each solved by the globalised Newton
   (:func:`expert.globalization.regularized_newton`, one compiled loop per start); the converged solution of
   lowest energy *whose controls replay onto the target* (:func:`rr_env.integrators.rollout`, the same N, to
   ``REPLAY_TOL``; a converged start that does not is a spurious root of the midpoint equations and is
   skipped, lazily, in increasing J) is returned, and ``how`` / ``starts`` say which start gave it and what
   every start did.  (Warm-start solutions are not replayed: a replay costs about as much as a warm solve.)

## Status codes (``Solution.status``)

| code | meaning |
|------|---------|
| 0 | converged: ``||R||_inf <= tol (1 + max |u|)`` |
| 1 | no start converged; best attempt stopped at the iteration limit |
| 2 | no start converged; best attempt's line search stalled |
| 3 | no start converged; best attempt hit a singular or non-finite Newton system |
| 4 | starts converged, but every one to a spurious root: its controls, replayed by the env's midpoint rule, miss the target (``REPLAY_TOL``) |

``success`` is ``status == 0``.  A non-converged Solution still carries the last iterate of the attempt
with the smallest residual, clearly flagged; it is never returned as a success.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from expert import discretization as dz
from expert import scaling as _scaling
from expert.globalization import regularized_newton
from expert.initial import Start, default_starts, warm_start
from expert.newton import NewtonResult, damped_newton_compiled
from expert.problem import Problem
from expert import windings as _windings

__all__ = ["SolverOptions", "Solution", "StartReport", "solve", "STATUS_MEANING"]

STATUS_MEANING = {
    0: "converged",
    1: "no start converged (iteration limit)",
    2: "no start converged (line search stalled)",
    3: "no start converged (singular Newton system)",
    4: "every converged start is a spurious root (its controls do not replay onto the target)",
}
SPURIOUS = 4


@dataclass(frozen=True)
class SolverOptions:
    """Options of :func:`solve` (defaults in brackets).

    | field | meaning |
    |-------|---------|
    | ``tol`` [1e-10] | convergence: ``||R||_inf <= tol * (1 + max_k |u_k|)`` (R of eq. 38-39) |
    | ``max_iter`` [200] | Newton iterations per start |
    | ``n_starts`` [16] | default starts always tried when there is no guess (the 7 of :data:`expert.initial.LADDER`, then random bumps) |
    | ``max_starts`` [24] | if none of them converges, further (random) starts up to this total |
    | ``seed`` [0] | seed of the random starts beyond the ladder |
    | ``fallback`` [True] | after a failed warm start, try the default starts |

    Limits (``ValueError`` naming the field otherwise; numpy scalars accepted): ``tol`` in [1e-15, 1e-2],
    ``max_iter`` in [1, 10000], ``n_starts`` and ``max_starts`` in [1, 1000], ``seed`` an integer >= 0.
    """

    tol: float = 1e-10
    max_iter: int = 200
    n_starts: int = 16
    max_starts: int = 24
    seed: int = 0
    fallback: bool = True

    def __post_init__(self) -> None:
        # Limits: tol in [1e-15, 1e-2]; max_iter in [1, 10_000]; n_starts, max_starts in [1, 1000]; seed an
        # integer >= 0 (numpy's generators take no negative seeds); fallback a bool.  numpy scalars are accepted.
        from numbers import Integral, Real

        tol = self.tol
        if isinstance(tol, (bool, np.bool_)) or not isinstance(tol, Real) or not 1e-15 <= float(tol) <= 1e-2:
            raise ValueError(f"SolverOptions.tol must be a number in [1e-15, 1e-2], got {tol!r}")
        object.__setattr__(self, "tol", float(tol))
        for name, hi in (("max_iter", 10_000), ("n_starts", 1000), ("max_starts", 1000), ("seed", None)):
            v = getattr(self, name)
            lo = 0 if name == "seed" else 1
            if (isinstance(v, (bool, np.bool_)) or not isinstance(v, Integral) or int(v) < lo
                    or (hi is not None and int(v) > hi)):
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
    """Result of :func:`solve`.

    | field | meaning | unit |
    |-------|---------|------|
    | ``problem`` | the Problem solved: for a request with ``angles="modulo"``, the literal problem of the winding reached (its target turned by ``winding``) | - |
    | ``winding`` | ``(k1, k2)``: whole turns added to the requested target angles (:mod:`expert.windings`; ``(0, 0)`` for a literal request) | - |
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
    | ``local_minimum`` | second-order certificate (:mod:`expert.certificate`): ``True`` strict local minimum of the discrete problem, ``False`` saddle/maximum, ``None`` undecided | - |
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
            "t": self.t.tolist(), "x": self.x.tolist(), "u": self.u.tolist(),
            "cost": _finite(self.cost), "success": self.success, "status": self.status, "message": self.message,
            "iterations": self.iterations, "residual_norm": _finite(self.residual_norm),
            "residual_history": [_finite(v) for v in self.residual_history],
            "multipliers": self.multipliers.tolist(), "lam": self.lam.tolist(),
            "implied": list(self.implied), "implied_error": list(self.implied_error),
            "how": self.how, "starts": [{k: _finite(v) for k, v in r._asdict().items()} for r in self.starts],
            "seconds": self.seconds, "local_minimum": self.local_minimum, "info": self.info,
            "winding": list(self.winding),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Solution":
        """Inverse of :meth:`to_dict`."""
        arr = lambda k: np.asarray(d[k], dtype=np.float64)  # noqa: E731
        return cls(
            problem=Problem.from_dict(d["problem"]), t=arr("t"), x=arr("x"), u=arr("u"), cost=_nan(d["cost"]),
            success=bool(d["success"]), status=int(d["status"]), message=str(d["message"]),
            iterations=int(d["iterations"]), residual_norm=_nan(d["residual_norm"]),
            residual_history=tuple(_nan(v) for v in d["residual_history"]), multipliers=arr("multipliers"),
            lam=arr("lam"), implied=tuple(int(i) for i in d["implied"]),
            implied_error=tuple(float(v) for v in d["implied_error"]), how=str(d["how"]),
            starts=tuple(StartReport(**{k: (_nan(v) if k in ("cost", "residual_norm") else v) for k, v in r.items()})
                         for r in d.get("starts", [])), seconds=float(d.get("seconds", 0.0)),
            local_minimum=d.get("local_minimum"), info=dict(d.get("info") or {}),
            winding=tuple(int(k) for k in d.get("winding", (0, 0))),
        )


def _finite(v: Any) -> Any:
    """Non-finite floats as None (strict JSON)."""
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def _run(disc: dz.Discretization, start: Start, method: str, opts: SolverOptions) -> tuple[NewtonResult, StartReport]:
    ws = dz.Workspace(disc)
    U0 = start.X[1:].copy()
    U0[-1, disc.fixed] = disc.target[disc.fixed]
    t0 = time.perf_counter()
    with np.errstate(all="ignore"):
        res = _newton(disc, ws, U0, method, opts)
    cost = dz.objective(disc, res.z) if np.all(np.isfinite(res.z)) else math.inf
    rep = StartReport(start.label, method, res.converged, res.status, res.iterations, cost, res.residual_norm,
                      time.perf_counter() - t0)
    return res, rep


def _newton(disc: dz.Discretization, ws: dz.Workspace, U0: np.ndarray, method: str, opts: SolverOptions) -> NewtonResult:
    if method == "newton":
        return damped_newton_compiled(ws, U0, tol=opts.tol, max_iter=opts.max_iter)
    return regularized_newton(disc, U0, tol=opts.tol, max_iter=opts.max_iter, workspace=ws)


REPLAY_TOL = 1e-6
"""A converged start counts only when its controls, replayed by :func:`rr_env.integrators.rollout` (implicit
midpoint, same N), reach the imposed target components to this tolerance (the suite's check)."""


class _ReplayCheck:
    """Picks the multistart's answer: the converged start of lowest J whose controls replay onto the target.

    A root of the discrete system (38)-(39) can be spurious: with large velocities the midpoint equations have
    further roots that the env's stepper (started from the previous state) never finds, and a start that
    converged to such a root would be returned as the optimum.  Replays are run lazily, in increasing J, and
    each start is replayed at most once; ``rejected`` holds the indices of converged starts that failed."""

    def __init__(self, problem: Problem, disc: dz.Discretization, attempts: list[tuple[NewtonResult, StartReport]]):
        self.problem, self.disc, self.attempts = problem, disc, attempts
        self.accepted: set[int] = set()
        self.rejected: set[int] = set()

    def replays(self, res: NewtonResult) -> bool:
        """True when the controls of ``res`` replay onto the target within :data:`REPLAY_TOL`."""
        from expert.suite import verify_solution  # noqa: PLC0415 - the suite's check, imported when first needed

        _, u, _ = dz.trajectory_from_nodes(self.disc.full(res.z), self.problem.h)
        return verify_solution(self.problem, u, float(self.problem.h * np.sum(u * u)), REPLAY_TOL).ok

    def best(self) -> int | None:
        """Index of the lowest-J converged attempt that replays, or None."""
        conv = sorted((a[1].cost, i) for i, a in enumerate(self.attempts) if a[0].converged and i not in self.rejected)
        for _, i in conv:
            if i in self.accepted:
                return i
            if self.replays(self.attempts[i][0]):
                self.accepted.add(i)
                return i
            self.rejected.add(i)
        return None


def _solution(problem: Problem, disc: dz.Discretization, res: NewtonResult, how: str,
              reports: list[StartReport], t0: float, status: int, message: str) -> Solution:
    X = disc.full(res.z)
    x, u, lam = dz.trajectory_from_nodes(X, problem.h)
    implied = problem.implied
    err = tuple(float(x[-1, i] - problem.xf[i]) for i in implied)
    sol = Solution(problem=problem, t=problem.t, x=x, u=u, cost=float(problem.h * np.sum(u * u)),
                   success=status == 0, status=status, message=message, iterations=res.iterations,
                   residual_norm=res.residual_norm, residual_history=res.residual_history,
                   multipliers=X[:, 5:].copy(), lam=lam, implied=implied, implied_error=err, how=how,
                   starts=tuple(reports), seconds=time.perf_counter() - t0)
    return with_certificate(sol)  # --- issue 9 hook: second-order certificate on every solve


def with_certificate(sol: Solution) -> Solution:
    """``sol`` with ``local_minimum`` and ``info["certificate"]`` from :func:`expert.certificate.certify`
    (about 0.4 ms at N = 64); a certificate that cannot be computed leaves ``local_minimum = None``."""
    from expert.certificate import certify

    try:
        c = certify(sol.problem, sol)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
        return replace(sol, local_minimum=None, info={**sol.info, "certificate": {"local_minimum": None,
                                                                                  "message": f"not computed: {exc}"}})
    return replace(sol, local_minimum=c.local_minimum, info={**sol.info, "certificate": c.to_dict()})


def solve(problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None) -> Solution:
    """Energy-optimal trajectory of ``problem`` by the paper's variational method (module docstring).

    ``guess``: a previous :class:`Solution` to warm-start from (any task, horizon or N; it is interpolated).
    ``options``: :class:`SolverOptions` (defaults documented there).  Never raises for a failed solve:
    check ``success`` / ``status`` / ``message``.  Invalid arguments raise ``ValueError``.

    A problem whose fixed target angles count modulo 2 pi (``angles="modulo"``, the default) is solved over
    the windings of its target (:func:`expert.windings.search`): the Solution is that of the lowest-energy
    winding found, ``Solution.problem`` its literal problem and ``Solution.winding`` the turns added.
    """
    if isinstance(problem, Problem) and _windings.relevant(problem):
        if guess is not None and not isinstance(guess, Solution):
            raise ValueError(f"guess must be an expert.Solution or None, got {type(guess).__name__}")
        opts = SolverOptions() if options is None else options
        if not isinstance(opts, SolverOptions):
            raise ValueError(f"options must be an expert.SolverOptions or None, got {type(opts).__name__}")
        return _windings.search(problem, solve, opts, guess)
    hooked = _issue9_dispatch(problem, guess, options)  # --- issue 9 hook: free final time, torque limits
    if hooked is not None:
        return hooked
    scaled = _scaling.canonical(problem, guess)  # solve in canonical units (expert.scaling), map back
    if scaled is not None:
        return scaled.restore(solve(scaled.problem, guess=scaled.guess, options=options))
    t0 = time.perf_counter()
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an expert.Problem, got {type(problem).__name__}")
    if guess is not None and not isinstance(guess, Solution):
        raise ValueError(f"guess must be an expert.Solution or None, got {type(guess).__name__}")
    opts = SolverOptions() if options is None else options
    if not isinstance(opts, SolverOptions):
        raise ValueError(f"options must be an expert.SolverOptions or None, got {type(opts).__name__}")
    disc = dz.Discretization.from_problem(problem)
    reports: list[StartReport] = []
    attempts: list[tuple[NewtonResult, StartReport]] = []
    imp = problem.implied
    imp_note = f"; freed implied components {list(imp)}" if imp else ""

    if guess is not None:
        start = warm_start(problem, guess.problem, guess.x, guess.u, guess.lam,
                           label=f"warm start from a solution with N = {guess.problem.N}")
        for method in ("newton", "regularized"):
            res, rep = _run(disc, start, method, opts)
            reports.append(rep)
            attempts.append((res, rep))
            if res.converged:
                how = f"{start.label} ({'damped Newton' if method == 'newton' else 'globalised Newton'}){imp_note}"
                return _solution(problem, disc, res, how, reports, t0, 0, res.message)
        if not opts.fallback:
            best = min(attempts, key=lambda a: a[0].residual_norm)
            return _solution(problem, disc, best[0], "warm start failed; no fallback", reports, t0,
                             best[0].status, "warm start did not converge: " + best[0].message)

    starts = default_starts(problem, max(opts.n_starts, opts.max_starts), opts.seed)
    replay = _ReplayCheck(problem, disc, attempts)
    for i, start in enumerate(starts):
        if i >= opts.n_starts and replay.best() is not None:
            break
        res, rep = _run(disc, start, "regularized", opts)
        reports.append(rep)
        attempts.append((res, rep))
    best = replay.best()
    conv = [(i, a) for i, a in enumerate(attempts) if a[0].converged and i not in replay.rejected]
    n_default = opts.n_starts
    prefix = "warm start failed; " if guess is not None else ""
    spurious = (f"; {len(replay.rejected)} converged start(s) rejected: their controls do not replay onto the "
                f"target (spurious roots)") if replay.rejected else ""
    if best is not None:
        res, rep = attempts[best]
        costs = sorted({round(a[1].cost, 6) for _, a in conv})
        how = (f"{prefix}multistart: {len(conv)}/{len(attempts)} starts converged, lowest J = {rep.cost:.6g} from "
               f"start {best} ({rep.label}); distinct J: {', '.join(f'{c:.6g}' for c in costs)}{spurious}{imp_note}")
        return _solution(problem, disc, res, how, reports, t0, 0, res.message)
    if replay.rejected:
        i = min(replay.rejected, key=lambda j: attempts[j][0].residual_norm)
        res, rep = attempts[i]
        msg = (f"every converged start ({len(replay.rejected)} of {len(attempts)}) is a spurious root: its controls do "
               f"not replay onto the target (expert.suite.verify_solution); the returned one came from '{rep.label}'")
        return _solution(problem, disc, res, prefix + "multistart failed" + spurious, reports, t0, SPURIOUS, msg)
    best_res, best_rep = min(attempts, key=lambda a: a[0].residual_norm)
    msg = (f"no start converged ({len(attempts)} tried, {n_default} default); the smallest residual "
           f"{best_res.residual_norm:.3e} came from '{best_rep.label}': {best_res.message}")
    return _solution(problem, disc, best_res, prefix + "multistart failed", reports, t0, best_res.status, msg)


def _issue9_dispatch(problem, guess, options) -> Solution | None:
    """Route the problem classes of issue 9: a free final time to :func:`expert.free_time.solve_free_time`,
    free initial components to :func:`expert.final_value.solve_final_value` (time reversal), a torque limit to
    :func:`expert.limits.solve_limited`; None for the plain problem."""
    if not isinstance(problem, Problem):
        return None
    if problem.T is None:
        from expert.free_time import FreeTimeOptions, solve_free_time

        fo = FreeTimeOptions() if options is None else FreeTimeOptions(inner=options)
        r = solve_free_time(problem, problem.T_bounds, problem.time_weight, fo)
        return replace(r.solution, info={**r.solution.info, "free_time": r.summary()})
    if problem.final_value:
        from expert.final_value import solve_final_value

        return solve_final_value(problem, guess=guess, options=options)
    if problem.max_torque is not None:
        from expert.limits import solve_limited

        return solve_limited(problem, guess=guess, options=options)
    return None
