"""Names kept at their old place for one release, with a ``DeprecationWarning`` that names the new one."""

from __future__ import annotations

import warnings
from typing import Any, Callable

__all__ = ["deprecated_module_getattr", "warn_deprecated"]


def warn_deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` is deprecated in favour of ``new``."""
    warnings.warn(f"{old} is deprecated and will be removed in the next release; use {new}", DeprecationWarning,
                  stacklevel=stacklevel)


def deprecated_module_getattr(module: str, aliases: dict[str, tuple[Any, str]]) -> Callable[[str], Any]:
    """A module ``__getattr__`` (PEP 562) serving ``aliases`` (old name -> (object, new dotted name)) with a
    warning; the objects are imported by the module itself, so nothing is imported here."""

    def __getattr__(name: str) -> Any:
        if name in aliases:
            obj, new = aliases[name]
            warn_deprecated(f"{module}.{name}", new)
            return obj
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
