"""The learners of the benchmark, each a module with its config dataclass, its training function, its saved agent
kind and its command line (``python -m training.learners.<name>``), over :mod:`training.common` and the agents
(as Stable-Baselines3 keeps each algorithm in its own folder over its ``common``).

| module | learner | saved kind |
|--------|---------|------------|
| :mod:`training.learners.bc` | behaviour cloning of an MLP on expert demonstrations | ``bc`` |
| :mod:`training.learners.dagger` | DAgger (and DART: noise-injected expert rollouts) from a BC agent, labelled by the re-solving expert | ``dagger``, ``dart`` |
| :mod:`training.learners.ppo` | PPO on the batched vector env, from scratch or residual on a saved agent | ``ppo``, ``ppo-residual`` |
| :mod:`training.learners.plan_library` | the expert's optima of nearby tasks with their second-order sensitivities, TVLQR feedback | ``plan-library`` |
| :mod:`training.learners.plan_network` | a network of a plan library's plans and gains | ``plan-network`` |
| :mod:`training.learners.neural_plan` | a gate and piecewise plan networks fitted to a branch atlas (:mod:`training.atlas`; work in progress) | ``neural-plan`` |
"""
