"""training: expert datasets, BC / DAgger / PPO agents, and the benchmark against the optimal energy J*.

    import training
    agent = training.load_agent("out/benchmark/agents/RRPassiveElbow-v0/dagger")    # or "closed-loop-expert", env_id=...
    res = training.evaluate_suite(agent, "elbow-heldout")                             # per task J, J*, success, ...

Modules: :mod:`training.agents` (the agent interface, built-ins, :func:`load_agent`), :mod:`training.evaluate`
(the evaluator, ``python -m training.evaluate``), :mod:`training.suites` (held-out suites, J* cache),
:mod:`training.bc`, :mod:`training.dagger`, :mod:`training.ppo` (learners), :mod:`training.wrappers` and
:mod:`training.features` (reward and observation design), :mod:`training.benchmark` (``python -m
training.benchmark``), :mod:`training.plots`; :mod:`training.datasets` and :mod:`training.experts` (expert
datasets and the open-/closed-loop experts), :mod:`training._parallel` (process pool / Ray runner).
"""

from training.agents import Agent, load_agent


def evaluate_suite(agent, suite, n=None, **kwargs):
    """:func:`training.evaluate.evaluate_suite` (imported lazily)."""
    from training.evaluate import evaluate_suite as _f

    return _f(agent, suite, n, **kwargs)


__all__ = ["Agent", "load_agent", "evaluate_suite"]
