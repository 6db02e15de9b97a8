"""Slow: the seeded robustness suite of the expert on a sample of random tasks (``make test-slow``).

The full 200-task suites per variant are run by ``python -m expert.suite`` (figures in the README); this keeps a
smaller sample under test so a regression in the initialiser or the globalisation is caught.
"""

import pytest

from expert.suite import run_suite


@pytest.mark.slow
@pytest.mark.parametrize("passive, n_tasks", [("elbow", 40), ("shoulder", 100)])
def test_default_solve_succeeds_on_random_tasks(passive, n_tasks, tmp_path):
    report = run_suite(passive, n_tasks=n_tasks, seed=0, out=tmp_path / "suite.jsonl", progress=False)
    assert report.n_tasks == n_tasks
    assert not report.false_successes  # every reported success passes the independent replay check
    assert report.success_rate >= 0.99, report.to_markdown()
    # resuming from the file solves nothing again and reports the same
    again = run_suite(passive, n_tasks=n_tasks, seed=0, out=tmp_path / "suite.jsonl", progress=False)
    assert [r.cost for r in again.results] == [r.cost for r in report.results]
