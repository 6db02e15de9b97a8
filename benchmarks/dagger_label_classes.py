"""Do DAgger's labels on the passive elbow stay in the homotopy class of the demonstration they correct?

DAgger labels every state its mixture policy visits with the oracle's action there.  On the passive elbow,
neighbouring optima lie in different homotopy classes (``benchmarks/elbow_modes.py``), and a label taken from
another class than the demonstration's teaches the regression an average of two motions.  The benchmark's oracle,
the re-solving expert (:class:`training.agents.experts.ResolvingExpertAgent`), starts each episode on the
demonstration's optimum and re-solves warm from its previous plan, so its labels should keep the class; a cold
solve from each visited state (the lowest energy over the target's windings, what a naive oracle would give)
need not.  This script measures both on the DAgger rollouts of a BC agent.

A label's class is the class ``(k, s)`` (:mod:`training.common.homotopy`) of the motion it belongs to: the states
visited up to the labelled step followed by the oracle's plan from there (``k``: the shoulder's extra turns of
the final angle against the demonstration's; ``s``: the sign of the passive link's largest swing away from
the straight path), compared with the demonstration's own class.

    python -m benchmarks.dagger_label_classes --datasets-path out/benchmark/datasets \\
        --agent out/benchmark/agents/RRPassiveElbow-v0/bc --episodes 60 --beta 0.5 \\
        [--cold-episodes 12 --cold-every 8] [--markdown results/dagger_label_classes.md]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, check_input_dir, parse_command
from benchmarks.report import markdown
from expert import Problem, solve
from training import load_agent
from training.common.homotopy import motion_class
from training.common.registry import make_agent
from training.common.rollout import collect
from training.common.spec import env_spec
from training.datasets.reader import load_references

ENV_ID = "RRPassiveElbow-v0"
DATASET_ID = "rr/passive-elbow/expert-v1"


class RecordingOracle:
    """The re-solving expert, recording at every call each row's visited state and the class of its label's
    motion (the visited states so far, then the plan: ``ResolvingExpertAgent.last_classes``)."""

    def __init__(self, oracle, n: int):
        self._o = oracle
        self.visited: list[list[np.ndarray]] = [[] for _ in range(n)]
        self.label_classes: list[list[tuple[int, int] | None]] = [[] for _ in range(n)]
        self.flags: list[list[bool]] = [[] for _ in range(n)]

    def __getattr__(self, name):
        return getattr(self._o, name)

    def predict(self, obs, deterministic: bool = True):
        out = self._o.predict(obs, deterministic)
        for i, (c, o) in enumerate(zip(self._o.controllers, obs)):
            x, k = c.state(o)
            if k < len(self.visited[i]):  # a row that has finished (frozen observations)
                continue
            self.visited[i].append(x)
            self.label_classes[i].append(self._o.last_classes[i])
            self.flags[i].append(bool(self._o.last_in_class[i]))
        return out


def run(
    datasets_path: str, agent_dir: str, episodes: int, beta: float, seed: int, cold_episodes: int, cold_every: int
) -> dict:
    refs_all = load_references(DATASET_ID, datasets_path, env_id=ENV_ID)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(refs_all), min(episodes, len(refs_all)), replace=False)
    refs = [refs_all[i] for i in idx]
    tasks = [r.task for r in refs]
    learner = load_agent(agent_dir, env_id=ENV_ID)
    spec = env_spec(ENV_ID)
    oracle = RecordingOracle(make_agent("resolving-expert", spec), len(tasks))
    demos = collect(spec, tasks, learner, oracle, beta, refs, np.random.default_rng([seed, 1]))
    demo_class = oracle.root_classes
    flags = [f for fl in oracle.flags for f in fl]
    same_k = same_ks = total = 0
    episode_all_same = 0
    for i, judged in enumerate(oracle.label_classes):
        labels = [cl for cl in judged if cl is not None]
        kk, ss = demo_class[i]
        sk = sum(1 for k, s in labels if k == kk)
        sks = sum(1 for k, s in labels if k == kk and s == ss)
        same_k += sk
        same_ks += sks
        total += len(labels)
        episode_all_same += int(sks == len(labels))
    # The naive oracle: a cold solve of the rest of the task from a subset of the same visited states.
    cold_same_k = cold_same_ks = cold_total = cold_fail = 0
    for i in range(min(cold_episodes, len(tasks))):
        c = oracle.controllers[i]
        task = c.task
        kk, ss = demo_class[i]
        visited = np.array(oracle.visited[i])
        for k in range(0, len(visited), cold_every):
            x = visited[k]
            left = task.N - k
            if left < 4:
                continue
            p = Problem("elbow", tuple(float(v) for v in x), task.xf, left * task.dt, left)
            sol = solve(p)
            if not sol.success:
                cold_fail += 1
                continue
            # the cold solve's angles are continuous from x, the state as the controller unwrapped it
            path = np.vstack([visited[: k + 1], np.asarray(sol.x)[1:]])
            k2, s2 = motion_class(path, c.root.x[-1, 0])
            cold_total += 1
            cold_same_k += int(k2 == kk)
            cold_same_ks += int(k2 == kk and s2 == ss)
    return {
        "episodes": len(tasks),
        "beta": beta,
        "labels": total,
        "rollout_success": demos.source["rollout_success"],
        "expert_step_fraction": demos.source["expert_step_fraction"],
        "resolves": oracle.resolves,
        "same_k": same_k / max(total, 1),
        "same_class": same_ks / max(total, 1),
        "flagged_in_class": float(np.mean(flags)) if flags else float("nan"),
        "episodes_all_same": episode_all_same / max(len(tasks), 1),
        "cold_labels": cold_total,
        "cold_failed": cold_fail,
        "cold_same_k": cold_same_k / max(cold_total, 1),
        "cold_same_class": cold_same_ks / max(cold_total, 1),
        "swing_signs": {int(sg): sum(1 for _, t in demo_class if t == sg) for sg in (-1, 0, 1)},
    }


@dataclass(frozen=True)
class DaggerLabelClassesCommand(Command):
    """Do DAgger's labels on the passive elbow stay in the homotopy class of the demonstration they correct?"""

    datasets_path: str
    """The directory holding the elbow expert dataset (Minari)."""
    agent: str
    """A saved elbow agent directory: DAgger's learner (its BC start)."""
    episodes: int = 60
    """DAgger rollouts (dataset tasks)."""
    beta: float = 0.5
    """The mixture's expert share (DAgger's first round), in [0, 1]."""
    seed: int = 0
    """Seed of the tasks drawn and of the mixture."""
    cold_episodes: int = 12
    """Episodes whose states are also labelled cold."""
    cold_every: int = 8
    """Label every n-th visited state cold."""

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.cold_every < 1 or self.cold_episodes < 0 or not 0.0 <= self.beta <= 1.0:
            raise ValueError("--episodes and --cold-every must be >= 1, --cold-episodes >= 0, --beta in [0, 1]")
        at_least("--seed", self.seed, 0)

    def check(self) -> None:
        super().check()
        check_input_dir(self.datasets_path, "--datasets-path")
        check_input_dir(self.agent, "--agent")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(DaggerLabelClassesCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        r = run(a.datasets_path, a.agent, a.episodes, a.beta, a.seed, a.cold_episodes, a.cold_every)
        print(
            f"DAgger rollouts of `{a.agent}` on {r['episodes']} tasks of `{a.datasets_path}` "
            f"(beta {r['beta']}: the expert acted on {100 * r['expert_step_fraction']:.0f} % of the steps; "
            f"rollout success {100 * r['rollout_success']:.1f} %; {r['resolves']} re-solves; "
            f"the demonstrations' swing signs s = -1 / 0 / +1: {r['swing_signs'][-1]} / {r['swing_signs'][0]} / "
            f"{r['swing_signs'][1]}; the oracle flagged {100 * r['flagged_in_class']:.1f} % of its labels in class, "
            "the labels DAgger keeps with `class_consistent_labels`).\n"
        )
        print(
            "| oracle | labels | same winding k as the demonstration | same class (k, s) | episodes with every label in class |"
        )
        print("|---|---|---|---|---|")
        print(
            f"| re-solving expert (warm from the demonstration's plan; the benchmark's) | {r['labels']} | "
            f"{100 * r['same_k']:.1f} % | {100 * r['same_class']:.1f} % | {100 * r['episodes_all_same']:.1f} % |"
        )
        if r["cold_labels"]:
            print(
                f"| cold solve from the visited state (lowest energy over the windings) | {r['cold_labels']} "
                f"(every {a.cold_every}th state of {a.cold_episodes} episodes; {r['cold_failed']} failed) | "
                f"{100 * r['cold_same_k']:.1f} % | {100 * r['cold_same_class']:.1f} % | - |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
