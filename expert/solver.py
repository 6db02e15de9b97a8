"""The expert's driver: :func:`solve` a :class:`~expert.problem.Problem` and get a :class:`~expert.solution.Solution`.

:func:`solve` is the one public entry point; it picks the method of the problem's class from :data:`METHODS`,
as ``scipy.integrate.solve_ivp`` picks its method class from its ``METHODS``:

| step | what |
|------|------|
| 1 | the arguments are checked (:func:`expert.solution.check_arguments`; ``ValueError`` naming the argument) |
| 2 | a target with a ``tolerance`` box: :func:`expert.variants.tolerance.search` (the exact target's optimum by steps 3-5, a descent into the box from it and from the other windings within reach, each polished by steps 4-5 on its active set; the winner's active set certified) |
| 3 | target angles that count modulo 2 pi (``angles="modulo"``, the default): :func:`expert.variants.windings.search` over the target's windings, each winding's literal problem solved by steps 4-5 |
| 4 | the literal problem's class (:func:`problem_class`) picks its :class:`Method` from :data:`METHODS`; a variant solves its sub-problems (a horizon of the free-time search, the reversed final-value problem, the unconstrained start of a torque-limit continuation) by steps 4-5 again |
| 5 | a method on a fixed horizon with a full initial state (``limited``, ``plain``) runs in canonical units (:func:`expert.core.scaling.in_canonical_units`): the one place where the units change, once per fixed-horizon solve (the time unit depends on the horizon, so a free-time search is scaled at each horizon it solves) |

| key of :data:`METHODS` | problem class (the first that applies) | method |
|------------------------|------------------------------------------|--------|
| ``"free_time"`` | ``T`` is None (``T_bounds``, ``time_weight``) | :func:`expert.variants.free_time.solve_free_time_problem` |
| ``"final_value"`` | a free initial component (``x0`` with None) | :func:`expert.variants.final_value.solve_final_value` |
| ``"limited"`` | ``max_torque`` set | :func:`expert.variants.limits.solve_limited` |
| ``"plain"`` | everything else | :func:`expert.core.multistart.solve_plain`, then the second-order certificate (:func:`expert.core.certificate.with_certificate`; ``Method.certified``) |

## The lean warm re-solve

:func:`resolve` is :func:`solve` from a guess without the second-order certificate: the same steps, the same
``x``, ``u``, ``cost``, ``status`` and ``how`` (bit for bit: the certificate only reads the solution), with
``local_minimum`` None and no ``info["certificate"]``.  The certificate (a block LDL^T of the KKT matrix, a dense
eigendecomposition when a pivot is nearly singular) costs more than a warm Newton solve that starts on the
optimum (``results/certificate_cost.md``); callers that re-solve the rest of a task at every step (the closed-loop and
re-solving experts of :mod:`training.agents.experts`, DAgger's oracle) only need the optimum.  It is not an option of
:class:`~expert.solution.SolverOptions`, whose fields identify datasets and configurations.

Status codes: :mod:`expert.solution`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import partial
from typing import NamedTuple

from expert.core.certificate import with_certificate
from expert.core.multistart import solve_plain
from expert.core.scaling import in_canonical_units
from expert.library import default_library
from expert.problem import Problem
from expert.solution import Solution, SolverOptions, check_arguments
from expert.variants import final_value, free_time, limits, tolerance, windings

__all__ = ["solve", "resolve", "METHODS", "Method", "problem_class"]


class Method(NamedTuple):
    """One entry of :data:`METHODS`."""

    run: Callable[..., Solution]
    """``run(problem, *, guess, options, solve) -> Solution``; ``solve`` solves its sub-problems (the driver's
    literal solve); without ``solve`` for a method without sub-problems (``subproblems`` False)."""
    canonical_units: bool
    """Run in canonical units (:mod:`expert.core.scaling`): a fixed horizon and a full initial state.  The other
    methods reach a fixed horizon only through their sub-problems, which the driver scales."""
    certified: bool = False
    """The driver adds the second-order certificate (:func:`expert.core.certificate.with_certificate`) to the
    method's Solution, in the units it was solved in (not for :func:`resolve`)."""
    subproblems: bool = True
    """``run`` solves sub-problems, with the ``solve`` it is given."""


METHODS: dict[str, Method] = {
    "free_time": Method(free_time.solve_free_time_problem, canonical_units=False),
    "final_value": Method(final_value.solve_final_value, canonical_units=False),
    "limited": Method(limits.solve_limited, canonical_units=True),
    "plain": Method(solve_plain, canonical_units=True, certified=True, subproblems=False),
}
"""The method of each problem class (module docstring), keyed by :func:`problem_class`."""


def problem_class(problem: Problem) -> str:
    """The key of :data:`METHODS` for a literal ``problem``: the first that applies of ``"free_time"`` (``T`` is
    None), ``"final_value"`` (a free initial component), ``"limited"`` (``max_torque`` set), ``"plain"``."""
    if problem.T is None:
        return "free_time"
    if problem.final_value:
        return "final_value"
    if problem.max_torque is not None:
        return "limited"
    return "plain"


def _certified(run: Callable[..., Solution]) -> Callable[..., Solution]:
    def run_certified(
        problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None
    ) -> Solution:
        return with_certificate(run(problem, guess=guess, options=options))

    return run_certified


def _solve_literal(
    problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None, certify: bool = True
) -> Solution:
    """Steps 4-5 of the module docstring: ``problem`` with its target angles as written; ``certify``: add the
    certificate to the methods that have one (``Method.certified``), also in the sub-problems."""
    method = METHODS[problem_class(problem)]
    run = method.run
    if method.subproblems:
        run = partial(run, solve=_solve_literal if certify else _solve_literal_lean)
    if certify and method.certified:
        run = _certified(run)
    if method.canonical_units:
        return in_canonical_units(run, problem, guess, options)
    return run(problem, guess=guess, options=options)


_solve_literal_lean = partial(_solve_literal, certify=False)


def _certify_only(problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None) -> Solution:
    """The certificate of ``guess`` (a solution of ``problem``), nothing solved (a method for
    :func:`expert.core.scaling.in_canonical_units`)."""
    return with_certificate(guess)


def _with_winner_certificate(best: Solution) -> Solution:
    """``best`` (the winner of a plain problem's winding search, solved uncertified) with the certificate that its
    certified solve would carry: computed in the canonical units it was solved in; ``x``, ``u`` and J unchanged.
    A failed search's Solution gets the certificate's verdict on it directly (``local_minimum`` None, no units
    needed), as its certified solve gave it."""
    if not best.success:
        return with_certificate(best)
    c = in_canonical_units(_certify_only, best.problem, best)
    return replace(best, local_minimum=c.local_minimum, info={**best.info, "certificate": c.info["certificate"]})


def _solve_exact_lean(
    problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None
) -> Solution:
    """Steps 3-5 for an exact target, uncertified: the tolerance search's candidates."""
    return _solve(problem, guess, options, certify=False)


def _certified_config(best: Solution) -> Solution:
    """``best`` (a tolerance search's winner, solved uncertified) with the certificate of its active set's literal
    problem (the faces fixed, the freed components free), in the canonical units it was solved in."""
    if not best.success or best.cost == 0.0:
        return best
    landing = best.info["tolerance"]["landing"]
    config = replace(best.problem, xf=tuple(landing), tolerance=None)
    c = in_canonical_units(_certify_only, config, replace(best, problem=config))
    return replace(best, local_minimum=c.local_minimum, info={**best.info, "certificate": c.info["certificate"]})


def _solve(problem: Problem, guess: Solution | None, options: SolverOptions | None, certify: bool) -> Solution:
    opts = check_arguments(problem, guess, options)
    if problem.tolerance is not None:
        # the least energy over the tolerance box: candidates solved exactly, descents into the box, the winner's
        # active set certified
        best = tolerance.search(problem, _solve_exact_lean, _solve_literal_lean, opts, guess)
        return _certified_config(best) if certify else best
    literal_solve = _solve_literal if certify else _solve_literal_lean
    if windings.relevant(problem):
        library = default_library(problem.passive) if opts.library_starts_for(problem.passive) else None
        if certify and problem_class(problem) == "plain":
            # every winding's literal problem is plain too: solve them lean, certify the winner only (the search
            # solves up to ~20 sub-problems, and a certificate can cost a dense eigendecomposition)
            return _with_winner_certificate(windings.search(problem, _solve_literal_lean, opts, guess, library))
        return windings.search(problem, literal_solve, opts, guess, library)
    return literal_solve(problem, guess=guess, options=opts)


def solve(problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None) -> Solution:
    """Energy-optimal trajectory of ``problem`` by the paper's variational method (module docstring).

    ``guess``: a previous :class:`~expert.solution.Solution` to warm-start from (any task, horizon or N; it is
    interpolated).  ``options``: :class:`~expert.solution.SolverOptions` (defaults documented there).  Never
    raises for a failed solve: check ``success`` / ``status`` / ``message``.  Invalid arguments raise
    ``ValueError``.

    A problem whose fixed target angles count modulo 2 pi (``angles="modulo"``, the default) is solved over
    the windings of its target (:func:`expert.variants.windings.search`): the Solution is that of the
    lowest-energy winding found, ``Solution.problem`` its literal problem and ``Solution.winding`` the turns
    added.
    """
    return _solve(problem, guess, options, certify=True)


def resolve(problem: Problem, guess: Solution, options: SolverOptions | None = None) -> Solution:
    """The lean warm re-solve (module docstring): :func:`solve` ``(problem, guess=guess, options=options)``
    without the second-order certificate, for callers that re-solve the rest of a task from the current state.

    The returned Solution has the same ``x``, ``u``, ``cost``, ``status`` and ``how`` as :func:`solve`'s, with
    ``local_minimum`` None and no ``"certificate"`` in ``info``; every sub-problem it solves is uncertified too
    (the multistart after a failed warm start when ``options.fallback``, a variant's sub-problems).  ``guess``
    is required (``ValueError`` for None: a cold solve is :func:`solve`'s, and certifying it is cheap beside
    its multistart); ``options`` and every other error as for :func:`solve`.
    """
    if guess is None:
        raise ValueError(
            "resolve needs a guess (an expert.Solution to warm-start from); use expert.solve for a cold solve"
        )
    return _solve(problem, guess, options, certify=False)
