"""benchmarks.windings_check --evals: an agent's success below J* is checked against the optimum of the state it
reached over every winding, not only at J*'s."""

from __future__ import annotations

from benchmarks.windings_check import below_optimum
from training.suites import load_suite

TASK = 166
"""A held-out elbow task where the full benchmark's plan library ended a whole turn of both links beyond J*'s
motion (winding (-2, 2) against (-1, 1)), inside the tolerance box, below J* and above J*_tol."""


def test_a_success_at_another_winding_is_checked_against_the_reached_states_optimum_over_windings():
    suite = load_suite("elbow-heldout", TASK + 1)
    ref = suite.references[TASK]
    row = {  # the full benchmark's plan library (seed 0) on this task, as its evaluation file records it
        "success": True,
        "task": suite.tasks[TASK].to_dict(),
        "J": 7940.3458897743785,
        "J_ratio": 7940.3458897743785 / ref.J_star_tol,
        "final_error": [0.0012375291044683934, 0.0006227809808443396, 0.00036612949881553725, 0.0005223459007877018],
    }
    rows = [{"success": False, "J_ratio": None}] * TASK + [row]
    doc = {"suite": {"name": "elbow-heldout", "n": TASK + 1}, "tasks": rows, "agent": {"kind": "plan-library"}}
    r = below_optimum(doc, "elbow")
    assert r["below_J_star"] == 1 and r["min_J_ratio_exact"] < 1.0 < r["min_J_ratio"]
    assert r["contradictions"] == []  # at J*'s winding alone the reached state's optimum is above J
