"""What every benchmark command shares: its config dataclass (``--markdown PATH``), the checks before any work,
Ctrl-C, and the process pool.

```python
@dataclass(frozen=True)
class ReplayAccuracy(Command):
    n: int = 20
    \"\"\"Sampler tasks per passive joint.\"\"\"

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"--n must be >= 1, got {self.n}")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    cmd = parse_command(ReplayAccuracy, argv, __file__, __doc__)
    with markdown(cmd.markdown, __file__, argv):
        ...
```

* :class:`Command` is the base of every command's dataclass: ``--markdown PATH`` and :meth:`Command.check`, the
  checks of the files a command reads and writes (a value's own checks are the dataclass's ``__post_init__``).
* :func:`parse_command` parses the command line with :func:`rr_env.cli.parse` (the field docstrings are the help,
  the module docstring's first paragraph its description and the rest its epilog) and runs the checks: bad input
  is one line ``error: ...`` on stderr and exit status 2, before any work starts.
* :func:`benchmark_command` wraps a ``main``: Ctrl-C is one line (:data:`STOPPED`) and exit status 130, and work
  items that failed on the pool (:class:`TasksFailed`) one ``error:`` line and exit status 1.
* :func:`map_tasks` runs a function over work items on :func:`training.common.parallel.run_tasks` (a crashed or
  timed-out item costs that item, never the run) with a progress bar, and returns the values in the items' order.
"""

from __future__ import annotations

import functools
import multiprocessing
import signal
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from tqdm.auto import tqdm

from rr_env.cli import check_output_file, fail, interruptible, parse
from training.common.parallel import run_tasks
from training.suites import Suite, load_suite

__all__ = [
    "Command",
    "parse_command",
    "prog",
    "benchmark_command",
    "STOPPED",
    "TasksFailed",
    "map_tasks",
    "at_least",
    "check_input_file",
    "check_input_dir",
    "load_suites",
]

STOPPED = "interrupted; the results were not written: rerun the same command"
"""What a benchmark stopped by Ctrl-C prints (stderr): benchmarks do not resume, and ``--markdown`` is written only
when the measurement has finished."""

C = TypeVar("C", bound="Command")


def prog(file: str) -> str:
    """The command that runs the benchmark module ``file``: ``python -m benchmarks.<name>``."""
    return f"python -m benchmarks.{Path(file).stem}"


@dataclass(frozen=True, kw_only=True)
class Command:
    """Base of every benchmark command's config dataclass."""

    markdown: str | None = field(default=None, kw_only=True, metadata={"cli": {"metavar": "PATH"}})
    """Also write what is printed to PATH (e.g. results/<name>.md) under a provenance header: command, date,
    commit, machine, versions."""

    def check(self) -> None:
        """The checks of the file system before any work (``ValueError``, one line naming the flag): here, that
        ``--markdown`` can be written; a command that reads or writes other files extends it."""
        if self.markdown is not None:
            check_output_file(self.markdown, "--markdown")


def at_least(flag: str, value: float | Sequence[float] | None, lo: float) -> None:
    """``ValueError`` naming ``flag`` unless ``value`` (every value of a sequence; None: not given) is ``>= lo``."""
    values = [] if value is None else list(value) if isinstance(value, (list, tuple)) else [value]
    bad = [v for v in values if not v >= lo]
    if bad:
        raise ValueError(f"{flag} must be >= {lo:g}, got {bad[0]:g}")


def check_input_file(path: str | Path | None, flag: str) -> None:
    """``ValueError`` naming ``flag`` unless ``path`` (None: not given) is an existing file."""
    if path is not None and not Path(path).is_file():
        raise ValueError(f"{flag} {path}: no such file" + (" (it is a directory)" if Path(path).is_dir() else ""))


def check_input_dir(path: str | Path | None, flag: str) -> None:
    """``ValueError`` naming ``flag`` unless ``path`` (None: not given) is an existing directory."""
    if path is not None and not Path(path).is_dir():
        raise ValueError(f"{flag} {path}: no such directory")


def parse_command(cls: type[C], argv: Sequence[str] | None, file: str, doc: str | None) -> C:
    """The command ``cls`` of the benchmark module ``file`` (docstring ``doc``) from ``argv`` (None:
    ``sys.argv[1:]``), checked (:meth:`Command.check`); bad input exits with status 2 and one ``error:`` line."""
    summary, _, rest = (doc or "").strip().partition("\n\n")
    cmd = parse(cls, argv, prog=prog(file), description=summary, epilog=rest.strip("\n").rstrip() or None)
    try:
        cmd.check()
    except ValueError as exc:
        raise SystemExit(fail(exc)) from None
    return cmd


def load_suites(names: Iterable[str], n: int | None = None) -> dict[str, Suite]:
    """The held-out suites ``names`` (:func:`training.suites.load_suite`, their first ``n`` tasks), loaded before any
    work: an unknown, missing or outdated suite exits with status 2 and one ``error:`` line."""
    try:
        return {name: load_suite(name, n) for name in names}
    except ValueError as exc:
        raise SystemExit(fail(exc)) from None


class TasksFailed(RuntimeError):
    """Work items of :func:`map_tasks` that raised, crashed their worker or ran out of time."""


def benchmark_command(main: Callable[..., int]) -> Callable[..., int]:
    """``main`` with Ctrl-C as the line :data:`STOPPED` and exit status 130, and :class:`TasksFailed` as one line
    ``error: ...`` and exit status 1."""

    @functools.wraps(main)
    def run(*args: Any, **kwargs: Any) -> int:
        try:
            return main(*args, **kwargs)
        except TasksFailed as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1

    return interruptible(run, message=STOPPED)


_WARMED: set[str] = set()
"""The warm-ups this process has run (:class:`_InWorker`)."""


@dataclass(frozen=True)
class _InWorker:
    """``fn(item)`` in a worker process: there Ctrl-C is left to the parent (the terminal sends SIGINT to the whole
    process group: the parent stops the pool and prints one line, the workers no traceback each), and ``warm_up()``
    runs once before the first item.  Module-level callables only: picklable."""

    fn: Callable[[Any], Any]
    warm_up: Callable[[], None] | None = None

    def __call__(self, item: Any) -> Any:
        if multiprocessing.parent_process() is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if self.warm_up is not None:
            key = f"{self.warm_up.__module__}.{self.warm_up.__qualname__}"
            if key not in _WARMED:
                self.warm_up()
                _WARMED.add(key)
        return self.fn(item)


def map_tasks(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    *,
    workers: int,
    desc: str,
    warm_up: Callable[[], None] | None = None,
    timeout: float | None = None,
    progress: bool = True,
) -> list[Any]:
    """``[fn(item) for item in items]`` on ``workers`` worker processes of
    :func:`training.common.parallel.run_tasks`, in the items' order, with a progress bar (stderr) named ``desc``.

    ``fn`` (and ``warm_up``) must be module-level functions.  ``warm_up``: run once in each worker process before
    its first item (e.g. the expert's compiled kernels loaded before the first timed solve).  Ctrl-C stops the run
    in this process (``KeyboardInterrupt``; the workers are stopped, they print nothing).  ``timeout``:
    seconds per item (None: no limit).  Items that raise, crash their worker or run out of time are reported
    together after every other item has run: :class:`TasksFailed` naming them (by index, with the first line of
    their error)."""
    items = list(items)
    task = _InWorker(fn, warm_up)
    values: list[Any] = [None] * len(items)
    failed: list[tuple[int, str]] = []
    with tqdm(total=len(items), desc=desc, disable=not progress) as bar:
        for index, outcome in run_tasks(task, items, workers=workers, timeout=timeout):
            if outcome.ok:
                values[index] = outcome.value
            else:
                failed.append((index, outcome.error))
            bar.update()
    if failed:
        failed.sort()
        shown = "; ".join(f"item {i}: {error}" for i, error in failed[:3])
        more = f"; and {len(failed) - 3} more" if len(failed) > 3 else ""
        raise TasksFailed(f"{desc}: {len(failed)} of {len(items)} work items failed ({shown}{more})")
    return values
