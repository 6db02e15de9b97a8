"""The expert's library of solved tasks (memory of motion): its keys' invariances, its storage and its use by the
cold solve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from expert import Problem, SolverOptions, solve
from expert.library import OPTIMUM_TOL, Library, default_library, redundant
from rr_env.tasks import Task, TaskSampler
from tests.symmetries import transformed


@pytest.fixture(scope="module")
def elbow_optimum():
    task = TaskSampler("elbow").sample_many(1, 3)[0]
    sol = solve(Problem.from_task(task, "elbow"), options=SolverOptions(library_starts=0))
    assert sol.success
    return task, sol


@pytest.mark.parametrize("shift,c,mirror", [(0.7, 1.0, False), (0.0, 1.6, False), (0.0, 1.0, True), (-2.0, 0.7, True)])
def test_a_task_is_its_own_neighbour_under_theta1_shifts_time_scaling_and_the_mirror(elbow_optimum, shift, c, mirror):
    """Without gravity the optimum of the transformed task is the transformed optimum (torques / c^2, J / c^3,
    mirrored); the library finds the entry at distance 0 and the warm start from it converges to that optimum."""
    task, sol = elbow_optimum
    lib = Library.from_controls([(task, sol.u)], "elbow")
    assert len(lib) == 1
    q = transformed(task, rotate=shift, mirror=mirror, scale=c)
    starts = lib.starts(Problem.from_task(q, "elbow"), 4)
    assert len(starts) == 1 and starts[0].distance < 1e-6
    warm = solve(
        Problem.from_task(q, "elbow"), guess=starts[0].guess, options=SolverOptions(fallback=False, library_starts=0)
    )
    assert warm.success
    assert warm.cost == pytest.approx(sol.cost / c**3, rel=1e-7)
    np.testing.assert_allclose(
        warm.u, (-1.0 if mirror else 1.0) * sol.u / c**2, rtol=1e-5, atol=1e-6 * np.abs(sol.u).max()
    )


def test_entries_that_do_not_reach_their_target_or_are_not_covered_are_skipped(elbow_optimum):
    task, sol = elbow_optimum
    literal_task = Task(task.x0, task.xf, task.T, task.N, angles="literal")
    coarse = Task(task.x0, task.xf, task.T, 32)
    lib = Library.from_controls(
        [(task, np.zeros_like(sol.u)), (literal_task, sol.u), (coarse, sol.u[:32]), (task, sol.u)], "elbow"
    )
    assert len(lib) == 1
    assert not lib.covers(Problem.from_task(coarse, "elbow"))
    assert lib.starts(Problem.from_task(literal_task, "elbow"), 4) == []


def test_save_and_load_round_trip(tmp_path, elbow_optimum):
    task, sol = elbow_optimum
    lib = Library.from_controls([(task, sol.u)], "elbow")
    back = Library.load(lib.save(tmp_path / "lib.npz"))
    assert back.identity() == lib.identity() and back.identity()["entries"] == 1
    with pytest.raises(ValueError, match="not an expert library"):
        Library.load(tmp_path / "missing.npz")


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_the_package_ships_a_library_that_covers_the_sampler(passive):
    lib = default_library(passive)
    assert lib is not None and len(lib) >= 1000
    task = TaskSampler(passive).sample_many(1, 11)[0]
    starts = lib.starts(Problem.from_task(task, passive), 16)
    assert len(starts) == 16 and all(math.isfinite(s.distance) for s in starts)


def test_the_cold_solve_with_the_library_is_not_above_the_multistart_search(elbow_optimum):
    """On a task the shipped library never saw (sampler seed 3) the library's cold solve reaches an optimum at
    most as high as the multistart search's (on this task: the same one), and says where it came from."""
    task, sol = elbow_optimum
    fast = solve(Problem.from_task(task, "elbow"))
    assert fast.success and fast.cost <= sol.cost * (1 + 1e-9)
    assert "library neighbours" in fast.how


def test_a_start_is_redundant_near_a_converged_start_or_its_optimum_of_the_same_winding(elbow_optimum):
    """A start is redundant beside a converged one of the same winding when its controls ``u T^2`` lie within
    DUPLICATE_TOL of that start's (the time-scaled copy of an entry does) or within OPTIMUM_TOL of the optimum that
    start reached; controls 3 OPTIMUM_TOL off both, or another winding, are not."""
    task, sol = elbow_optimum
    c = 1.3
    lib = Library.from_controls([(task, sol.u), (Task(task.x0, task.xf, task.T * c, task.N), sol.u / c**2)], "elbow")
    entry, scaled = sorted(lib.neighbours(Problem.from_task(task, "elbow"), 2), key=lambda n: lib.T[n.entry])
    v, w = lib.scaled_controls(entry), lib.scaled_controls(scaled)
    np.testing.assert_allclose(w, v, rtol=1e-5, atol=1e-3)
    assert scaled.winding == entry.winding
    opt = sol.u * sol.problem.T**2
    converged = [(entry.winding, v, opt)]
    assert redundant(scaled.winding, w, converged)
    far = v * (1 + 3 * OPTIMUM_TOL)
    assert not redundant(entry.winding, far, converged) and not redundant(entry.winding, v, [])
    assert not redundant(scaled.winding, w, converged, duplicate_tol=0.0, optimum_tol=0.0)
    # near the optimum only: the converged start's guess is far from this one, its optimum is not
    assert redundant(entry.winding, far, [(entry.winding, v, far * (1 + 0.5 * OPTIMUM_TOL))], duplicate_tol=0.0)
    assert not redundant((entry.winding[0] + 1, entry.winding[1] - 1), w, converged)
    # the neighbours' warm starts are the library's starts
    start = lib.starts(Problem.from_task(task, "elbow"), 1)[0]
    np.testing.assert_array_equal(lib.guess(lib.neighbours(Problem.from_task(task, "elbow"), 1)[0]).u, start.guess.u)


def test_the_cold_solve_skips_redundant_starts_and_continuations_away_from_the_neighbours():
    """With the shipped library, the cold solve of a sampler task whose 16 neighbours agree on the winding skips
    the starts that would repeat a converged one and continues into no other winding; one whose neighbours lie on
    one side of the best winding continues only toward it.  The search records both."""
    task = TaskSampler("elbow").sample_many(1, 424242)[0]
    sol = solve(Problem.from_task(task, "elbow"))
    w = sol.info["windings"]
    assert sol.success and len(w["library_starts"]) == 16
    assert len({(s[0], s[1]) for s in w["library_starts"]}) == 1
    assert sorted(w["sides_skipped"]) == [[1, -1, -1], [1, -1, 1]]
    assert list(w["tried"]) == [f"{sol.winding[0]},{sol.winding[1]}"]
    assert w["redundant"] > 0 and f"({w['redundant']} redundant skipped)" in sol.how
    one_side = solve(Problem.from_task(TaskSampler("elbow").sample_many(1, 5)[0], "elbow")).info["windings"]
    k = one_side["best"]
    along = {(s[0] - k[0] > 0) - (s[0] - k[0] < 0) for s in one_side["library_starts"]} - {0}
    assert len(along) == 1 and one_side["sides_skipped"] == [[1, -1, -along.pop()]]
