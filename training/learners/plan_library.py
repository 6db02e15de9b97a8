"""Plan library: a learned agent made of the expert's optima and their second-order sensitivities to the task.

```bash
python -m training.learners.plan_library --env RRPassiveElbow-v0 --dataset rr/passive-elbow/expert-v1 \
    --datasets-path out/datasets --out out/plan-library/elbow --extra-tasks 6000 --seed 0
```

**What it learns.** Every optimum ``u*(p)`` of the sampler's task family is a smooth function of the task's
parameters ``p`` within one homotopy class (one local optimum followed by continuation).  The library stores,
for each solved task ``p_i``, the optimal controls and states and their first and second derivatives with
respect to ``p`` (central differences of warm expert re-solves, in the same class), and the TVLQR gains along the
optimum on the env's implicit-midpoint map.  For a new task ``q`` the agent takes the ``neighbours`` nearest
entries, predicts each one's plan by its second-order Taylor expansion at ``q - p_i`` and keeps the one whose
expansion is most trustworthy (the smallest second-order term relative to the plan, ``selection="trust"``; the
measurements in docs/experiments/elbow-learning.md chose it over the nearest entry and over the lowest
predicted energy).  It acts ``u_k = u~_k(q) - K_k (x - x~_k(q))``, the feedback from step ``feedback_from * N``
on (tracking a predicted plan early in the motion costs more than it corrects).  No solver runs while it acts:
the expert only makes the training data.

**Symmetries, so fewer tasks cover the family.**  The horizontal arm without friction is invariant to a rotation
of the base (``theta1``), to the mirror ``(theta, u) -> (-theta, -u)``, and to time scaling: if ``x(t), u(t)`` is
a motion of horizon ``T``, then ``x(t / s)`` (velocities ``/ s``) under ``u(t / s) / s**2`` is one of horizon
``s T`` (the energy scales by ``s**-3``; the midpoint map with ``dt = T / N`` scales the same way).  So every
entry is stored in the canonical frame ``theta1(0) = 0``, ``T = 1``, and a task is looked up with its mirror
image.  Parameters ``p`` of the canonical task (the literal target of the entry's winding):

| passive | search key (task) | ``p`` (canonical literal problem) |
|---------|-------------------|-----------------------------------|
| elbow | ``theta2(0)``, ``wrap(theta1f - theta1(0))``, ``wrap(theta2f - theta2(0))`` [rad] | ``theta2(0)``, ``D1``, ``D2`` (``D = theta_f + 2 pi k - theta(0)``) |
| shoulder | ``theta2(0)``, ``T dtheta1(0)``, ``T dtheta2(0)``, ``wrap(theta2f - theta2(0))`` | the same with ``D2`` |

The library covers the tasks of the env's :class:`rr_env.TaskSampler` family (elbow: rest to rest; shoulder:
``theta1(T)``, ``dtheta1(T)`` free); a task of another form is a ``ValueError`` at ``reset``.

**Data.**  The entries are the dataset's demonstrations (each re-solved from its own controls in two Newton
iterations, so the entry is the demonstration's optimum) and ``extra_tasks`` tasks of the env's sampler (a stream
of this ``seed``), each solved by warm re-solves from the ``candidates`` most trustworthy predictions of the
library so far (the lowest energy kept): continuation in task space, at ~0.1-0.2 s a task where a cold solve
with the windings search costs ~1-3 s on the elbow.

Saved in ``--out``: ``library.npz`` (the arrays, float32 except the keys and parameters), ``config.json``,
``history.json`` and ``agent.json`` (written last).  An interrupted build keeps ``library.partial.npz`` (every
``checkpoint_every`` tasks) and the same command resumes it.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm import tqdm

import expert
from expert import Problem
from expert.library import task_key
from expert.solution import Solution, SolverOptions, guess_from_controls
from expert.targets import nearest
from rr_env import Task, TaskSampler
from rr_env.cli import check_output_dir, fail, interruptible, parse
from rr_env.integrators import IntegrationFailed, rollout
from rr_env.params import ArmParams
from rr_env.tasks import wrap_angle
from training.common.agent import Agent
from training.common.io import OutputLock, atomic_write_bytes, atomic_write_text, npz_bytes
from training.common.observation import state_from_obs
from training.common.provenance import settings_hash
from training.common.references import OptimalReference
from training.common.registry import read_agent_json
from training.common.spec import EnvSpec, env_spec, saved_spec, training_spec
from training.common.tvlqr import TVLQRWeights, optimum_gains
from training.datasets.reader import dataset_identity, dataset_spec, load_references, open_dataset
from training.suites import check_training_seed

__all__ = [
    "PlanLibraryConfig",
    "PlanLibrary",
    "PlanLibraryAgent",
    "Prediction",
    "TaskPlan",
    "family_error",
    "feedback_step",
    "check_feedback",
    "load_library",
    "build_library",
    "train_plan_library",
    "solve_by_continuation",
    "task_controls",
    "canonical_key",
    "entry_tasks",
    "library_file",
    "PlanLibraryCommand",
    "KIND",
    "library_spec",
]

KIND = "plan-library"
"""The ``kind`` of a saved plan-library agent (``agent.json``)."""
TWO_PI = 2.0 * math.pi
MAX_STEP_ANGLE = 1.0
"""The environments' midpoint step refinement [rad] (:mod:`rr_env.integrators`), used to replay demonstrations."""
_FORMAT = 1


@dataclass
class PlanLibraryConfig:
    """Settings of a plan library (module docstring)."""

    env_id: str = "RRPassiveElbow-v0"
    """Env the agent acts in (its dataset's env; on the command line the default is the dataset's)."""
    seed: int = 0
    """Seed of the extra tasks' stream."""
    extra_tasks: int = 0
    """Tasks of the env's sampler solved by continuation from the library and added to it."""
    candidates: int = 3
    """Library predictions re-solved per extra task (the most trustworthy distinct ones; the lowest energy kept)."""
    neighbours: int = 8
    """Nearest entries (of the task and of its mirror image) whose predictions the agent compares."""
    selection: Literal["trust", "nearest", "energy"] = "trust"
    """Which neighbour's plan the agent follows: smallest second-order term, nearest, or lowest predicted energy."""
    feedback_from: float = 0.75
    """Fraction of the horizon after which the TVLQR feedback acts (0: from the first step; 1: open loop); the
    library stores states and gains from this step on."""
    fd_step: float = 1e-2
    """Step of the central differences of the sensitivities [rad, or rad per canonical second]."""
    checkpoint_every: int = 1000
    """Extra tasks between saves of the partial library."""

    def __post_init__(self) -> None:
        for name in ("extra_tasks", "candidates", "neighbours", "checkpoint_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"PlanLibraryConfig.{name} must be an integer, got {v!r}")
        if self.extra_tasks < 0:
            raise ValueError(f"PlanLibraryConfig.extra_tasks must be >= 0, got {self.extra_tasks}")
        for name in ("candidates", "neighbours", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"PlanLibraryConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.selection not in ("trust", "nearest", "energy"):
            raise ValueError(
                f"PlanLibraryConfig.selection must be 'trust', 'nearest' or 'energy', got {self.selection!r}"
            )
        if not 0.0 <= float(self.feedback_from) <= 1.0:
            raise ValueError(f"PlanLibraryConfig.feedback_from must lie in [0, 1], got {self.feedback_from!r}")
        if not 0.0 < float(self.fd_step) <= 0.1:
            raise ValueError(f"PlanLibraryConfig.fd_step must lie in (0, 0.1], got {self.fd_step!r}")
        check_training_seed(self.seed)


# --------------------------------------------------------------------------------------------------------
# The canonical frame
# --------------------------------------------------------------------------------------------------------
def family_error(task: Task, passive: str) -> str | None:
    """Why ``task`` is not of the family the library covers (None: it is)."""
    fixed = tuple(v is not None for v in task.xf)
    if passive == "elbow":
        if fixed != (True, True, True, True) or any(abs(v) > 0.0 for v in task.x0[2:]) or any(task.xf[2:]):
            return "the passive-elbow library covers rest-to-rest tasks (x0 and xf velocities 0, every target fixed)"
    elif fixed != (False, True, False, True) or task.xf[3] != 0.0:
        return "the passive-shoulder library covers tasks with theta1(T), dtheta1(T) free and dtheta2(T) = 0"
    if task.angles != "modulo":
        return "the library's tasks count target angles modulo 2 pi (the env's own tasks)"
    return None


def canonical_key(task: Task, passive: str) -> tuple[np.ndarray, float]:
    """The search key of ``task`` (module docstring table) and its horizon T [s]: :func:`expert.library.task_key`
    at the winding of the target nearest the start (the angles' moves wrapped to (-pi, pi])."""
    problem = Problem.from_task(task, passive)
    return task_key(problem, nearest(problem, np.asarray(task.x0, dtype=np.float64))), float(task.T)


def _canonical_task(passive: str, p: np.ndarray, N: int) -> Task:
    """The canonical literal task of parameters ``p``: theta1(0) = 0, T = 1."""
    if passive == "elbow":
        return Task((0.0, p[0], 0.0, 0.0), (p[1], p[0] + p[2], 0.0, 0.0), 1.0, N, angles="literal")
    return Task((0.0, p[0], p[1], p[2]), (None, p[0] + p[3], None, 0.0), 1.0, N, angles="literal")


def library_file(path: str | Path) -> Path:
    """``path`` itself (a ``library.npz``) or the ``library.npz`` of a plan-library agent directory."""
    path = Path(path)
    return path / "library.npz" if path.is_dir() else path


def load_library(path: str | Path, env_id: str) -> PlanLibrary:
    """The plan library in ``path`` (an agent directory or its ``library.npz``) for an agent of ``env_id``;
    ``ValueError`` naming ``path`` if there is none or it is of the other passive joint."""
    f = library_file(path)
    if not f.is_file():
        raise ValueError(f"{path}: no plan library there (no {f})")
    library, _ = PlanLibrary.load(f)
    if env_spec(env_id).passive != library.passive:
        raise ValueError(f"{path}: a library of the passive {library.passive}, not of {env_id}")
    return library


def check_feedback(config: PlanLibraryConfig, library_k0: int, N: int) -> int:
    """The feedback step of ``config`` (:func:`feedback_step`); ``ValueError`` if it acts before ``library_k0``,
    the first step a library stores states and gains for."""
    k = feedback_step(config, N)
    if k < library_k0:
        raise ValueError(
            f"feedback_from {config.feedback_from} acts before step {library_k0}, the first step the "
            "library stores states and gains for (build it with a lower feedback_from)"
        )
    return k


def entry_tasks(library: PlanLibrary) -> list[tuple[Task, np.ndarray]]:
    """Every entry of ``library`` as ``(task, u)``: its canonical task (theta1(0) = 0, T = 1, the literal target of
    the winding it reaches, written with angles modulo 2 pi as the env's tasks) and its optimal controls [N m]
    (e.g. to fill the expert's library of solved tasks, ``python -m training.start_library``)."""
    out = []
    for p, U in zip(library.p[: library.n], library.arrays["U"][: library.n]):
        t = _canonical_task(library.passive, p, library.N)
        out.append((Task(t.x0, t.xf, t.T, t.N), np.asarray(U, dtype=np.float64)))
    return out


def _params_of(task: Task, passive: str, x_final: np.ndarray) -> np.ndarray:
    """``p`` of ``task`` with the winding its optimum reaches (``x_final``, the replayed final state)."""
    x0, xf, T = task.x0, task.xf, float(task.T)
    k2 = round((x_final[1] - xf[1]) / TWO_PI)
    D2 = xf[1] + TWO_PI * k2 - x0[1]
    th2 = float(wrap_angle(x0[1]))
    if passive == "elbow":
        k1 = round((x_final[0] - xf[0]) / TWO_PI)
        return np.array([th2, xf[0] + TWO_PI * k1 - x0[0], D2])
    return np.array([th2, x0[2] * T, x0[3] * T, D2])


# --------------------------------------------------------------------------------------------------------
# Entries
# --------------------------------------------------------------------------------------------------------
_FIELDS = ("U", "gU", "hU", "X", "gX", "hX", "K")
"""Arrays of one entry: controls (N,), their gradient (N, m) and Hessian (N, m, m) in p; from the feedback step
k0 = round(feedback_from N) on, states (N+1-k0, 4) with their gradient and Hessian and the TVLQR gains (N-k0, 4)
(the states are needed only where the feedback acts; their Hessian matters as much as the controls')."""


_RESOLVE = SolverOptions(fallback=False)
"""Re-solves at a neighbouring task and of an extra task from a library prediction: the same local optimum or
nothing (no multistart, which could land in another class)."""
_TOLERANCES = np.full(4, 1e-2)
"""The env's success tolerances [rad, rad/s], the scale of the gains' terminal weight (as the closed-loop expert's)."""


class _EntryBuilder:
    """Makes library entries with the expert (the only place it is used)."""

    def __init__(self, passive: str, N: int, fd_step: float, params: ArmParams, k0: int) -> None:
        self.passive, self.N, self.h, self.params, self.k0 = passive, N, float(fd_step), params, k0
        self.resolves = 0

    def problem(self, p: np.ndarray) -> Problem:
        return Problem.from_task(_canonical_task(self.passive, p, self.N), self.passive, self.params)

    def resolve(self, p: np.ndarray, guess: Solution) -> Solution | None:
        self.resolves += 1
        try:
            s = expert.resolve(self.problem(p), guess, _RESOLVE)
        except (ValueError, ArithmeticError):
            return None
        return s if s.success and np.all(np.isfinite(s.u)) else None

    def entry(self, p: np.ndarray, s: Solution) -> dict | None:
        """The arrays of the optimum ``s`` of parameters ``p`` (None if a neighbouring re-solve fails)."""
        m, h, N, k0 = p.shape[0], self.h, self.N, self.k0
        gU, gX = np.empty((N, m)), np.empty((N + 1, 4, m))
        hU, hX = np.empty((N, m, m)), np.empty((N + 1, 4, m, m))
        for j in range(m):
            e = np.zeros(m)
            e[j] = h
            plus, minus = self.resolve(p + e, s), self.resolve(p - e, s)
            if plus is None or minus is None:
                return None
            gU[:, j] = (plus.u - minus.u) / (2 * h)
            gX[..., j] = (plus.x - minus.x) / (2 * h)
            hU[:, j, j] = (plus.u - 2 * s.u + minus.u) / h**2
            hX[..., j, j] = (plus.x - 2 * s.x + minus.x) / h**2
        for a in range(m):
            for b in range(a + 1, m):
                e = np.zeros(m)
                e[a] = e[b] = h
                up, down = self.resolve(p + e, s), self.resolve(p - e, s)  # along e_a + e_b: O(h^2) as the rest
                if up is None or down is None:
                    return None
                hU[:, a, b] = hU[:, b, a] = 0.5 * ((up.u - 2 * s.u + down.u) / h**2 - hU[:, a, a] - hU[:, b, b])
                hX[..., a, b] = hX[..., b, a] = 0.5 * ((up.x - 2 * s.x + down.x) / h**2 - hX[..., a, a] - hX[..., b, b])
        K = optimum_gains(self.params, self.passive, s, 1.0 / N, TVLQRWeights(), _TOLERANCES)
        return {
            "p": p,
            "J": float(s.cost),
            "U": s.u,
            "gU": gU,
            "hU": hU,
            "X": s.x[k0:],
            "gX": gX[k0:],
            "hX": hX[k0:],
            "K": K[k0:],
        }


# --------------------------------------------------------------------------------------------------------
# The library
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Prediction:
    """A predicted plan in the canonical frame: which entry, its mirror sign, controls and states, gains."""

    entry: int
    sign: float
    p: np.ndarray
    """The predicted plan's canonical parameters, in the entry's (possibly mirrored) frame."""
    U: np.ndarray
    X: np.ndarray
    K: np.ndarray
    trust: float
    """Size of the second-order term relative to the plan (small: the expansion is reliable)."""
    energy: float
    """Predicted canonical energy sum h U^2."""
    distance: float


class PlanLibrary:
    """The entries' arrays (canonical frame) with a growing capacity, and the prediction of a task's plan."""

    def __init__(self, passive: str, N: int, m: int, capacity: int, k0: int) -> None:
        self.passive, self.N, self.m, self.k0 = passive, int(N), int(m), int(k0)
        self.n = 0
        self.key = np.zeros((capacity, m))
        self.p = np.zeros((capacity, m))
        self.J = np.zeros(capacity)
        t = N - k0
        shapes = {
            "U": (N,),
            "gU": (N, m),
            "hU": (N, m, m),
            "X": (t + 1, 4),
            "gX": (t + 1, 4, m),
            "hX": (t + 1, 4, m, m),
            "K": (t, 4),
        }
        self.arrays = {f: np.zeros((capacity, *shapes[f]), dtype=np.float32) for f in _FIELDS}

    def add(self, key: np.ndarray, entry: dict) -> None:
        if self.n == self.key.shape[0]:
            raise ValueError("the library is full")
        i = self.n
        self.key[i], self.p[i], self.J[i] = key, entry["p"], entry["J"]
        for f in _FIELDS:
            self.arrays[f][i] = entry[f]
        self.n += 1

    def _expand(self, i: int, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        a = self.arrays
        U1 = a["U"][i] + a["gU"][i] @ delta
        second = 0.5 * np.einsum("nab,a,b->n", a["hU"][i], delta, delta)
        U = U1 + second
        X = a["X"][i] + a["gX"][i] @ delta + 0.5 * np.einsum("nsab,a,b->ns", a["hX"][i], delta, delta)
        return U.astype(np.float64), X.astype(np.float64), float(np.linalg.norm(second) / max(np.linalg.norm(U), 1e-12))

    def candidates(self, key: np.ndarray, k: int) -> list[Prediction]:
        """The predictions of the ``k`` nearest entries to ``key`` or to its mirror image, nearest first."""
        if self.n == 0:
            raise ValueError("the plan library is empty")
        out = []
        keys = self.key[: self.n]
        for sign in (1.0, -1.0):
            d = keys - sign * key
            d[:, 0] = wrap_angle(d[:, 0])
            dist = np.sqrt(np.sum(d * d, axis=1))
            for i in np.argsort(dist)[:k]:
                U, X, trust = self._expand(int(i), -d[i])
                out.append(
                    Prediction(
                        int(i),
                        sign,
                        self.p[i] - d[i],
                        U,
                        X,
                        self.arrays["K"][i].astype(np.float64),
                        trust,
                        float(np.sum(U * U) / self.N),
                        float(dist[i]),
                    )
                )
        out.sort(key=lambda c: c.distance)
        return out[:k]

    def predict(self, key: np.ndarray, k: int, selection: str) -> Prediction:
        cands = self.candidates(key, k)
        if selection == "nearest":
            return cands[0]
        if selection == "energy":
            return min(cands, key=lambda c: c.energy)
        return min(cands, key=lambda c: c.trust)

    def prefix(self, n: int) -> PlanLibrary:
        """The library of the first ``n`` entries (a build with fewer extra tasks: the stream is the same)."""
        n = min(int(n), self.n)
        out = PlanLibrary(self.passive, self.N, self.m, n, self.k0)
        out.n = n
        out.key[:], out.p[:], out.J[:] = self.key[:n], self.p[:n], self.J[:n]
        for f in _FIELDS:
            out.arrays[f][:] = self.arrays[f][:n]
        return out

    # ---- storage
    def save(self, path: Path, extra: dict) -> None:
        n = self.n
        arrays = {f: v[:n] for f, v in self.arrays.items()}
        buf = npz_bytes(
            key=self.key[:n],
            p=self.p[:n],
            J=self.J[:n],
            **arrays,
            meta=np.array(
                json.dumps(
                    {"format": _FORMAT, "passive": self.passive, "N": self.N, "m": self.m, "k0": self.k0, **extra}
                )
            ),
        )
        atomic_write_bytes(path, buf)

    @classmethod
    def load(cls, path: Path, capacity: int | None = None) -> tuple[PlanLibrary, dict]:
        try:
            with np.load(path) as z:
                meta = json.loads(str(z["meta"]))
                n = int(z["key"].shape[0])
                lib = cls(meta["passive"], meta["N"], meta["m"], max(n, capacity or 0), meta["k0"])
                lib.n = n
                lib.key[:n], lib.p[:n], lib.J[:n] = z["key"], z["p"], z["J"]
                for f in _FIELDS:
                    lib.arrays[f][:n] = z[f]
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable plan library ({type(exc).__name__}: {exc})") from None
        if meta.get("format") != _FORMAT:
            raise ValueError(f"{path}: plan library format {meta.get('format')!r}, this version reads {_FORMAT}")
        return lib, meta


def feedback_step(config: PlanLibraryConfig, N: int) -> int:
    """The first step at which the agent's feedback acts: ``round(feedback_from * N)``."""
    return int(round(config.feedback_from * N))


def _key_size(passive: str) -> int:
    return 3 if passive == "elbow" else 4


def build_library(
    references: Sequence[OptimalReference],
    config: PlanLibraryConfig,
    *,
    params: ArmParams | None = None,
    partial: Path | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> tuple[PlanLibrary, dict]:
    """The library of the demonstrations ``references`` and ``config.extra_tasks`` continued tasks, and its history.

    ``partial``: a file the library is saved to every ``checkpoint_every`` extra tasks and resumed from (its
    extra tasks are not solved again).  ``progress(done, total, entries)`` is called after each extra task.
    """
    spec = env_spec(config.env_id)
    passive = spec.passive
    params = ArmParams() if params is None else params
    refs = [r for r in references if r.success]
    if not refs:
        raise ValueError("the plan library needs at least one successful demonstration")
    N = refs[0].task.N
    if any(r.task.N != N for r in refs):
        raise ValueError("the demonstrations' tasks have different N")
    for r in refs:
        why = family_error(r.task, passive)
        if why is not None:
            raise ValueError(f"a demonstration's task is not of the library's family: {why}")
    k0 = feedback_step(config, N)
    builder = _EntryBuilder(passive, N, config.fd_step, params, k0)
    t0 = time.perf_counter()
    lib, done = None, 0
    if partial is not None and partial.exists():
        lib, meta = PlanLibrary.load(partial, capacity=len(refs) + config.extra_tasks)
        done = int(meta.get("extra_done", 0))
    hist = {
        "demonstrations": len(refs),
        "demonstrations_kept": 0,
        "extra_tasks": config.extra_tasks,
        "extra_kept": 0,
        "resolves": 0,
    }
    if lib is None:
        lib = PlanLibrary(passive, N, _key_size(passive), len(refs) + config.extra_tasks, k0)
        for r in refs:
            if _add_demonstration(lib, builder, r, params):
                hist["demonstrations_kept"] += 1
        if partial is not None:
            lib.save(partial, {"extra_done": 0, "history": hist})
    else:
        hist = {**hist, **meta.get("history", {})}
    sampler = TaskSampler(passive, N=N)
    rng = np.random.default_rng([check_training_seed(config.seed), 0x504C])  # the stream of this seed's extra tasks
    for j in range(config.extra_tasks):
        task = sampler.sample(rng)  # drawn even when resumed past it: the stream stays the same
        if j < done:
            continue
        if _add_continued(lib, builder, task, config):
            hist["extra_kept"] += 1
        if partial is not None and ((j + 1) % config.checkpoint_every == 0):
            lib.save(
                partial, {"extra_done": j + 1, "history": {**hist, "resolves": hist["resolves"] + builder.resolves}}
            )
        if progress is not None:
            progress(j + 1, config.extra_tasks, lib.n)
    hist["resolves"] += builder.resolves
    hist["entries"] = lib.n
    hist["build_s"] = round(time.perf_counter() - t0, 1)
    return lib, hist


def _add_demonstration(lib: PlanLibrary, builder: _EntryBuilder, ref: OptimalReference, params: ArmParams) -> bool:
    task, passive = ref.task, lib.passive
    T = float(task.T)
    u = np.asarray(ref.u_star, dtype=np.float64)
    try:
        x = rollout(params, passive, np.asarray(task.x0, dtype=np.float64), u, task.dt, max_step_angle=MAX_STEP_ANGLE)
    except (ValueError, ArithmeticError, IntegrationFailed):
        return False
    p = _params_of(task, passive, x[-1])
    problem = builder.problem(p)
    x_can = x.copy()
    x_can[:, 0] -= task.x0[0]
    x_can[:, 1] += p[0] - task.x0[1]
    x_can[:, 2:] *= T
    s = builder.resolve(p, guess_from_controls(problem, u * T * T, x_can))
    if s is None or abs(s.cost - ref.J_star * T**3) > 1e-6 * max(ref.J_star * T**3, 1.0):
        return False  # the demonstration is not this problem's optimum (it should be: a damaged dataset?)
    entry = builder.entry(p, s)
    if entry is None:
        return False
    lib.add(canonical_key(task, passive)[0], entry)
    return True


def _continue(
    lib: PlanLibrary, builder: _EntryBuilder, task: Task, candidates: int, neighbours: int
) -> tuple[Solution | None, np.ndarray | None]:
    """The lowest-energy canonical optimum of ``task`` reached by warm re-solves from the ``candidates`` most
    trustworthy distinct predictions among the ``neighbours`` nearest entries, and its parameters ``p``."""
    key, _ = canonical_key(task, lib.passive)
    cands = sorted(lib.candidates(key, neighbours), key=lambda c: c.trust)
    best, best_p, tried = None, None, []
    for c in cands:
        if len(tried) == candidates:
            break
        if any(np.linalg.norm(c.sign * c.U - V) < 0.05 * np.linalg.norm(V) for V in tried):
            continue  # the same plan as a candidate already solved
        tried.append(c.sign * c.U)
        p = c.sign * c.p
        problem = builder.problem(p)
        u = c.sign * c.U
        try:
            x = rollout(
                builder.params,
                lib.passive,
                np.asarray(problem.x0, dtype=np.float64),
                u,
                problem.h,
                max_step_angle=MAX_STEP_ANGLE,
            )
        except (ValueError, ArithmeticError, IntegrationFailed):
            continue  # a prediction the arm cannot even replay
        s = builder.resolve(p, guess_from_controls(problem, u, x))
        if s is not None and (best is None or s.cost < best.cost):
            best, best_p = s, p
    return best, best_p


def solve_by_continuation(
    library: PlanLibrary, task: Task, *, candidates: int = 3, neighbours: int = 8, params: ArmParams | None = None
) -> Solution | None:
    """An optimum of ``task`` by continuation from the library (what its extra tasks are made with): warm expert
    re-solves from the most trustworthy predictions, the lowest energy kept; None if none converges.

    The solution is the canonical literal problem's (theta1(0) = 0, T = 1; its energy times ``T**-3`` is the
    task's).  A local optimum of one of the neighbours' classes, not a search of every class: how often it is the
    best known optimum is measured by ``benchmarks/plan_library_scale.py``.
    """
    why = family_error(task, library.passive)
    if why is not None:
        raise ValueError(f"task {task.to_dict()} is outside the plan library: {why}")
    builder = _EntryBuilder(
        library.passive, library.N, PlanLibraryConfig.fd_step, ArmParams() if params is None else params, library.k0
    )  # (no sensitivities here)
    return _continue(library, builder, task, candidates, neighbours)[0]


def task_controls(solution: Solution, task: Task) -> np.ndarray:
    """The torques [N m] of ``task`` from the optimum ``solution`` of its canonical problem (T = 1, e.g. of
    :func:`solve_by_continuation`): ``u(t / T) / T**2``, the time scaling (module docstring)."""
    return np.asarray(solution.u, dtype=np.float64) / float(task.T) ** 2


def _add_continued(lib: PlanLibrary, builder: _EntryBuilder, task: Task, config: PlanLibraryConfig) -> bool:
    best, best_p = _continue(lib, builder, task, config.candidates, config.neighbours)
    if best is None:
        return False
    entry = builder.entry(best_p, best)
    if entry is None:
        return False
    lib.add(canonical_key(task, lib.passive)[0], entry)
    return True


# --------------------------------------------------------------------------------------------------------
# The agent
# --------------------------------------------------------------------------------------------------------
class TaskPlan:
    """One task's plan in the task's own frame: states ``X (N+1, 4)``, torques ``U (N,)`` [N m], gains ``K (N, 4)``
    of ``u = U_k - K_k (x - X_k)`` in the env's units."""

    __slots__ = ("X", "U", "K", "prediction")

    def __init__(self, task: Task, pred: Prediction) -> None:
        T, s = float(task.T), pred.sign
        X = s * pred.X  # from the feedback step on
        X[:, 2:] /= T
        X[:, 0] += task.x0[0]  # canonical theta1(0) = 0
        X[:, 1] += (
            task.x0[1] - s * pred.p[0]
        )  # canonical theta2(0) = the predicted p[0]: the 2 pi multiple the task writes
        self.X, self.U = X, s * pred.U / (T * T)
        K = pred.K.copy()  # u_can = U_can - K (dtheta, T dtheta_dot) and u = u_can / T^2; the mirror sign cancels
        K[:, :2] /= T * T
        K[:, 2:] /= T
        self.K, self.prediction = K, pred

    def torque(self, obs: np.ndarray, k: int, N: int, k0: int, feedback_from: int) -> float:
        """The torque [N m] at step ``k`` of the episode whose observation is ``obs`` (18,): ``U_k``, with the
        feedback ``- K_j (x - X_j)`` from step ``feedback_from`` on (``j = k - k0``: the plan stores states and
        gains from step ``k0``)."""
        u = float(self.U[k])
        if k >= feedback_from:
            j = k - k0
            x, _ = state_from_obs(obs[None], N, self.X, k0)
            u -= float(self.K[j] @ (x[0] - self.X[j]))
        return u


class PlanLibraryAgent(Agent):
    """The plan-library policy (module docstring): a plan per task at ``reset``, TVLQR feedback along it."""

    name = KIND

    def __init__(self, library: PlanLibrary, config: PlanLibraryConfig, meta: dict | None = None) -> None:
        spec = env_spec(config.env_id)
        if spec.passive != library.passive:
            raise ValueError(f"a library of the passive {library.passive} cannot act in {config.env_id}")
        super().__init__(library_spec(config.env_id, library.N, meta))
        self.library, self.config = library, config
        self.meta = dict(meta or {})
        self.plans: list[TaskPlan] = []
        self.feedback_step = check_feedback(config, library.k0, library.N)

    def reset(self, task) -> None:
        super().reset(task)
        plans = []
        for t in self.tasks:
            why = family_error(t, self.passive)
            if why is not None:
                raise ValueError(f"task {t.to_dict()} is outside the plan library: {why}")
            if t.N != self.library.N:
                raise ValueError(f"the plan library is made for N = {self.library.N}, the task has N = {t.N}")
            key, _ = canonical_key(t, self.passive)
            plans.append(TaskPlan(t, self.library.predict(key, self.config.neighbours, self.config.selection)))
        self.plans = plans

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        k = self.step_index(obs)
        N, k0 = self.library.N, self.library.k0
        out = np.array([plan.torque(obs[i], int(k[i]), N, k0, self.feedback_step) for i, plan in enumerate(self.plans)])
        return self.actions_from_torques(out)

    def describe(self) -> dict:
        return {
            **super().describe(),
            "kind": KIND,
            "entries": self.library.n,
            "selection": self.config.selection,
            "feedback_from": self.config.feedback_from,
            "neighbours": self.config.neighbours,
        }

    @classmethod
    def load(cls, path: str | Path) -> PlanLibraryAgent:
        """The agent saved in directory ``path``."""
        path = Path(path)
        meta = read_agent_json(path)
        if meta.get("kind") != KIND:
            raise ValueError(f"{path / 'agent.json'}: kind {meta.get('kind')!r}, not {KIND!r}")
        library, _ = PlanLibrary.load(path / "library.npz")
        config = PlanLibraryConfig(**meta["config"])
        agent = cls(library, config, meta)
        agent.spec_assumed = saved_spec(meta, str(path / "agent.json"))[1]
        return agent


def library_spec(env_id: str, N: int, meta: dict | None = None) -> EnvSpec:
    """What a plan library (or a plan network of one) of tasks of ``N`` steps is made for: the spec its
    ``agent.json`` records (``meta``), else the registered env's default arm and settings and the tasks of its
    default sampler with that N (the dataset's and the extra tasks' family)."""
    if meta is not None and "spec" in meta:
        return saved_spec(meta, "agent.json")[0]
    return training_spec(env_id, sampler=TaskSampler(env_spec(env_id).passive, N=N))


def _settings(config: PlanLibraryConfig, data: dict) -> dict:
    return {"plan_library": asdict(config), "data": data}


def train_plan_library(
    references: Sequence[OptimalReference],
    config: PlanLibraryConfig,
    out: str | Path,
    *,
    data: dict | None = None,
    progress: bool = False,
) -> tuple[PlanLibraryAgent, dict]:
    """Build the library of ``references`` (a dataset's demonstrations) and save the agent in ``out``
    (module docstring; resumed from ``out/library.partial.npz`` if an earlier build of these settings stopped; an
    ``out`` that holds the agent of these settings is loaded, ``hist["reused"]`` True)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config_hash = settings_hash(_settings(config, data or {}))
    if (out / "agent.json").exists() and read_agent_json(out).get("config_hash") == config_hash:
        hist = json.loads((out / "history.json").read_text())
        return PlanLibraryAgent.load(out), {**hist, "reused": True}  # this agent is already built
    partial = out / "library.partial.npz"
    stamp = out / "partial.json"
    if partial.exists() and (not stamp.exists() or json.loads(stamp.read_text()).get("config_hash") != config_hash):
        partial.unlink()  # another configuration's partial build
    atomic_write_text(stamp, json.dumps({"config_hash": config_hash}))
    bar = None
    if progress and config.extra_tasks:
        bar = tqdm(total=config.extra_tasks, desc="extra tasks", unit="task")
    try:
        library, hist = build_library(
            references,
            config,
            partial=partial,
            progress=None if bar is None else (lambda d, t, n: bar.update(d - bar.n)),
        )
    finally:
        if bar is not None:
            bar.close()
    library.save(out / "library.npz", {})
    meta = {
        "kind": KIND,
        "env_id": config.env_id,
        "passive": library.passive,
        "N": library.N,
        "spec": library_spec(config.env_id, library.N).to_dict(),
        "config": asdict(config),
        "config_hash": config_hash,
        "entries": library.n,
        "samples": library.n,
        "wall_s": hist["build_s"],
    }
    atomic_write_text(out / "history.json", json.dumps(hist, indent=1))
    atomic_write_text(out / "config.json", json.dumps(_settings(config, data or {}), indent=1))
    atomic_write_text(out / "agent.json", json.dumps(meta, indent=1))
    partial.unlink(missing_ok=True)
    stamp.unlink(missing_ok=True)
    return PlanLibraryAgent(library, config, meta), hist


# --------------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------------
@dataclass
class PlanLibraryCommand:
    """``python -m training.learners.plan_library``: build a plan-library agent from a dataset of :mod:`training.datasets`."""

    dataset: str
    """Minari dataset id, e.g. rr/passive-elbow/expert-v1 (the agent acts in its env; --env, if given, must be it)."""
    out: str
    """Output directory of the agent."""
    datasets_path: str | None = None
    """Directory of the dataset (the --out of python -m training.datasets generate; None: Minari's default)."""
    library: PlanLibraryConfig = field(default_factory=PlanLibraryConfig)
    """The library's settings."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.plan_library`` (:class:`PlanLibraryCommand`); bad input or a dataset that is missing or
    for another env: one ``error:`` line, exit status 2, before any solve."""
    cmd = parse(
        PlanLibraryCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.plan_library",
        description=__doc__.split("\n\n")[0],
        aliases={"env_id": ["--env"]},
        defaults={"env_id": None},
    )
    try:
        check_output_dir(cmd.out)
        refs = load_references(cmd.dataset, cmd.datasets_path, env_id=cmd.library.env_id)
        if cmd.library.env_id is None:  # the dataset's env
            cmd.library = replace(cmd.library, env_id=dataset_spec(open_dataset(cmd.dataset, cmd.datasets_path)).env_id)
        data = dataset_identity(cmd.dataset, cmd.datasets_path)
        lock = OutputLock(cmd.out, "training").acquire()
    except ValueError as exc:
        return fail(exc)
    try:
        agent, hist = train_plan_library(refs, cmd.library, cmd.out, data=data, progress=True)
    finally:
        lock.release()
    print(
        json.dumps(
            {
                "out": cmd.out,
                **{k: hist[k] for k in ("entries", "demonstrations_kept", "extra_kept", "resolves", "build_s")},
                "reused": hist.get("reused", False),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
