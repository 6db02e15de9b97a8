"""Ctrl-C in the expert's command lines (``python -m expert``, ``python -m expert.suite``).

Python delivers a ``KeyboardInterrupt`` only between two bytecodes of the main thread, so a Ctrl-C used to wait
until the compiled call it arrived in returned -- one numba call runs a whole Newton start, tens of seconds
at large N -- and then printed a traceback.  Here the work runs in a worker thread (:func:`run_interruptibly`)
while the main thread waits for it in short joins, where the interrupt is raised at once: the compiled kernels
release the GIL (``nogil``, :mod:`expert._kernels`), Python code between them gives it up every few
milliseconds, and so does LAPACK.  The command prints one line (``python -m expert solve: interrupted
(Ctrl-C)``) and returns :data:`INTERRUPTED`; the module's ``__main__`` ends the process with
:func:`exit_process`, which does not wait for the worker: it is still inside a compiled loop that cannot be
stopped, and the interpreter's shutdown would wait for it or free what it uses.
"""

from __future__ import annotations

import os
import sys
import threading
from typing import Callable, NoReturn, TypeVar

__all__ = ["INTERRUPTED", "run_interruptibly", "exit_process"]

T = TypeVar("T")

INTERRUPTED = 130
"""Exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)."""

_POLL_S = 0.05
"""The main thread's join interval [s] (an interrupt is also taken inside a join)."""


def run_interruptibly(work: Callable[[], T]) -> T:
    """``work()`` in a worker thread, waited for by the calling (main) thread, so that a Ctrl-C raises
    ``KeyboardInterrupt`` in the caller within milliseconds even while ``work`` is inside compiled code.
    ``work``'s result is returned and its exception re-raised; after an interrupt the worker runs on (daemon)
    until the process ends."""
    out: dict[str, object] = {}

    def target() -> None:
        try:
            out["value"] = work()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller as it is
            out["error"] = exc

    worker = threading.Thread(target=target, name="expert-work", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(_POLL_S)
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out["value"]  # type: ignore[return-value]


def exit_process(status: int) -> NoReturn:
    """End a command-line process with ``status``: ``sys.exit``, except after an interrupt
    (:data:`INTERRUPTED`), where the output is flushed and the process ends at once (``os._exit``), without
    waiting for a worker that is still inside compiled code."""
    if status != INTERRUPTED:
        sys.exit(status)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)
