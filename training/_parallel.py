"""Deprecated location of :mod:`training.common.parallel` (kept for one release)."""

from training.common.parallel import Outcome, connect_ray, default_workers, run_tasks

__all__ = ["Outcome", "run_tasks", "default_workers", "connect_ray"]
