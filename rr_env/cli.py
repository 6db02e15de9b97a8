"""The one command-line layer of the project (``python -m rr_env``, ``python -m expert``, ``python -m training.*``,
``benchmarks/``): command lines built from config dataclasses, one-line errors, checked outputs, Ctrl-C.

```python
@dataclass
class Command:
    out: str
    \"\"\"Output directory.\"\"\"
    seed: int = 0
    \"\"\"Seed of everything random.\"\"\"

cmd = parse(Command, argv, prog="python -m training.x", description="...", aliases={"seed": ["-s"]})
```

| field type | flag |
|------------|------|
| ``int``, ``float``, ``str`` | ``--name VALUE`` (bad numbers: "must be an integer, got 'x'") |
| ``Literal["a", "b"]`` | ``--name {a,b}`` |
| ``bool`` | ``--name`` / ``--no-name`` |
| ``Literal[1, 2]`` | ``--name {1,2}`` (the values' type) |
| ``tuple[int, ...]``, ``list[str]`` | ``--name V [V ...]`` (``metadata={"cli": {"action": "append"}}``: repeated ``--name V``; ``{"positional": True}``: arguments; ``{"nargs": 4}``: exactly four) |
| ``list[tuple[float, float]]`` (items of a fixed length k of one type) | ``--name V [V ...]``: k values per item (``--box 0 1 -2 2`` is ``[(0.0, 1.0), (-2.0, 2.0)]``; a count that is no multiple of k: an error) |
| a nested dataclass | its fields' flags, flattened (``DAggerConfig.bc.seed`` is ``--seed``) |
| ``X | None`` | as ``X``, default None |
| a list or tuple of anything else (``list[list[float]]``, ``list[dict]``) | a ``TypeError`` naming the field when the command line is built (not skipped: give it a type of this table, or ``metadata={"cli": {"type": ...}}``) |
| anything else (``dict``, ``Any``) | not on the command line |

A field without a default is a required flag.  Underscores become dashes (``env_id`` -> ``--env-id``);
``aliases`` adds flags.  ``metadata={"cli": {...}}`` passes argparse keywords of its own (``nargs``, ``metavar``, and
``type``: a converter of one value, raising ``argparse.ArgumentTypeError``, e.g. for a type the table does not
cover).  Bad input, including a ``ValueError`` of the dataclass's own checks, is one line
``error: ...`` on stderr and exit status 2 (:class:`Parser`), before any work starts.  Every parser answers
``--version`` (:data:`rr_env.__version__`, the package metadata's).  :func:`interruptible` turns Ctrl-C during the
work into one line (``interrupted; rerun the same command to resume`` unless the command says otherwise) and exit
status 130, instead of a traceback; with ``in_thread=True`` the work runs in a worker thread
(:func:`run_interruptibly`), so that a Ctrl-C stops a command within milliseconds even inside compiled code (the
expert's kernels release the GIL), and :func:`exit_process` ends such a process without waiting for the worker.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import os
import re
import sys
import tempfile
import textwrap
import threading
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, NoReturn, TypeVar

from rr_env.version import __version__

__all__ = [
    "Parser",
    "field_docs",
    "add_dataclass",
    "parse",
    "parse_subcommands",
    "fail",
    "Binder",
    "check_output_dir",
    "check_output_file",
    "interruptible",
    "INTERRUPTED",
    "INTERRUPTED_STATUS",
    "plain_doc",
    "run_interruptibly",
    "exit_process",
    "image_suffixes",
    "check_image_file",
]

INTERRUPTED = "interrupted; rerun the same command to resume"
"""What a command that resumes prints (stderr) when Ctrl-C stops its work."""

INTERRUPTED_STATUS = 130
"""Exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)."""

_POLL_S = 0.05
"""The main thread's join interval [s] while a worker thread works (an interrupt is also taken inside a join)."""

T = TypeVar("T")


def run_interruptibly(work: Callable[[], T]) -> T:
    """``work()`` in a worker thread, waited for by the calling (main) thread, so that a Ctrl-C raises
    ``KeyboardInterrupt`` in the caller within milliseconds even while ``work`` is inside compiled code.

    Python delivers a ``KeyboardInterrupt`` only between two bytecodes of the main thread: a compiled call (one
    numba call runs a whole Newton start, tens of seconds at large N) would otherwise delay it until it returns.
    ``work``'s result is returned and its exception re-raised; after an interrupt the worker runs on (daemon)
    until the process ends (:func:`exit_process`)."""
    out: dict[str, object] = {}

    def target() -> None:
        try:
            out["value"] = work()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller as it is
            out["error"] = exc

    worker = threading.Thread(target=target, name="command-work", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(_POLL_S)
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out["value"]  # type: ignore[return-value]


def exit_process(status: int) -> NoReturn:
    """End a command-line process with ``status``: ``sys.exit``, except after an interrupt
    (:data:`INTERRUPTED_STATUS`), where the output is flushed and the process ends at once (``os._exit``), without
    waiting for a worker thread that is still inside compiled code (the interpreter's shutdown would wait for it)."""
    if status != INTERRUPTED_STATUS:
        sys.exit(status)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)


def interruptible(
    main: Callable[..., int] | None = None, *, message: str = INTERRUPTED, in_thread: bool = False
) -> Any:
    """``main`` with Ctrl-C (``KeyboardInterrupt``) as the line ``message`` (:data:`INTERRUPTED`) on stderr and
    exit status 130 (what is finished is on disk: every long command that can resumes where it stopped).
    ``@interruptible`` or ``@interruptible(message="...")`` for a command that does not resume; ``in_thread``:
    run ``main`` in a worker thread (:func:`run_interruptibly`), for work inside compiled code (end the process
    with :func:`exit_process`)."""

    def wrap(fn: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> int:
            try:
                if in_thread:
                    return run_interruptibly(lambda: fn(*args, **kwargs))
                return fn(*args, **kwargs)
            except KeyboardInterrupt:
                print(message, file=sys.stderr, flush=True)
                return INTERRUPTED_STATUS

        return wrapper

    return wrap if main is None else wrap(main)


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line ``error: ...`` and exit status 2, with ``--version``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.add_argument("--version", action="version", version=f"%(prog)s (rr-underactuated {__version__})")

    def error(self, message: str):  # argparse prints the usage too
        self.exit(2, f"error: {str(message).splitlines()[0]}\n")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written; help lines wrapped without breaking ids like ``resolving-expert``."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False, break_long_words=False)


def fail(message: Any) -> int:
    """Print ``error: <first line of message>`` to stderr; return exit status 2."""
    print(f"error: {str(message).splitlines()[0] if str(message) else type(message).__name__}", file=sys.stderr)
    return 2


def _existing_parent(path: Path) -> Path | None:
    return next((p for p in path.absolute().parents if p.exists()), None)


def _check_writable(directory: Path, path: Path, flag: str) -> None:
    """``ValueError`` unless a folder can be made in ``directory`` (tried, and removed: nothing is left)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".write-check-", dir=directory))
    except OSError as exc:
        raise ValueError(f"{flag} {path}: cannot write in {directory} ({exc.strerror or exc})") from None


def check_output_dir(path: str | Path, flag: str = "--out") -> None:
    """``ValueError`` (naming ``flag``) unless ``path`` is a directory or can be created as one, and is writable."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {path} is not a directory")
    parent = path if path.is_dir() else _existing_parent(path)
    if parent is not None and not parent.is_dir():
        raise ValueError(f"{flag} {path}: {parent} is not a directory")
    if parent is not None:
        _check_writable(parent, path, flag)


def check_output_file(path: str | Path, flag: str = "--out") -> None:
    """``ValueError`` (naming ``flag``) unless ``path`` can be written as a file (its folder created if need be)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory")
    parent = _existing_parent(path)
    if parent is not None and not parent.is_dir():
        raise ValueError(f"{flag} {path}: {parent} is not a directory")
    if parent is not None:
        _check_writable(parent, path, flag)


def image_suffixes() -> tuple[str, ...]:
    """File suffixes Matplotlib can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.figure import Figure  # Matplotlib only for the commands that draw

    return tuple(sorted(Figure().canvas.get_supported_filetypes()))


def check_image_file(path: str | Path, flag: str = "--plot") -> None:
    """:func:`check_output_file`, and a suffix Matplotlib can write (``ValueError`` naming ``flag``)."""
    p = Path(path)
    suffixes = image_suffixes()
    if p.suffix and p.suffix.lower().lstrip(".") not in suffixes:
        raise ValueError(
            f"{flag} {path}: unsupported file type {p.suffix!r}; use one of {', '.join('.' + x for x in suffixes)}"
        )
    check_output_file(path, flag)


def field_docs(cls: type) -> dict[str, str]:
    """The docstring of each field of a dataclass (the string literal after its annotated assignment), with bases'."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:]):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                out[node.target.id] = inspect.cleandoc(nxt.value.value)
    return out


_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def plain_doc(doc: str) -> str:
    """Docstring markup to plain text: ``x`` -> x, :func:`m.f` -> m.f (whitespace kept)."""
    return _ROLE.sub(r"\1", doc).replace("``", "")


def _plain(doc: str) -> str:
    """Docstring markup to plain help text on one line (``%`` escaped for argparse)."""
    return " ".join(plain_doc(doc).split()).replace("%", "%%")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


_CONVERT: dict[Any, Callable[[str], Any]] = {int: _int, float: _float, str: str}


def _fixed_items(tp: Any) -> tuple[Callable[[str], Any], int] | None:
    """``(converter, k)`` of an item type ``tuple[X, ..., X]`` of ``k`` values of one type of :data:`_CONVERT`."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) is not tuple or not args or Ellipsis in args or len(set(args)) != 1:
        return None
    convert = _CONVERT.get(args[0])
    return None if convert is None else (convert, len(args))


def _grouped(k: int, flag: str, outer: type) -> Callable[[list], Any]:
    """The converter of a flag's values into items of ``k`` values (:func:`_fixed_items`)."""

    def convert(values: list) -> Any:
        if all(isinstance(v, (tuple, list)) for v in values):  # the field's default: items already
            return outer(tuple(v) for v in values)
        if len(values) % k:
            raise ValueError(f"{flag} takes {k} values per item, got {len(values)}")
        return outer(tuple(values[i : i + k]) for i in range(0, len(values), k))

    return convert


def _strip_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


@dataclasses.dataclass
class Binder:
    """Builds the dataclass ``cls`` from parsed arguments (``dests``: field -> argparse dest or nested Binder)."""

    cls: type
    dests: dict[str, str | Binder]
    converters: dict[str, Callable[[Any], Any]]

    def __call__(self, ns: argparse.Namespace) -> Any:
        kwargs = {}
        for name, dest in self.dests.items():
            if isinstance(dest, Binder):
                kwargs[name] = dest(ns)
            else:
                value = getattr(ns, dest)
                if value is not None and name in self.converters:
                    value = self.converters[name](value)
                kwargs[name] = value
        return self.cls(**kwargs)


def _default_text(value: Any) -> str:
    if isinstance(value, (tuple, list)) and not value:
        return "none"
    if isinstance(value, float) and math.isfinite(value) and value == int(value) and abs(value) >= 1e5:
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return " ".join(" ".join(map(str, v)) if isinstance(v, (tuple, list)) else str(v) for v in value)
    return str(value)


def add_dataclass(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    aliases: Mapping[str, Sequence[str]] | None = None,
    skip: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
    _prefix: str = "",
    _taken: frozenset[str] = frozenset(),
) -> Binder:
    """Add one flag per field of the dataclass ``cls`` (module docstring) to ``parser``; returns its :class:`Binder`.

    ``aliases``: extra flags per field name (nested fields by their own name); ``skip``: fields left at their
    defaults; ``defaults``: other defaults than the dataclass's (per field name).  A nested field named like a
    field of an enclosing dataclass gets the nested field's path as a prefix (``DAggerConfig.bc.select_tasks`` is
    ``--bc-select-tasks`` beside ``DAggerConfig.select_tasks``'s ``--select-tasks``).
    """
    aliases = dict(aliases or {})
    defaults = dict(defaults or {})
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    dests: dict[str, str | Binder] = {}
    converters: dict[str, Callable[[Any], Any]] = {}
    own = frozenset(
        f.name for f in dataclasses.fields(cls) if not dataclasses.is_dataclass(_strip_optional(hints[f.name]))
    )
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        tp = _strip_optional(hints[f.name])
        if dataclasses.is_dataclass(tp):
            dests[f.name] = add_dataclass(
                parser,
                tp,
                aliases=aliases,
                skip=skip,
                defaults=defaults,
                _prefix=f"{_prefix}{f.name}__",
                _taken=_taken | own,
            )
            continue
        has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        if f.name in defaults:
            default, has_default = defaults[f.name], True
        elif f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        kwargs: dict[str, Any] = {"dest": f"{_prefix}{f.name}", "default": default}
        cli = dict(f.metadata.get("cli", {}))
        origin = typing.get_origin(tp)
        if tp is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif origin is Literal:
            values = typing.get_args(tp)
            kwargs["choices"] = list(values)
            kinds = {type(v) for v in values}
            if len(kinds) == 1 and next(iter(kinds)) in (int, float):  # Literal[1, 2, 3]: the values' type
                kwargs["type"] = _CONVERT[next(iter(kinds))]
        elif origin in (tuple, list) and typing.get_args(tp):
            item_tp = typing.get_args(tp)[0]
            fixed = None if "type" in cli else _fixed_items(item_tp)
            item = fixed[0] if fixed is not None else cli.get("type", _CONVERT.get(item_tp))
            if item is None:
                raise TypeError(
                    f"{cls.__name__}.{f.name}: the command line cannot take a {tp} (items of {item_tp}); give the field "
                    "a type rr_env.cli takes or metadata={'cli': {'type': converter}}"
                )
            kwargs.update(type=item, nargs="+")
            if fixed is not None:
                converters[f.name] = _grouped(fixed[1], f"--{f.name.replace('_', '-')}", origin)
            elif origin is tuple:
                converters[f.name] = tuple
        elif tp in _CONVERT or "type" in cli:
            kwargs["type"] = cli.get("type", _CONVERT.get(tp))
        else:
            continue  # dicts, Any, ...: not on the command line
        if "type" in kwargs and "choices" not in kwargs:
            kwargs["metavar"] = f.name.upper()
        kwargs.update(cli)
        if kwargs.get("action") == "append":
            kwargs.pop("nargs", None)
        doc = _plain(docs.get(f.name, ""))
        if not has_default:
            kwargs["required"] = True
            kwargs["help"] = f"{doc} (required)" if doc else "(required)"
        elif kwargs.get("action") is argparse.BooleanOptionalAction:
            kwargs["help"] = f"{doc} (default: {'yes' if default else 'no'})"
        elif default is None and ("default" in doc.lower() or "None" in doc):
            kwargs["help"] = doc  # the docstring says what None means
        else:
            kwargs["help"] = f"{doc} (default: {'none' if default is None else _default_text(default)})"
        dests[f.name] = kwargs["dest"]
        if kwargs.pop("positional", False):  # metadata={"cli": {"positional": True}}: an argument, not a flag
            kwargs.pop("required", None)
            kwargs["metavar"] = f.name.upper()
            parser.add_argument(kwargs.pop("dest"), **kwargs)
            continue
        if f.name in _taken:  # an enclosing dataclass's field has this name: the path tells them apart
            flags = [f"--{_prefix.rstrip('_').split('__')[-1]}-{f.name}".replace("_", "-")]
        else:
            flags = [f"--{f.name.replace('_', '-')}", *aliases.get(f.name, ())]
        parser.add_argument(*dict.fromkeys(flags), **kwargs)
    return Binder(cls, dests, converters)


def parse(
    cls: type,
    argv: Sequence[str] | None,
    *,
    prog: str,
    description: str = "",
    aliases: Mapping[str, Sequence[str]] | None = None,
    skip: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
    epilog: str | None = None,
) -> Any:
    """The dataclass ``cls`` from the command line ``argv`` (None: ``sys.argv[1:]``); bad input exits 2."""
    parser = Parser(
        prog=prog,
        description=plain_doc(description),
        epilog=None if epilog is None else plain_doc(epilog),
        formatter_class=_HelpFormatter,
    )
    binder = add_dataclass(parser, cls, aliases=aliases, skip=skip, defaults=defaults)
    ns = parser.parse_args(None if argv is None else list(argv))
    try:
        return binder(ns)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))


def parse_subcommands(
    commands: Mapping[str, tuple[type, str]],
    argv: Sequence[str] | None,
    *,
    prog: str,
    description: str = "",
    aliases: Mapping[str, Sequence[str]] | None = None,
    epilog: str | None = None,
) -> tuple[str, Any]:
    """``(name, dataclass)`` of the subcommand given: ``commands`` maps a name to ``(its dataclass, its help)``."""
    parser = Parser(
        prog=prog,
        description=plain_doc(description),
        epilog=None if epilog is None else plain_doc(epilog),
        formatter_class=_HelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    binders = {}
    for name, (cls, help_) in commands.items():
        p = sub.add_parser(name, help=plain_doc(help_), description=plain_doc(help_), formatter_class=_HelpFormatter)
        binders[name] = add_dataclass(p, cls, aliases=aliases)
    ns = parser.parse_args(None if argv is None else list(argv))
    try:
        return ns.command, binders[ns.command](ns)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
