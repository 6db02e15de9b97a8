"""training.common.parallel: the process pool survives items that hang, crash or raise (the Ray backend is tested
with the datasets, tests/training/test_datasets.py)."""

from __future__ import annotations

import os
import signal
import time

from training.common.parallel import run_tasks


def _job(x):
    if x == "hang":
        time.sleep(60)
    if x == "crash":
        os._exit(3)
    if x == "raise":
        raise ValueError("bad item")
    return x * 2


def test_pool_survives_a_hanging_a_crashing_and_a_raising_item():
    items = [1, "hang", 2, "crash", 3, "raise", 4]
    t0 = time.monotonic()
    got = dict(run_tasks(_job, items, workers=2, timeout=1.5))
    assert time.monotonic() - t0 < 30
    assert [got[i].value for i in (0, 2, 4, 6)] == [2, 4, 6, 8]
    assert got[1].kind == "timeout" and got[3].kind == "crash" and "exit code 3" in got[3].error
    assert got[5].kind == "exception" and "bad item" in got[5].error


def _interrupted_job(x):
    os.kill(os.getpid(), signal.SIGINT)  # what Ctrl-C in a terminal sends the whole process group
    time.sleep(0.2)
    return x * 2


def test_workers_leave_ctrl_c_to_the_caller():
    """A worker signalled SIGINT finishes its item (no KeyboardInterrupt traceback from every worker); the caller,
    signalled too, stops them."""
    got = dict(run_tasks(_interrupted_job, [1, 2, 3], workers=2))
    assert [got[i].value for i in range(3)] == [2, 4, 6] and all(o.ok for o in got.values())


def test_items_sent_ahead_of_a_crash_or_timeout_still_run_once():
    """A worker holds the next item before it starts (PREFETCH): when the running item crashes or times out,
    the item waiting behind it runs on the replacement worker, and every item is reported exactly once."""
    items = [1, "crash", 2, "hang", 3, 4]
    seen = [i for i, _ in run_tasks(_job, items, workers=1, timeout=1.0)]
    assert sorted(seen) == list(range(len(items)))
    got = dict(run_tasks(_job, items, workers=1, timeout=1.0))
    assert [got[i].value for i in (0, 2, 4, 5)] == [2, 4, 6, 8]
    assert got[1].kind == "crash" and got[3].kind == "timeout"
