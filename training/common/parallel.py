"""Run one function over many items on a local process pool or an existing Ray cluster.

    from training.common.parallel import run_tasks
    for index, outcome in run_tasks(fn, items, workers=2, timeout=60.0):
        if outcome.ok: use(outcome.value)
        else: log(outcome.error)              # "timeout after 60 s", "worker crashed (exit code -9)", "ValueError: ..."

``fn`` must be a picklable module-level function of one item.  Outcomes come back in completion order (the
caller sorts by index when order matters), so a consumer can save each result as soon as it arrives.

* **Process pool** (default): ``workers`` processes, each running one item at a time (with the next one
  already sent while items are short: :data:`PREFETCH`).  A worker whose item
  runs past ``timeout`` seconds is killed and replaced, and so is a worker that dies (segfault, ``os._exit``,
  OOM kill): either costs that item (an outcome with ``ok=False``), never the run.  An exception raised by
  ``fn`` is reported the same way and the worker lives on.  Workers ignore SIGINT: Ctrl-C in a terminal (which
  signals the whole process group) interrupts the caller, which stops the workers, without a traceback from each.  ``workers=0`` runs inline in the calling process
  (no timeout enforcement; for debugging).
* **Ray** (``ray_address`` given, e.g. ``"auto"`` or ``"ray://host:10001"``): one remote task per item on the
  cluster (``ray.init(address=ray_address)`` unless Ray is already initialised in this process, in which
  case that session is used), at most ``workers`` in flight (default: the cluster's CPUs); a task past
  ``timeout`` is cancelled (``ray.cancel(force=True)``) and reported as a timeout.

Workers are started with the ``fork`` start method where available (the parent's imports are inherited, so a
worker starts in milliseconds), else ``spawn``; ``start_method=`` chooses.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Outcome", "run_tasks", "default_workers", "connect_ray"]


@dataclass(frozen=True)
class Outcome:
    """What one item gave: ``value`` when ``ok``, else ``error`` (one line) and ``kind``."""

    ok: bool
    value: Any = None
    error: str = ""
    kind: str = ""
    """``""`` when ok, else ``"exception"``, ``"timeout"`` or ``"crash"``."""
    seconds: float = 0.0


def default_workers() -> int:
    """Number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _call(fn: Callable[[Any], Any], item: Any) -> Outcome:
    t0 = time.perf_counter()
    try:
        value = fn(item)
    except Exception as exc:  # noqa: BLE001 - reported to the caller as this item's outcome
        line = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return Outcome(False, error=line, kind="exception", seconds=time.perf_counter() - t0)
    return Outcome(True, value=value, seconds=time.perf_counter() - t0)


def _worker_main(fn: Callable[[Any], Any], conn) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the workers, quietly
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        index, item = msg
        out = _call(fn, item)
        try:
            conn.send((index, out))
        except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable value
            conn.send((index, Outcome(False, error=f"result not picklable: {exc}", kind="exception")))


class _Worker:
    """One worker process and the items sent to it that have not come back (in order; the first is running)."""

    def __init__(self, ctx, fn) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(fn, child), daemon=True)
        self.proc.start()
        child.close()
        self.queue: deque[tuple[int, Any]] = deque()
        self.started = 0.0
        """When the first item of the queue started (its submission, or the previous item's return)."""

    def submit(self, index: int, item: Any) -> None:
        if not self.queue:
            self.started = time.monotonic()
        self.queue.append((index, item))
        self.conn.send((index, item))

    def returned(self) -> int:
        """The first item came back: drop it, and the next one starts now."""
        index, _ = self.queue.popleft()
        self.started = time.monotonic()
        return index

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)
        self.conn.close()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.kill()
        else:
            self.conn.close()


def _context(start_method: str | None):
    methods = mp.get_all_start_methods()
    if start_method is None:
        start_method = "fork" if "fork" in methods else "spawn"
    if start_method not in methods:
        raise ValueError(f"start_method must be one of {methods}, got {start_method!r}")
    return mp.get_context(start_method)


PREFETCH = 2
"""Items a worker holds (the one running included) while items are short (:data:`PREFETCH_BELOW`): the next item is
already in the worker's pipe when an item finishes, so a worker never waits for the parent to handle a result."""

PREFETCH_BELOW = 0.05
"""Items are sent ahead only while the last ones took less than this [s] on average (where the parent's round trip
is a noticeable part of an item) and at least one item per worker is still pending: an item queued behind a long
one would wait while another worker may be idle at the end of the run."""


def _pool(
    fn, items: Sequence[Any], workers: int, timeout: float | None, start_method: str | None
) -> Iterator[tuple[int, Outcome]]:
    from multiprocessing.connection import wait

    ctx = _context(start_method)
    pending = list(range(len(items)))[::-1]  # pop() from the end = in order
    pool: list[_Worker] = []

    recent = [math.inf]  # running mean of the items' durations [s]

    def fill(w: _Worker) -> None:
        depth = PREFETCH if recent[0] < PREFETCH_BELOW and len(pending) >= len(pool) else 1
        while pending and len(w.queue) < depth:
            i = pending.pop()
            w.submit(i, items[i])

    try:
        for _ in range(min(workers, len(items))):
            pool.append(_Worker(ctx, fn))
        for w in pool:  # the first items go one to each worker, in order
            fill(w)
        while any(w.queue for w in pool):
            busy = [w for w in pool if w.queue]
            now = time.monotonic()
            wait_for = None
            if timeout is not None:
                wait_for = max(0.0, min(w.started + timeout for w in busy) - now)
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=wait_for)
            for slot, w in enumerate(pool):
                if not w.queue:
                    continue
                out: Outcome | None = None
                if w.conn in ready:
                    try:
                        _, out = w.conn.recv()
                    except (EOFError, OSError):
                        out = None
                    if out is not None:
                        index = w.returned()
                        d = out.seconds
                        recent[0] = d if not math.isfinite(recent[0]) else 0.8 * recent[0] + 0.2 * d
                        fill(w)  # keep the worker's pipe full while the caller handles this result
                        yield index, out
                        continue
                dead = not w.proc.is_alive() or w.conn in ready
                late = timeout is not None and time.monotonic() - w.started >= timeout
                if dead or late:
                    index = w.queue[0][0]
                    elapsed = time.monotonic() - w.started
                    code = w.proc.exitcode
                    w.kill()
                    if dead and not late:
                        out = Outcome(False, error=f"worker crashed (exit code {code})", kind="crash", seconds=elapsed)
                    else:
                        out = Outcome(False, error=f"timeout after {timeout:g} s", kind="timeout", seconds=elapsed)
                    for j, _ in reversed(list(w.queue)[1:]):  # sent but not started: they run next, elsewhere
                        pending.append(j)
                    nw = _Worker(ctx, fn)
                    pool[slot] = nw
                    fill(nw)
                    yield index, out
    finally:
        for w in pool:
            if not w.queue:
                w.stop()
            else:
                w.kill()


def connect_ray(ray_address: str):
    """The ``ray`` module, connected to ``ray_address`` (or to the session already initialised in this process).

    ``ValueError`` (one line) when Ray is not installed or the cluster cannot be reached.
    """
    try:
        import ray
    except ImportError:  # pragma: no cover - depends on the install
        raise ValueError("--ray-address needs the 'ray' extra: pip install -e '.[ray]'") from None
    if not ray.is_initialized():
        try:
            ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
        except Exception as exc:  # noqa: BLE001 - ConnectionError, RuntimeError, ... depending on the address
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"cannot connect to the Ray cluster at {ray_address!r}: {msg}") from None
    return ray


def _ray(
    fn, items: Sequence[Any], workers: int | None, timeout: float | None, ray_address: str
) -> Iterator[tuple[int, Outcome]]:
    ray = connect_ray(ray_address)
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    fn_ref = ray.put(fn)
    limit = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    pending = list(range(len(items)))[::-1]
    running: dict[Any, tuple[int, float]] = {}

    def launch() -> None:
        while pending and len(running) < limit:
            i = pending.pop()
            running[remote.remote(fn_ref, items[i])] = (i, time.monotonic())

    launch()
    try:
        while running:
            refs = list(running)
            wait_for = None
            if timeout is not None:
                wait_for = max(0.01, min(t + timeout for _, t in running.values()) - time.monotonic())
            done, _ = ray.wait(refs, num_returns=1, timeout=wait_for)
            for ref in done:
                i, t = running.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - worker died, task errored inside Ray
                    out = Outcome(
                        False,
                        error=f"ray task failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}",
                        kind="crash",
                        seconds=time.monotonic() - t,
                    )
                yield i, out
            if timeout is not None:
                now = time.monotonic()
                for ref, (i, t) in list(running.items()):
                    if now - t >= timeout:
                        ray.cancel(ref, force=True)
                        running.pop(ref)
                        yield i, Outcome(False, error=f"timeout after {timeout:g} s", kind="timeout", seconds=now - t)
            launch()
    finally:
        for ref in running:
            ray.cancel(ref, force=True)


def run_tasks(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    timeout: float | None = None,
    progress: Callable[[int, Outcome], None] | None = None,
    start_method: str | None = None,
) -> Iterator[tuple[int, Outcome]]:
    """Yield ``(index, Outcome)`` for every item, in completion order (module docstring).

    ``workers``: processes of the local pool (default: all cores; 0 = inline), or the most Ray tasks in flight.
    ``ray_address``: run on that Ray cluster instead of the local pool.  ``timeout``: seconds per item (None:
    no limit).  ``progress``: called with each ``(index, outcome)`` before it is yielded.  ``start_method``:
    ``"fork"`` (default where available), ``"forkserver"`` or ``"spawn"`` (use one of the latter two when the
    parent holds threads, e.g. after torch ran a parallel op; ``fn`` must then be importable by module name).
    """
    items = list(items)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be a non-negative integer, got {workers!r}")
    if timeout is not None and not (isinstance(timeout, (int, float)) and timeout > 0):
        raise ValueError(f"timeout must be a positive number of seconds or None, got {timeout!r}")
    if ray_address is not None:
        gen = _ray(fn, items, workers, timeout, ray_address)
    elif workers == 0:
        gen = ((i, _call(fn, it)) for i, it in enumerate(items))
    else:
        gen = _pool(fn, items, default_workers() if workers is None else workers, timeout, start_method)
    for index, out in gen:
        if progress is not None:
            progress(index, out)
        yield index, out
