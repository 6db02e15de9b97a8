"""SB3 callbacks for any algorithm on these envs: the evaluation during training, on validation tasks.

```python
from stable_baselines3 import SAC
from training.callbacks import HeldOutEvalCallback
model = SAC("MlpPolicy", venv, tensorboard_log="runs/sac/tb")
model.learn(100_000, callback=HeldOutEvalCallback(eval_freq=10_000, n_tasks=64, curve_path="runs/sac/eval_curve.jsonl"))
```

Every ``eval_freq`` env steps, and at the start and the end of training, the current policy (its pipeline read
from the model's env: :func:`training.agents.sb3.agent_from_model`) is evaluated (:func:`training.evaluate.evaluate`,
deterministic actions) on ``n_tasks`` **validation tasks**: training-seed tasks of the env's sampler
(:func:`training.common.validation.validation_tasks` of the model's seed, their J* cold solves cached), never
the held-out suites, so that early stopping or picking the best model does not select on the test set.  Only
with ``suite=`` (a held-out suite, e.g. for a learning curve of a report) does it evaluate on the suite's first
``n_tasks`` tasks.  Each evaluation is a row of :attr:`HeldOutEvalCallback.curve`, a line of ``curve_path``
(JSON lines) and TensorBoard scalars under its own tag, ``validation/*`` (``heldout/*`` on a suite; not SB3's
``EvalCallback``'s ``eval/*``), written at the env step of the evaluation (``logger.dump(num_timesteps)``, as
``EvalCallback`` does), so TensorBoard and the curve file hold the same points.  SB3's own
``rollout/success_rate`` comes from the env's ``info["is_success"]``.
"""

from __future__ import annotations

from training.common.extras import require

require("stable_baselines3", by="training.callbacks")

import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from training.agents.sb3 import agent_from_model  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.validation import validation_seed, validation_tasks  # noqa: E402
from training.evaluate import evaluate, evaluate_suite  # noqa: E402
from training.suites import SUITES, load_suite  # noqa: E402

__all__ = ["HeldOutEvalCallback", "curve_row"]


def curve_row(timesteps: int, wall_s: float, aggregate: dict) -> dict:
    """One row of a learning curve from an evaluation's aggregate."""
    jr = aggregate["J_ratio"]["median"] if aggregate["J_ratio"] else None
    jr10 = aggregate["J_ratio_10x"]["median"] if aggregate["J_ratio_10x"] else None
    return {
        "timesteps": int(timesteps),
        "wall_s": round(wall_s, 1),
        "success_rate": aggregate["success_rate"],
        "success_rate_3x": aggregate["success_rate_3x"],
        "success_rate_10x": aggregate["success_rate_10x"],
        "J_ratio_median": jr,
        "J_ratio_10x_median": jr10,
        "scaled_error_median": (aggregate["scaled_error"] or {}).get("median"),
    }


class HeldOutEvalCallback(BaseCallback):
    """The evaluation every ``eval_freq`` env steps, at the start and at the end (module docstring): on validation
    tasks by default.

    ``suite``: a held-out suite to evaluate on instead (a learning curve on the test set: nothing should be
    selected on it); ``seed``: the training seed whose validation tasks are used (default: the model's seed, else
    0); ``cache_dir``: the J* cache of the validation tasks (default
    :data:`training.common.references.DEFAULT_CACHE`); ``tag``: the TensorBoard prefix (default ``"validation"``,
    ``"heldout"`` with a suite); ``curve_path``: a JSON-lines file the rows are appended to; ``make_agent``: the
    agent of the model (default :func:`training.agents.sb3.agent_from_model`); ``curve``: earlier rows (a resumed run),
    continued.  After the first evaluation, :attr:`tasks` are the tasks it evaluates on.
    """

    def __init__(
        self,
        *,
        eval_freq: int,
        n_tasks: int = 64,
        suite: str | None = None,
        seed: int | None = None,
        cache_dir: str | Path | None = None,
        tag: str | None = None,
        curve_path: str | Path | None = None,
        make_agent: Callable[[Any], Agent] | None = None,
        curve: list[dict] | None = None,
        t0: float | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if isinstance(eval_freq, bool) or not isinstance(eval_freq, int) or eval_freq < 1:
            raise ValueError(f"eval_freq must be a positive integer, got {eval_freq!r}")
        if isinstance(n_tasks, bool) or not isinstance(n_tasks, int) or n_tasks < 1:
            raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
        if suite is not None and suite not in SUITES:
            raise ValueError(f"unknown suite {suite!r}; known suites: {', '.join(SUITES)}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if tag is not None and (not isinstance(tag, str) or not tag or "/" in tag or tag == "eval"):
            raise ValueError(f"tag must be a non-empty name without '/' other than SB3's 'eval', got {tag!r}")
        self.eval_freq, self.n_tasks, self.suite, self.seed = eval_freq, n_tasks, suite, seed
        self.cache_dir = cache_dir
        self.tag = tag or ("heldout" if suite is not None else "validation")
        self.curve_path = None if curve_path is None else Path(curve_path)
        self.make_agent = make_agent or agent_from_model
        self.curve: list[dict] = curve if curve is not None else []
        self.t0 = time.perf_counter() if t0 is None else t0
        self.next_at = 0
        self.tasks: list = []
        self.task_seed: int | None = None
        """The sampler seed of the validation tasks (None: a suite)."""

    def _on_training_start(self) -> None:
        done = {r["timesteps"] for r in self.curve}
        if self.num_timesteps == 0 and 0 not in done:
            self._evaluate()
        self.next_at = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _evaluate(self) -> None:
        agent = self.make_agent(self.model)
        env_kwargs = agent.spec.env_kwargs()  # the training env's settings: the agent is made for them
        if self.suite is not None:
            res = evaluate_suite(agent, self.suite, self.n_tasks, env_kwargs=env_kwargs)
            self.tasks = list(load_suite(self.suite, self.n_tasks).tasks)
        else:
            if not self.tasks:
                seed = self.seed if self.seed is not None else int(getattr(self.model, "seed", None) or 0)
                self.task_seed = validation_seed(seed)
                self.tasks = validation_tasks(agent.spec, self.n_tasks, seed)
            # the expert's optima are of the default arm and discretisation: another env's curve has no J/J*
            J_star = [math.nan] * len(self.tasks) if agent.spec.reference_mismatch() else None
            res = evaluate(
                agent, agent.env_id, self.tasks, J_star=J_star, cache_dir=self.cache_dir, env_kwargs=env_kwargs
            )
        row = curve_row(self.num_timesteps, time.perf_counter() - self.t0, res.aggregate)
        self.curve.append(row)
        if self.curve_path is not None:
            self.curve_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.curve_path, "a") as f:
                f.write(json.dumps(row) + "\n")
        for k in ("success_rate", "success_rate_3x", "success_rate_10x", "J_ratio_median", "J_ratio_10x_median"):
            if row[k] is not None:
                self.logger.record(f"{self.tag}/{k}", row[k])
        self.logger.dump(self.num_timesteps)  # at this evaluation's step (else: the next rollout's, the last never)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_at:
            self._evaluate()
            while self.next_at <= self.num_timesteps:
                self.next_at += self.eval_freq
        return True

    def _on_training_end(self) -> None:
        if not self.curve or self.curve[-1]["timesteps"] != self.num_timesteps:
            self._evaluate()
