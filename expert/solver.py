"""The expert's driver: :func:`solve` a :class:`~expert.problem.Problem` and get a :class:`~expert.solution.Solution`.

:func:`solve` is the one public entry point; it picks the method of the problem's class from :data:`METHODS`,
as ``scipy.integrate.solve_ivp`` picks its method class from its ``METHODS``:

| step | what |
|------|------|
| 1 | the arguments are checked (:func:`expert.solution.check_arguments`; ``ValueError`` naming the argument) |
| 2 | target angles that count modulo 2 pi (``angles="modulo"``, the default): :func:`expert.variants.windings.search` over the target's windings, each winding's literal problem solved by steps 3-4 |
| 3 | the literal problem's class (:func:`problem_class`) picks its :class:`Method` from :data:`METHODS`; a variant solves its sub-problems (a horizon of the free-time search, the reversed final-value problem, the unconstrained start of a torque-limit continuation) by steps 3-4 again |
| 4 | a method on a fixed horizon with a full initial state (``limited``, ``plain``) runs in canonical units (:func:`expert.scaling.in_canonical_units`): the one place where the units change, once per fixed-horizon solve (the time unit depends on the horizon, so a free-time search is scaled at each horizon it solves) |

| key of :data:`METHODS` | problem class (the first that applies) | method |
|------------------------|------------------------------------------|--------|
| ``"free_time"`` | ``T`` is None (``T_bounds``, ``time_weight``) | :func:`expert.variants.free_time.solve_free_time_problem` |
| ``"final_value"`` | a free initial component (``x0`` with None) | :func:`expert.variants.final_value.solve_final_value` |
| ``"limited"`` | ``max_torque`` set | :func:`expert.variants.limits.solve_limited` |
| ``"plain"`` | everything else | :func:`expert.multistart.solve_plain` with the second-order certificate (:func:`expert.certificate.with_certificate`) |

Status codes: :mod:`expert.solution`.  ``Solution``, ``SolverOptions``, ``StartReport``, ``STATUS_MEANING``,
``SPURIOUS`` (:mod:`expert.solution`), ``REPLAY_TOL`` (:mod:`expert.multistart`) and ``with_certificate``
(:mod:`expert.certificate`) are re-exported here for the old import paths (deprecated: import them from
:mod:`expert` or their modules).
"""

from __future__ import annotations

from functools import partial
from typing import Callable, NamedTuple

from expert.certificate import with_certificate
from expert.library import default_library
from expert.multistart import REPLAY_TOL, solve_plain
from expert.problem import Problem
from expert.scaling import in_canonical_units
from expert.solution import SPURIOUS, STATUS_MEANING, Solution, SolverOptions, StartReport, check_arguments
from expert.variants import final_value, free_time, limits, windings

__all__ = ["solve", "METHODS", "Method", "problem_class",
           # re-exported for the old import paths (module docstring)
           "SolverOptions", "Solution", "StartReport", "STATUS_MEANING", "SPURIOUS", "REPLAY_TOL", "with_certificate"]


def _plain(problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None,
           solve: Callable[..., Solution] | None = None) -> Solution:
    """The plain multistart with the certificate (``solve`` unused: no sub-problems)."""
    return with_certificate(solve_plain(problem, guess=guess, options=options))


class Method(NamedTuple):
    """One entry of :data:`METHODS`."""

    run: Callable[..., Solution]
    """``run(problem, *, guess, options, solve) -> Solution``; ``solve`` solves its sub-problems (the driver's
    literal solve)."""
    canonical_units: bool
    """Run in canonical units (:mod:`expert.scaling`): a fixed horizon and a full initial state.  The other
    methods reach a fixed horizon only through their sub-problems, which the driver scales."""


METHODS: dict[str, Method] = {
    "free_time": Method(free_time.solve_free_time_problem, canonical_units=False),
    "final_value": Method(final_value.solve_final_value, canonical_units=False),
    "limited": Method(limits.solve_limited, canonical_units=True),
    "plain": Method(_plain, canonical_units=True),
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


def _solve_literal(problem: Problem, *, guess: Solution | None = None,
                   options: SolverOptions | None = None) -> Solution:
    """Steps 3-4 of the module docstring: ``problem`` with its target angles as written."""
    method = METHODS[problem_class(problem)]
    run = partial(method.run, solve=_solve_literal)
    if method.canonical_units:
        return in_canonical_units(run, problem, guess, options)
    return run(problem, guess=guess, options=options)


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
    opts = check_arguments(problem, guess, options)
    if windings.relevant(problem):
        return windings.search(problem, _solve_literal, opts, guess,
                               default_library(problem.passive) if opts.library else None)
    return _solve_literal(problem, guess=guess, options=opts)
