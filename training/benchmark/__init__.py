"""training.benchmark: datasets, BC, DAgger, PPO and the baselines, evaluated on the held-out suites.

    python -m training.benchmark --config quick --out out/benchmark

| module | holds |
|--------|-------|
| :mod:`~training.benchmark.config` | :class:`BenchmarkConfig`, :func:`load_config` (``training/configs/benchmark_*.yml``), the output layout |
| :mod:`~training.benchmark.learners` | :data:`LEARNERS`: per learned kind its typed settings, training and reuse |
| :mod:`~training.benchmark.jobs` | the typed :class:`Job` s and :func:`run_job` (make an agent, evaluate it) |
| :mod:`~training.benchmark.report` | statistics (:func:`bootstrap_ci`, :func:`summarise`), :func:`render_table`, the figures |
| :mod:`~training.benchmark.run` | :func:`run_benchmark`: the stages (module docstring there) |
| ``__main__`` | the command line |
"""

from training.common.extras import require

require("torch", "stable_baselines3", "yaml", "minari", by="training.benchmark")

from training.benchmark.config import BASELINES, LEARNED, BenchmarkConfig, load_config  # noqa: E402
from training.benchmark.jobs import Job, make_jobs, run_job  # noqa: E402
from training.benchmark.learners import LEARNERS, Learner  # noqa: E402
from training.benchmark.report import bootstrap_ci, render_table, summarise  # noqa: E402
from training.benchmark.run import run_benchmark  # noqa: E402

__all__ = [
    "BenchmarkConfig",
    "load_config",
    "run_benchmark",
    "bootstrap_ci",
    "render_table",
    "summarise",
    "LEARNED",
    "BASELINES",
    "LEARNERS",
    "Learner",
    "Job",
    "make_jobs",
    "run_job",
]
