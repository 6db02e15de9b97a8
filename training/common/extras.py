"""Optional dependencies by extra: a missing one gets an ``ImportError`` that names the extra to install.

The base install (``pip install rr-underactuated``) is what ``rr_env`` and ``expert`` import.  ``training``
needs the ``train`` extra (torch, stable-baselines3, tensorboard) for its learners and the ``datasets`` extra
(minari, h5py, pillow) for its datasets; ``make run`` and ``make test`` install both.
"""

from __future__ import annotations

import importlib.util
import sys

EXTRAS = {
    "torch": "train",
    "stable_baselines3": "train",
    "yaml": "train",
    "minari": "datasets",
    "h5py": "datasets",
    "ray": "ray",
}
"""Top-level module -> the extra of ``pyproject.toml`` that provides it."""


def available(module: str) -> bool:
    """Whether ``module`` can be imported, without importing it (a ``None`` entry in ``sys.modules`` = blocked)."""
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(*modules: str, by: str) -> None:
    """Raise ``ImportError`` naming the extra of every missing module that ``by`` (a module name) needs."""
    missing = [m for m in modules if not available(m)]
    if missing:
        extras = sorted({EXTRAS.get(m, m) for m in missing})
        raise ImportError(
            f"{by} needs {', '.join(missing)}, part of the {' and '.join(repr(e) for e in extras)} extra"
            f"{'s' if len(extras) > 1 else ''}: pip install 'rr-underactuated[{','.join(extras)}]' "
            f"(or `make test` / `make run`, which install every extra)"
        )
