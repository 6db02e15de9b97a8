"""The plain fixed-horizon solve: warm start and multistart Newton on the discrete system (38)-(39).

This is the core of the expert: :func:`solve_plain` solves a :class:`~expert.problem.Problem` with a fixed
``T``, a full initial state and no torque limit, exactly as written (literal target angles), in the units it
is given.  :func:`expert.solve` builds everything else on it: canonical units (:mod:`expert.core.scaling`), the
second-order certificate (:mod:`expert.core.certificate`), and the problem classes of :mod:`expert.variants`.

## Algorithm

1. The discrete system (38)-(39) of :mod:`expert.core.discretization` (paper's hat-function scheme; components
   implied by the passive shoulder's conservation laws are freed and get transversality conditions).
2. With ``guess`` (a previous Solution, e.g. of a neighbouring task or another N): a warm start
   (:func:`expert.core.initial.warm_start`) and damped Newton (:func:`expert.core.newton.damped_newton_compiled`: one
   compiled loop, with chord steps that reuse the LU factorisation once the residual falls fast;
   ``iterations`` counts factorisations, the message the chord steps); if that fails, the globalised Newton
   from the same start, and if that fails too, the default starts.
3. Without a guess: ``n_starts`` default starts (:func:`expert.core.initial.default_starts`; more, up to
   ``max_starts``, while none has converged), each solved by the globalised Newton
   (:func:`expert.core.globalization.regularized_newton`, one compiled loop per start); the converged solution of
   lowest energy *whose controls replay onto the target* (:func:`expert.replay.verify_solution`: the
   env's midpoint rule, the same N, to :data:`REPLAY_TOL`; a converged start that does not is a spurious root
   of the midpoint equations and is skipped, lazily, in increasing J) is returned, and ``how`` / ``starts``
   say which start gave it and what every start did.  (Warm-start solutions are not replayed: a replay costs
   about as much as a warm solve.)  On the passive shoulder the multistart stops after its first
   :data:`AGREE` starts when all of them converged to one J that replays (most passive-shoulder problems have
   one basin); on the passive elbow every start runs.

Status codes: :mod:`expert.solution`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from expert.core import discretization as dz
from expert.core.globalization import regularized_newton
from expert.core.initial import Start, iter_default_starts, warm_start
from expert.core.newton import NewtonResult, damped_newton_compiled
from expert.core.nodes import trajectory_from_nodes
from expert.problem import Problem
from expert.replay import verify_solution
from expert.solution import SPURIOUS, Solution, SolverOptions, StartReport, check_arguments

__all__ = ["solve_plain", "REPLAY_TOL"]


def _run(disc: dz.Discretization, start: Start, method: str, opts: SolverOptions) -> tuple[NewtonResult, StartReport]:
    ws = dz.Workspace(disc)
    U0 = ws.start(start.X)
    t0 = time.perf_counter()
    if method == "newton":  # one compiled call: no NumPy floating-point warnings to silence
        res = damped_newton_compiled(ws, U0, tol=opts.tol, max_iter=opts.max_iter)
    else:
        with np.errstate(all="ignore"):  # the least-squares multiplier resets run in NumPy
            res = regularized_newton(disc, U0, tol=opts.tol, max_iter=opts.max_iter, workspace=ws)
    cost = dz.objective(disc, res.z) if np.isfinite(res.z).all() else math.inf
    rep = StartReport(
        start.label,
        method,
        res.converged,
        res.status,
        res.iterations,
        cost,
        res.residual_norm,
        time.perf_counter() - t0,
    )
    return res, rep


REPLAY_TOL = 1e-6
"""A converged start counts only when its controls, replayed by :func:`rr_env.integrators.rollout` (implicit
midpoint, same N), reach the imposed target components to this tolerance (the suite's check)."""


AGREE: dict[str, int | None] = {"elbow": None, "shoulder": 6}
"""Per passive joint: the multistart stops after its first this many default starts when every one of them
converged to the same J (to :data:`AGREE_RTOL`) and that J replays onto the target; None: every start runs
(``n_starts``, more while none converged).  Most passive-shoulder problems have one basin; on the passive elbow
the lowest J is often reached by one or two late starts.  The rules were compared on recorded multistarts:
``results/multistart_stop.md`` (``benchmarks/multistart_stop.py``; ``docs/experiments/cold-classes.md``)."""

AGREE_RTOL = 1e-8
"""Relative difference of J under which two converged starts count as reaching the same optimum (starts that
converge to one minimum agree to about 1e-12)."""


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
        _, u, _ = trajectory_from_nodes(self.disc.full(res.z), self.problem.h)
        return verify_solution(self.problem, u, float(self.problem.h * np.sum(u * u)), REPLAY_TOL).ok

    def unanimous(self, first: int) -> bool:
        """True when the attempts from index ``first`` on all converged to one J (to :data:`AGREE_RTOL`) and the
        lowest of them replays onto the target."""
        own = self.attempts[first:]
        if not all(a[0].converged for a in own):
            return False
        costs = [a[1].cost for a in own]
        c = min(costs)
        if not all(abs(v - c) <= AGREE_RTOL * abs(c) for v in costs):
            return False
        best = self.best()
        return best is not None and best >= first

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


def _solution(
    problem: Problem,
    disc: dz.Discretization,
    res: NewtonResult,
    how: str,
    reports: list[StartReport],
    t0: float,
    status: int,
    message: str,
) -> Solution:
    X, x, u, lam, cost = dz.solution_arrays(disc, res.z)
    implied = problem.implied
    err = tuple(float(x[-1, i] - problem.xf[i]) for i in implied)
    return Solution(
        problem=problem,
        t=problem.t,
        x=x,
        u=u,
        cost=float(cost),
        success=status == 0,
        status=status,
        message=message,
        iterations=res.iterations,
        residual_norm=res.residual_norm,
        residual_history=res.residual_history,
        multipliers=X[:, 5:].copy(),
        lam=lam,
        implied=implied,
        implied_error=err,
        how=how,
        starts=tuple(reports),
        seconds=time.perf_counter() - t0,
    )


def solve_plain(problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None) -> Solution:
    """Energy-optimal trajectory of the fixed-horizon, full-initial-state, unlimited ``problem`` as written
    (module docstring); ``guess`` a previous Solution to warm-start from (any task, horizon or N).  No
    certificate (``local_minimum`` None) and no change of units: :func:`expert.solve` adds both.  Never raises
    for a failed solve; invalid arguments raise ``ValueError``."""
    t0 = time.perf_counter()
    opts = check_arguments(problem, guess, options)
    if problem.T is None or problem.final_value or problem.max_torque is not None:
        raise ValueError(
            "solve_plain solves a fixed-horizon problem with a full initial state and no torque limit; "
            f"use expert.solve for {problem.describe()}"
        )
    disc = dz.Discretization.from_problem(problem)
    reports: list[StartReport] = []
    attempts: list[tuple[NewtonResult, StartReport]] = []
    imp = problem.implied
    imp_note = f"; freed implied components {list(imp)}" if imp else ""

    if guess is not None:
        start = warm_start(
            problem,
            guess.problem,
            guess.x,
            guess.u,
            guess.lam,
            label=f"warm start from a solution with N = {guess.problem.N}",
        )
        for method in ("newton", "regularized"):
            res, rep = _run(disc, start, method, opts)
            reports.append(rep)
            attempts.append((res, rep))
            if res.converged:
                how = f"{start.label} ({'damped Newton' if method == 'newton' else 'globalised Newton'}){imp_note}"
                return _solution(problem, disc, res, how, reports, t0, 0, res.message)
        if not opts.fallback:
            best = min(attempts, key=lambda a: a[0].residual_norm)
            return _solution(
                problem,
                disc,
                best[0],
                "warm start failed; no fallback",
                reports,
                t0,
                best[0].status,
                "warm start did not converge: " + best[0].message,
            )

    starts = iter_default_starts(problem, max(opts.n_starts, opts.max_starts), opts.seed)
    replay = _ReplayCheck(problem, disc, attempts)
    first = len(attempts)  # the default starts' attempts (after a failed warm start's)
    agree = AGREE.get(problem.passive)
    stopped = False
    for i, start in enumerate(starts):
        if i >= opts.n_starts and replay.best() is not None:
            break
        res, rep = _run(disc, start, "regularized", opts)
        reports.append(rep)
        attempts.append((res, rep))
        if i + 1 == agree and agree < opts.n_starts and replay.unanimous(first):
            stopped = True
            break
    best = replay.best()
    conv = [(i, a) for i, a in enumerate(attempts) if a[0].converged and i not in replay.rejected]
    n_default = opts.n_starts
    prefix = "warm start failed; " if guess is not None else ""
    spurious = (
        (
            f"; {len(replay.rejected)} converged start(s) rejected: their controls do not replay onto the "
            f"target (spurious roots)"
        )
        if replay.rejected
        else ""
    )
    if best is not None:
        res, rep = attempts[best]
        costs = sorted({round(a[1].cost, 6) for _, a in conv})
        how = (
            f"{prefix}multistart: {len(conv)}/{len(attempts)} starts converged, lowest J = {rep.cost:.6g} from "
            f"start {best} ({rep.label}); distinct J: {', '.join(f'{c:.6g}' for c in costs)}{spurious}{imp_note}"
            + (f"; stopped: the first {agree} starts all reached it" if stopped else "")
        )
        return _solution(problem, disc, res, how, reports, t0, 0, res.message)
    if replay.rejected:
        i = min(replay.rejected, key=lambda j: attempts[j][0].residual_norm)
        res, rep = attempts[i]
        msg = (
            f"every converged start ({len(replay.rejected)} of {len(attempts)}) is a spurious root: its controls do "
            f"not replay onto the target (expert.replay.verify_solution); the returned one came from '{rep.label}'"
        )
        return _solution(problem, disc, res, prefix + "multistart failed" + spurious, reports, t0, SPURIOUS, msg)
    best_res, best_rep = min(attempts, key=lambda a: a[0].residual_norm)
    msg = (
        f"no start converged ({len(attempts)} tried, {n_default} default); the smallest residual "
        f"{best_res.residual_norm:.3e} came from '{best_rep.label}': {best_res.message}"
    )
    return _solution(problem, disc, best_res, prefix + "multistart failed", reports, t0, best_res.status, msg)
