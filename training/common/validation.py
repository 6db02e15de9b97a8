"""Validation tasks: training-seed tasks of the env's sampler on which a learner selects (a model, a stopping
point), apart from the datasets' streams (small seeds) and from the held-out suites (the test set,
:data:`training.suites.RESERVED_SEEDS`).

```python
tasks = validation_tasks(agent.spec, 64, seed=0)   # TaskSampler(passive, N).sample_many(64, seed=SELECT_SEED_BASE + 0)
```
"""

from __future__ import annotations

from typing import Any

from rr_env import Task, TaskSampler

__all__ = ["SELECT_SEED_BASE", "validation_tasks", "validation_seed"]

SELECT_SEED_BASE = 5_000_000
"""Validation tasks (BC's and DAgger's ``select_tasks``, the training-time evaluation of
:class:`training.callbacks.HeldOutEvalCallback`) are ``TaskSampler.sample_many(n, seed=SELECT_SEED_BASE + seed)``: a
stream apart from the datasets' (small seeds) and the held-out suites' (``training.suites.RESERVED_SEEDS``)."""


def validation_seed(seed: int) -> int:
    """The sampler seed of the validation tasks of training seed ``seed``."""
    return SELECT_SEED_BASE + int(seed)


def validation_tasks(spec: Any, n: int, seed: int) -> list[Task]:
    """The ``n`` validation tasks of training seed ``seed`` for an agent of ``spec``: the env's default sampler of
    its passive joint, with the N and T range of its tasks where ``spec`` gives them."""
    kwargs: dict[str, Any] = {}
    if spec.N is not None:
        kwargs["N"] = spec.N
    if getattr(spec, "T_range", None) is not None:
        kwargs["T_range"] = spec.T_range
    return list(TaskSampler(spec.passive, **kwargs).sample_many(n, seed=validation_seed(seed)))
