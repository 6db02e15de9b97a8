"""SB3 callbacks for any algorithm on these envs: the held-out evaluation during training.

```python
from stable_baselines3 import SAC
from training.callbacks import HeldOutEvalCallback
model = SAC("MlpPolicy", venv, tensorboard_log="runs/sac/tb")
model.learn(100_000, callback=HeldOutEvalCallback(eval_freq=10_000, n_tasks=64, curve_path="runs/sac/eval_curve.jsonl"))
```

Every ``eval_freq`` env steps, and at the start and the end of training, the current policy (its pipeline read
from the model's env: :func:`training.sb3.agent_from_model`) is evaluated on the first ``n_tasks`` tasks of the
env's held-out suite (:func:`training.evaluate.evaluate_suite`, deterministic actions); each evaluation is a row
of :attr:`HeldOutEvalCallback.curve`, a line of ``curve_path`` (JSON lines) and TensorBoard's ``eval/*``
scalars, written at the env step of the evaluation (``logger.dump(num_timesteps)``, as SB3's ``EvalCallback``
does), so TensorBoard and the curve file hold the same points.  SB3's own ``rollout/success_rate`` comes from
the env's ``info["is_success"]``.
"""

from __future__ import annotations

from training.common.extras import require

require("stable_baselines3", by="training.callbacks")

import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Callable  # noqa: E402

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from training.common.agent import Agent  # noqa: E402
from training.evaluate import evaluate_suite  # noqa: E402
from training.sb3 import agent_from_model  # noqa: E402
from training.suites import default_suite  # noqa: E402

__all__ = ["HeldOutEvalCallback", "curve_row"]


def curve_row(timesteps: int, wall_s: float, aggregate: dict) -> dict:
    """One row of a learning curve from an evaluation's aggregate."""
    jr = aggregate["J_ratio"]["median"] if aggregate["J_ratio"] else None
    jr10 = aggregate["J_ratio_10x"]["median"] if aggregate["J_ratio_10x"] else None
    return {"timesteps": int(timesteps), "wall_s": round(wall_s, 1), "success_rate": aggregate["success_rate"],
            "success_rate_3x": aggregate["success_rate_3x"], "success_rate_10x": aggregate["success_rate_10x"],
            "J_ratio_median": jr, "J_ratio_10x_median": jr10,
            "scaled_error_median": (aggregate["scaled_error"] or {}).get("median")}


class HeldOutEvalCallback(BaseCallback):
    """The held-out evaluation every ``eval_freq`` env steps, at the start and at the end (module docstring).

    ``suite``: the suite's name (default: the training env's); ``curve_path``: a JSON-lines file the rows are
    appended to; ``make_agent``: the agent of the model (default :func:`training.sb3.agent_from_model`);
    ``curve``: earlier rows (a resumed run), continued.
    """

    def __init__(self, *, eval_freq: int, n_tasks: int = 64, suite: str | None = None,
                 curve_path: str | Path | None = None, make_agent: Callable[[Any], Agent] | None = None,
                 curve: list[dict] | None = None, t0: float | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(eval_freq, bool) or not isinstance(eval_freq, int) or eval_freq < 1:
            raise ValueError(f"eval_freq must be a positive integer, got {eval_freq!r}")
        if isinstance(n_tasks, bool) or not isinstance(n_tasks, int) or n_tasks < 1:
            raise ValueError(f"n_tasks must be a positive integer, got {n_tasks!r}")
        self.eval_freq, self.n_tasks, self.suite = eval_freq, n_tasks, suite
        self.curve_path = None if curve_path is None else Path(curve_path)
        self.make_agent = make_agent or agent_from_model
        self.curve: list[dict] = curve if curve is not None else []
        self.t0 = time.perf_counter() if t0 is None else t0
        self.next_at = 0

    def _on_training_start(self) -> None:
        done = {r["timesteps"] for r in self.curve}
        if self.num_timesteps == 0 and 0 not in done:
            self._evaluate()
        self.next_at = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def _evaluate(self) -> None:
        agent = self.make_agent(self.model)
        suite = self.suite or default_suite(agent.env_id)
        res = evaluate_suite(agent, suite, self.n_tasks)
        row = curve_row(self.num_timesteps, time.perf_counter() - self.t0, res.aggregate)
        self.curve.append(row)
        if self.curve_path is not None:
            self.curve_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.curve_path, "a") as f:
                f.write(json.dumps(row) + "\n")
        for k in ("success_rate", "success_rate_3x", "success_rate_10x", "J_ratio_median", "J_ratio_10x_median"):
            if row[k] is not None:
                self.logger.record(f"eval/{k}", row[k])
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
