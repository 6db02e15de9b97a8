"""The neural-plan learner (work in progress): a gate and piecewise plan networks fitted to a branch atlas
(:mod:`training.atlas`; :mod:`training.learners.neural_plan.train`), acting as the agent of saved kind
``neural-plan`` (:mod:`training.learners.neural_plan.agent`); ``python -m training.learners.neural_plan``."""
