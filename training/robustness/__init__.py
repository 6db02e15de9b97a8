"""Robustness: every agent of a benchmark run under model error, noise, delay, motor lag, pushes and starts off the
nominal, scored against the optimum of the arm actually driven.

```bash
python -m training.robustness --config quick --benchmark out/benchmark --out out/robustness   # make run's sweep
python -m training.robustness --config full --benchmark out/benchmark-full --out out/robustness-full
```

```python
from training.robustness import load_config, run_robustness
res = run_robustness(load_config("quick"), "out/benchmark", "out/robustness")
res["figures"]          # per env and family: the re-solving expert's largest size at >= 95 %, each learner's half point
```

| module | what |
|--------|------|
| :mod:`rr_env.perturbations` | the perturbation families: Gymnasium wrappers, seeded and sized |
| :mod:`training.robustness.episodes` | an agent told the nominal tasks on perturbed envs (:func:`run_episodes`) |
| :mod:`training.robustness.references` | J* and J*_tol of a perturbed episode on its true arm from its true start |
| :mod:`training.robustness.config` | :class:`RobustnessConfig` (``training/configs/robustness_<name>.yml``) |
| :mod:`training.robustness.run` | the resumable sweep (:func:`run_robustness`) |
| :mod:`training.robustness.report` | scores, tables, figures and plots |

docs/robustness.md describes the families, how sizes are defined and how to run it.
"""

from training.robustness.config import RobustnessConfig, load_config
from training.robustness.episodes import NOMINAL, Setup, draw_setups, episode_seed, run_episodes
from training.robustness.references import perturbed_reference
from training.robustness.run import find_agents, run_robustness

__all__ = [
    "RobustnessConfig",
    "load_config",
    "run_robustness",
    "find_agents",
    "run_episodes",
    "draw_setups",
    "episode_seed",
    "Setup",
    "perturbed_reference",
    "NOMINAL",
]
