"""Deprecated location of :mod:`training.common.extras` (kept for one release)."""

from training.common.extras import EXTRAS, available, require

__all__ = ["EXTRAS", "available", "require"]
