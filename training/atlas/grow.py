"""Growing one branch of optima over a grid by continuation: the atlas's unit of work.

A *branch* is one smooth local optimum ``u*(p)`` of the canonical literal problem of a family
(:mod:`training.atlas.family`) at one winding, followed from a seed optimum over the nodes of a
:class:`~training.atlas.family.Grid`.  :func:`grow_branch` is a breadth-first flood: from every node reached it
continues to the neighbouring nodes along each axis, and a neighbour joins the branch when

* the continuation converges along the whole edge: warm re-solves (``expert.resolve``, no multistart fallback,
  so a re-solve stays on the local optimum it starts from or fails), each started from the first-order
  prediction (the node's sensitivities for the first step, the secant of the last two after), in ``substeps``
  equal steps;
* no step *jumps*: the re-solved controls differ from the prediction by at most ``jump_ratio`` times the
  predicted change (on a smooth branch the second-order remainder is a fraction of the first-order change that
  shrinks with the step; a re-solve that lands on another branch misses the prediction by many times it, and so
  does one that passes a fold, where the branch's derivative grows without bound);
* its sensitivities exist (central differences of warm re-solves at ``fd_step``, which fail at a fold);
* it is *smooth* with every neighbour already in the branch: the trapezoidal rule of the two nodes' sensitivities
  predicts the change of the controls between them (an error of third order in the step on a smooth branch), or,
  where that is inconclusive (``seam_ratio``), the continuation along the edge from the neighbour arrives at the
  same optimum.  Where a branch folds over itself, a node reached around the fold from the other side would sit
  on another sheet of the same family; this keeps every branch one smooth sheet, every edge inside it a
  continuation;
* its energy is at most ``1 + prune`` times the *envelope* there (the lowest energy known at the node: the energy
  of other branches or of a library of solved tasks), so that a branch is not grown far into where it is dear.

Where a neighbour is refused, the edge and the reason (:data:`REFUSALS`) are recorded: the branch's boundary.
The reasons are ``"fold"`` (a re-solve along the edge, or of the sensitivities, failed), ``"jump"`` (a step missed
its prediction), ``"seam"`` (not smooth with a neighbour already in the branch) and ``"pruned"`` (too dear).  A
node's data are its optimum's controls ``U`` (N,), energy ``J``, states ``X`` from step ``k0`` on, the
sensitivities ``dU/dp`` and ``dX/dp``, and the passive link's swing class (:func:`training.atlas.family.swing_class`);
the TVLQR gains along the optimum from ``k0`` on (:func:`tail_gains`) are computed for the nodes the atlas keeps.

Everything here is deterministic: the same seed, grid and settings give the same branch, bit for bit, in any
process (the process pool and Ray give the same atlas).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

import expert
from expert import Problem
from expert.solution import Solution, SolverOptions, guess_from_controls
from rr_env.integrators import IntegrationFailed, midpoint_jacobians
from rr_env.params import ArmParams
from training.atlas.family import Grid, TaskFamily, family_of, swing_class
from training.common.tvlqr import TVLQRWeights, tvlqr_gains

__all__ = [
    "GrowSettings",
    "NodeData",
    "BranchGrowth",
    "BranchSeed",
    "grow_branch",
    "solve_node",
    "continue_to",
    "warm_guess",
    "node_arrays",
    "tail_gains",
    "edge_error",
    "REFUSALS",
    "SAME",
]

_RESOLVE = SolverOptions(fallback=False, max_iter=20)
"""A re-solve stays on the local optimum it starts from, or fails (no multistart that could land elsewhere); a step
from a good prediction converges in a few Newton iterations, so one that needs more than 20 fails fast."""
_TOLERANCES = np.full(4, 1e-2)
"""The env's success tolerances [rad, rad/s]: the scale of the gains' terminal weight (as the plan library's)."""

REFUSALS = ("fold", "jump", "seam", "pruned")
"""Why a neighbouring node did not join a branch (module docstring)."""
SAME = 1e-6
"""Two converged optima are the same when their controls agree to this (relative)."""


@dataclass(frozen=True)
class GrowSettings:
    """How branches are grown (module docstring)."""

    N: int = 64
    """Control steps of the canonical problem (the env's)."""
    k0: int = 48
    """First step whose state and gains a node stores (the feedback's first step)."""
    fd_step: float = 1e-3
    """Step of the central differences of the sensitivities [rad, or rad per canonical second]."""
    substeps: int = 8
    """Warm re-solves along one grid edge."""
    jump_ratio: float = 1.0
    """A step whose re-solve misses its first-order prediction by more than this times the predicted change is a
    jump (off the branch)."""
    seam_ratio: tuple[float, float] = (0.1, 3.0)
    """An edge to a node already in the branch whose trapezoidal-rule error (relative to the change along it) is
    below the first number is smooth, above the second a seam; in between it is decided by continuing along it
    (a seam if the continuation does not arrive at the same optimum)."""
    prune: float = 1.0
    """A node joins only where its energy is at most ``1 + prune`` times the envelope."""
    max_nodes: int = 10**7
    """Stop a flood after this many nodes."""
    params: ArmParams = field(default_factory=ArmParams)
    """The arm."""

    def __post_init__(self) -> None:
        if not 2 <= int(self.N):
            raise ValueError(f"GrowSettings.N must be >= 2, got {self.N}")
        if not 0 <= int(self.k0) <= int(self.N):
            raise ValueError(f"GrowSettings.k0 must lie in [0, N], got {self.k0}")
        if not 0.0 < float(self.fd_step) <= 0.05:
            raise ValueError(f"GrowSettings.fd_step must lie in (0, 0.05], got {self.fd_step}")
        if int(self.substeps) < 1:
            raise ValueError(f"GrowSettings.substeps must be >= 1, got {self.substeps}")
        if not float(self.jump_ratio) > 0.0:
            raise ValueError(f"GrowSettings.jump_ratio must be > 0, got {self.jump_ratio}")
        lo, hi = (float(v) for v in self.seam_ratio)
        if not 0.0 < lo <= hi:
            raise ValueError(f"GrowSettings.seam_ratio must be two numbers 0 < lo <= hi, got {self.seam_ratio}")
        if not float(self.prune) >= 0.0:
            raise ValueError(f"GrowSettings.prune must be >= 0, got {self.prune}")


@dataclass
class NodeData:
    """One optimum with its sensitivities (canonical frame; module docstring)."""

    p: np.ndarray
    solution: Solution
    gU: np.ndarray
    """(N, m) dU/dp."""
    gX: np.ndarray
    """(N + 1, 4, m) dX/dp."""
    gL: np.ndarray
    """(N, 4, m) d lambda / dp (the multipliers' sensitivities: warm starts only, not stored)."""

    @property
    def J(self) -> float:
        return float(self.solution.cost)


def warm_guess(problem: Problem, x: np.ndarray, u: np.ndarray, lam: np.ndarray) -> Solution:
    """A warm start of ``problem`` from states ``x``, controls ``u`` and multipliers ``lam`` alone."""
    N = problem.N
    return Solution(
        problem=problem,
        t=problem.t,
        x=np.asarray(x, dtype=np.float64),
        u=np.asarray(u, dtype=np.float64),
        cost=float(np.sum(u * u) * problem.h),
        success=True,
        status=0,
        message="",
        iterations=0,
        residual_norm=math.nan,
        residual_history=(),
        multipliers=np.zeros((N + 1, 4)),
        lam=np.asarray(lam, dtype=np.float64),
        implied=(),
        implied_error=(),
        how="atlas prediction",
    )


def _resolve(fam: TaskFamily, s: GrowSettings, p: np.ndarray, guess: Solution) -> Solution | None:
    try:
        sol = expert.resolve(fam.problem(p, s.N, s.params), guess, _RESOLVE)
    except (ValueError, ArithmeticError):
        return None
    return sol if sol.success and np.all(np.isfinite(sol.u)) else None


def _sensitivities(fam: TaskFamily, s: GrowSettings, p: np.ndarray, sol: Solution) -> NodeData | None:
    m, h = fam.dim, float(s.fd_step)
    gU, gX, gL = np.empty((s.N, m)), np.empty((s.N + 1, 4, m)), np.empty((s.N, 4, m))
    for j in range(m):
        e = np.zeros(m)
        e[j] = h
        plus, minus = _resolve(fam, s, p + e, sol), _resolve(fam, s, p - e, sol)
        if plus is None or minus is None:
            return None
        gU[:, j] = (plus.u - minus.u) / (2 * h)
        gX[..., j] = (plus.x - minus.x) / (2 * h)
        gL[..., j] = (plus.lam - minus.lam) / (2 * h)
    return NodeData(np.asarray(p, dtype=np.float64), sol, gU, gX, gL)


def solve_node(fam: TaskFamily, s: GrowSettings, p: np.ndarray, guess: Solution) -> NodeData | None:
    """The optimum at ``p`` warm from ``guess`` with its sensitivities (None if a re-solve fails)."""
    sol = _resolve(fam, s, p, guess)
    return None if sol is None else _sensitivities(fam, s, p, sol)


def _walk(fam: TaskFamily, s: GrowSettings, start: NodeData, p: np.ndarray, n: int) -> tuple[Solution | None, str]:
    """``start``'s optimum continued to ``p`` in ``n`` equal predicted warm re-solves (module docstring)."""
    p0 = start.p
    delta = (np.asarray(p, dtype=np.float64) - p0) / n
    cur = start.solution
    u_prev = x_prev = l_prev = None
    for i in range(1, n + 1):
        if u_prev is None:  # first-order prediction from the start's sensitivities
            du, dx, dl = start.gU @ delta, start.gX @ delta, start.gL @ delta
        else:  # the secant of the last two substeps
            du, dx, dl = cur.u - u_prev, cur.x - x_prev, cur.lam - l_prev
        q = p0 + i * delta
        problem = fam.problem(q, s.N, s.params)
        guess = warm_guess(problem, cur.x + dx, cur.u + du, cur.lam + dl)
        sol = _resolve(fam, s, q, guess)
        if sol is None:
            return None, "fold"
        miss = float(np.linalg.norm(sol.u - (cur.u + du)))
        if miss > s.jump_ratio * max(float(np.linalg.norm(du)), 1e-9 * float(np.linalg.norm(cur.u))):
            return None, "jump"
        u_prev, x_prev, l_prev, cur = cur.u, cur.x, cur.lam, sol
    return cur, ""


def continue_to(
    fam: TaskFamily,
    s: GrowSettings,
    start: NodeData,
    p: np.ndarray,
    substeps: int | None = None,
    sensitivities: bool = True,
) -> tuple[NodeData | Solution | None, str]:
    """Continue ``start``'s optimum to ``p`` in ``substeps`` (default ``GrowSettings.substeps``) equal predicted
    warm re-solves (module docstring): ``(node, "")`` or ``(None, reason)`` with ``reason`` ``"fold"`` or ``"jump"``;
    without ``sensitivities`` the optimum at ``p`` alone (a Solution).  (Fewer, longer steps first and more only
    where they fail was measured slower: a step that fails costs many Newton iterations.)"""
    cur, why = _walk(fam, s, start, p, s.substeps if substeps is None else max(1, int(substeps)))
    if cur is None:
        return None, why
    if not sensitivities:
        return cur, ""
    node = _sensitivities(fam, s, np.asarray(p, dtype=np.float64), cur)
    return (node, "") if node is not None else (None, "fold")


def edge_error(
    pa: np.ndarray, Ua: np.ndarray, gUa: np.ndarray, pb: np.ndarray, Ub: np.ndarray, gUb: np.ndarray
) -> float:
    """The trapezoidal rule's miss of the change of the controls between two nodes, relative to the change:
    ``|U_b - U_a - (gU_a + gU_b) / 2 (p_b - p_a)| / |(gU_a + gU_b) / 2 (p_b - p_a)|`` (small on a smooth branch)."""
    d = np.asarray(pb, dtype=np.float64) - np.asarray(pa, dtype=np.float64)
    change = 0.5 * (np.asarray(gUa) + np.asarray(gUb)) @ d
    miss = np.asarray(Ub) - np.asarray(Ua) - change
    return float(np.linalg.norm(miss) / max(np.linalg.norm(change), 1e-12 * np.linalg.norm(Ua)))


def node_arrays(fam: TaskFamily, s: GrowSettings, node: NodeData) -> dict:
    """What the atlas stores of a node (module docstring): ``p``, ``J``, the controls ``U`` (float64), their
    sensitivities ``gU``, the states ``X`` and ``gX`` from step ``k0`` on (float32), the swing class."""
    sol = node.solution
    return {
        "p": node.p,
        "J": node.J,
        "U": np.asarray(sol.u, dtype=np.float64),
        "gU": node.gU.astype(np.float32),
        "X": np.asarray(sol.x[s.k0 :], dtype=np.float64),
        "gX": node.gX[s.k0 :].astype(np.float32),
        "swing": swing_class(sol.x, fam.passive),
    }


def tail_gains(fam: TaskFamily, s: GrowSettings, p: np.ndarray, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """TVLQR gains ``(N - k0, 4)`` from step ``k0`` on along an optimum of parameters ``p`` (its states ``X`` from
    ``k0`` on, its controls ``U``), on the env's midpoint map (the closed-loop expert's weights, the terminal weight
    on the components the solver imposes): the Riccati recursion from ``N`` back to ``k0`` needs only the tail."""
    problem = fam.problem(p, s.N, s.params)
    w = TVLQRWeights()
    dt = 1.0 / s.N
    Ak, Bk = midpoint_jacobians(
        s.params, fam.passive, np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64)[s.k0 :], dt
    )
    imposed = np.array(problem.solver_fixed, dtype=bool)
    Qf = np.diag(np.where(imposed, w.terminal_weight / _TOLERANCES**2, 0.0))
    return tvlqr_gains(Ak, Bk, dt, Qf, w)


@dataclass(frozen=True)
class BranchSeed:
    """Where a branch starts: a winding, a key of the half box, and the canonical controls of an optimum there
    (or near it: they are re-solved at the key, then continued to the nearest node)."""

    passive: str
    winding: tuple[int, int]
    key: np.ndarray
    u: np.ndarray
    label: str = ""
    """Where the seed comes from (e.g. ``"library entry 123"``)."""


@dataclass
class BranchGrowth:
    """A grown branch: its nodes (flat grid indices, in the order reached) with their data, and its boundary."""

    seed: BranchSeed
    nodes: list[int] = field(default_factory=list)
    data: list[dict] = field(default_factory=list)
    boundary: list[tuple[int, int, str]] = field(default_factory=list)
    """``(node, neighbour, reason)`` of every refused edge (:data:`REFUSALS`)."""
    resolves: int = 0
    failed: str = ""
    """Why the seed itself gave no branch ("" when it did)."""


def _seam(fam: TaskFamily, s: GrowSettings, a: NodeData, b: NodeData) -> bool:
    """Whether the edge between two nodes of a branch is a seam (``GrowSettings.seam_ratio``)."""
    e = edge_error(a.p, a.solution.u, a.gU, b.p, b.solution.u, b.gU)
    lo, hi = s.seam_ratio
    if e <= lo:
        return False
    if e > hi:
        return True
    there, _ = continue_to(fam, s, a, b.p, sensitivities=False)
    if there is None:
        return True
    u = np.asarray(b.solution.u)
    return float(np.linalg.norm(there.u - u)) > SAME * float(np.linalg.norm(u))


def _seed_node(
    fam: TaskFamily, s: GrowSettings, grid: Grid, seed: BranchSeed
) -> tuple[tuple[int, ...], NodeData] | str:
    off = fam.offset(seed.winding)
    p_seed = np.asarray(seed.key, dtype=np.float64) + off
    try:
        guess = guess_from_controls(fam.problem(p_seed, s.N, s.params), seed.u)
    except (ValueError, ArithmeticError, IntegrationFailed):
        return "the seed's controls do not replay"
    start = solve_node(fam, s, p_seed, guess)
    if start is None:
        return "the seed does not converge"
    index = grid.nearest(seed.key)
    dist = float(np.max(np.abs(grid.key(index) - seed.key) / grid.spacing))
    node, why = continue_to(fam, s, start, grid.key(index) + off, max(1, int(math.ceil(dist * s.substeps))))
    if node is None:
        return f"continuing the seed to its nearest node: {why}"
    return index, node


def grow_branch(
    seed: BranchSeed,
    grid: Grid,
    settings: GrowSettings,
    envelope: np.ndarray | None = None,
    blocked: np.ndarray | None = None,
) -> BranchGrowth:
    """The branch of ``seed`` over ``grid`` (module docstring).  ``envelope``: the lowest known energy per node
    (flat, canonical J; ``inf`` where none), ``blocked``: nodes the flood must not enter (flat booleans)."""
    fam = family_of(seed.passive)
    s = settings
    out = BranchGrowth(seed)
    first = _seed_node(fam, s, grid, seed)
    if isinstance(first, str):
        out.failed = first
        return out
    off = fam.offset(seed.winding)
    index, node = first
    start = grid.flat(index)
    solved: dict[int, NodeData] = {start: node}
    out.nodes.append(start)
    out.data.append(node_arrays(fam, s, node))
    queue = deque([index])
    tried: set[tuple[int, int]] = set()
    while queue and len(out.nodes) < s.max_nodes:
        i = queue.popleft()
        fi = grid.flat(i)
        for j in grid.neighbours(i):
            fj = grid.flat(j)
            if fj in solved or (blocked is not None and blocked[fj]) or (fi, fj) in tried:
                continue
            tried.add((fi, fj))
            nxt, why = continue_to(fam, s, solved[fi], grid.key(j) + off)
            if nxt is not None and any(
                _seam(fam, s, solved[fk], nxt)
                for fk in (grid.flat(k) for k in grid.neighbours(j))
                if fk in solved and fk != fi
            ):
                nxt, why = None, "seam"
            if nxt is not None and envelope is not None and nxt.J > (1.0 + s.prune) * envelope[fj]:
                nxt, why = None, "pruned"
            if nxt is None:
                out.boundary.append((fi, fj, why))
                continue
            solved[fj] = nxt
            out.nodes.append(fj)
            out.data.append(node_arrays(fam, s, nxt))
            queue.append(j)
    return out
