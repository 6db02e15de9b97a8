"""CasADi + IPOPT reference solver of the expert's discrete problem (benchmark extra, never a runtime dependency).

The discrete problem (the implicit-midpoint transcription that the paper's hat-function scheme produces)::

    minimise    J = sum_k dt u_k^2                                    over u_0..u_{N-1}, x_0..x_N
    subject to  (x_{k+1}[0:2] - x_k[0:2]) / dt - xm[2:4] = 0
                B(xm[1]) (x_{k+1}[2:4] - x_k[2:4]) / dt + n(xm) - tau(u_k) = 0,   xm = (x_k + x_{k+1}) / 2
                x_0 = x0,   x_N[i] = xf[i] for every i with xf[i] not None

with ``B`` and ``n`` of eq. (3) (``alpha``, ``beta``, ``delta`` of :class:`rr_env.ArmParams`) and
``tau = (u, 0)`` for ``passive="elbow"``, ``(0, u)`` for ``passive="shoulder"``.  Expressions are SX,
IPOPT uses the exact Hessian.  The NLP is built once per ``(passive, N)`` (cached in a :class:`CasadiSolver`)
with ``(alpha, beta, delta, T)`` as parameters; ``x0`` and the fixed final components enter as variable bounds,
so a solve's wall time never includes graph construction (``construction_time`` reports it separately).

CLI (the paper's four problems from many starts; writes a Markdown summary and the best trajectories)::

    python -m benchmarks.casadi_midpoint --N 64 --md out/casadi_paper.md --npz out/casadi_paper.npz
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

try:  # CasADi is a benchmark extra
    import casadi as ca
except ImportError as exc:  # pragma: no cover
    raise ImportError("benchmarks.casadi_midpoint needs casadi: pip install 'rr-underactuated[bench]'") from exc

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from rr_env import ArmParams
from rr_env.cli import check_output_file
from rr_env.dynamics import check_passive
from rr_env.integrators import rollout

__all__ = [
    "midpoint_constraints",
    "CasadiResult",
    "CasadiSolver",
    "solve_casadi",
    "solve_problem",
    "paper_problems",
    "guess_line",
    "guess_bump",
    "guess_random_u",
]

Target = Sequence["float | None"]


class CasadiResult(NamedTuple):
    """One IPOPT solve of the discrete problem."""

    x: np.ndarray
    """States (N+1, 4)."""
    u: np.ndarray
    """Torques (N,) [N m], constant on each step."""
    cost: float
    """J = sum dt u_k^2."""
    success: bool
    status: str
    """IPOPT's return status (e.g. ``Solve_Succeeded``)."""
    wall_time: float
    """Seconds spent in the solver call (no graph construction)."""
    iterations: int
    construction_time: float
    """Seconds spent building the NLP and the IPOPT instance (0 when it was cached)."""


def _check_state(name: str, v, allow_none: bool) -> list:
    v = list(v)
    if len(v) != 4:
        raise ValueError(f"{name} must have 4 components, got {len(v)}")
    for c in v:
        if c is None:
            if not allow_none:
                raise ValueError(f"{name} may not contain None")
        elif not math.isfinite(float(c)):
            raise ValueError(f"{name} components must be finite, got {v!r}")
    return [None if c is None else float(c) for c in v]


def midpoint_constraints(passive: str, X, U, dt, al, be, de) -> list:
    """The implicit-midpoint dynamics of the arm as CasADi equality constraints (``g = 0``): per interval ``k`` the
    two kinematic rows and the two rows of ``B(q_m) a = tau - n(q_m, w_m)`` at the midpoint of states ``X[:, k]``,
    ``X[:, k + 1]`` (``X`` 4 x (N + 1), torques ``U`` (N,) on the actuated joint, step ``dt``; ``al, be, de`` the
    arm's alpha, beta, delta) -- the expert's transcription."""
    g = []
    for k in range(U.shape[0]):
        xa, xb = X[:, k], X[:, k + 1]
        xm = 0.5 * (xa + xb)
        c, s = ca.cos(xm[1]), ca.sin(xm[1])
        w1, w2 = xm[2], xm[3]
        b11, b12, b22 = al + 2 * be * c, de + be * c, de
        a1 = (xb[2] - xa[2]) / dt
        a2 = (xb[3] - xa[3]) / dt
        n1 = -be * s * (2 * w1 * w2 + w2 * w2)
        n2 = be * s * w1 * w1
        t1, t2 = (U[k], 0) if passive == "elbow" else (0, U[k])
        g += [
            (xb[0] - xa[0]) / dt - w1,
            (xb[1] - xa[1]) / dt - w2,
            b11 * a1 + b12 * a2 + n1 - t1,
            b12 * a1 + b22 * a2 + n2 - t2,
        ]
    return g


@dataclass
class CasadiSolver:
    """NLP of the discrete problem for one ``(passive, N)``, built once and reused."""

    passive: str
    N: int
    tol: float = 1e-10
    max_iter: int = 3000
    construction_time: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        check_passive(self.passive)
        if int(self.N) != self.N or self.N < 2:
            raise ValueError(f"N must be an integer >= 2, got {self.N!r}")
        t0 = time.perf_counter()
        N = int(self.N)
        X = ca.SX.sym("X", 4, N + 1)
        U = ca.SX.sym("U", N)
        P = ca.SX.sym("P", 4)  # alpha, beta, delta, T
        al, be, de, T = P[0], P[1], P[2], P[3]
        dt = T / N
        g = midpoint_constraints(self.passive, X, U, dt, al, be, de)
        J = dt * ca.sumsqr(U)
        w = ca.vertcat(ca.vec(X), U)  # column-major: x_k = w[4k:4k+4]
        nlp = {"x": w, "f": J, "g": ca.vertcat(*g), "p": P}
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": self.tol,
            "ipopt.max_iter": self.max_iter,
            "ipopt.hessian_approximation": "exact",
        }
        self._solver = ca.nlpsol("midpoint", "ipopt", nlp, opts)
        self._ng = 4 * N
        self.construction_time = time.perf_counter() - t0

    def solve(
        self,
        x0: Sequence[float],
        xf: Target,
        T: float = 1.0,
        params: ArmParams = ArmParams(),
        x_guess: np.ndarray | None = None,
        u_guess: np.ndarray | None = None,
        max_torque: float | None = None,
        xf_tol: Sequence[float] | None = None,
    ) -> CasadiResult:
        """Solve from the guess (default: straight-line states, zero torque); ``max_torque``: the box
        ``|u_k| <= max_torque`` on every step (the expert's torque limit as IPOPT bounds); ``xf_tol``: each fixed
        final component within ``xf_i +- xf_tol_i`` instead of exactly (the expert's ``Problem.tolerance``).
        IPOPT relaxes every bound by its ``bound_relax_factor`` (1e-8): a box optimum can sit that far outside."""
        N = int(self.N)
        x0 = _check_state("x0", x0, allow_none=True)  # None: a free initial component (final-value problem)
        xf = _check_state("xf", xf, allow_none=True)
        if not (T > 0 and math.isfinite(T)):
            raise ValueError(f"T must be positive and finite, got {T!r}")
        if x_guess is None:
            x_guess = guess_line(
                [v if v is not None else (w if w is not None else 0.0) for v, w in zip(x0, xf)], xf, N, T
            )
        x_guess = np.asarray(x_guess, dtype=float)
        if x_guess.shape != (N + 1, 4):
            raise ValueError(f"x_guess must have shape ({N + 1}, 4), got {x_guess.shape}")
        u_guess = np.zeros(N) if u_guess is None else np.asarray(u_guess, dtype=float)
        if u_guess.shape != (N,):
            raise ValueError(f"u_guess must have shape ({N},), got {u_guess.shape}")
        lbx = np.full(5 * N + 4, -np.inf)
        ubx = np.full(5 * N + 4, np.inf)
        for i, v in enumerate(x0):
            if v is not None:
                lbx[i] = ubx[i] = v
        if max_torque is not None:
            if not (max_torque > 0 and math.isfinite(max_torque)):
                raise ValueError(f"max_torque must be positive and finite, got {max_torque!r}")
            lbx[4 * (N + 1) :], ubx[4 * (N + 1) :] = -float(max_torque), float(max_torque)
        if xf_tol is not None:
            xf_tol = [float(v) for v in xf_tol]
            if len(xf_tol) != 4 or not all(v > 0 and math.isfinite(v) for v in xf_tol):
                raise ValueError(f"xf_tol must be 4 positive finite numbers, got {xf_tol!r}")
        for i, v in enumerate(xf):
            if v is not None:
                lbx[4 * N + i] = ubx[4 * N + i] = v
                if xf_tol is not None:
                    lbx[4 * N + i], ubx[4 * N + i] = v - xf_tol[i], v + xf_tol[i]
        xg = x_guess.copy()
        for i, v in enumerate(x0):
            if v is not None:
                xg[0, i] = v
        for i, v in enumerate(xf):
            if v is not None:
                xg[N, i] = np.clip(xg[N, i], lbx[4 * N + i], ubx[4 * N + i])
        if max_torque is not None:
            u_guess = np.clip(u_guess, -max_torque, max_torque)
        w0 = np.concatenate([xg.reshape(-1), u_guess])
        p = [params.alpha, params.beta, params.delta, float(T)]
        t0 = time.perf_counter()
        sol = self._solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        wall = time.perf_counter() - t0
        st = self._solver.stats()
        w = np.asarray(sol["x"]).reshape(-1)
        x = w[: 4 * (N + 1)].reshape(N + 1, 4)
        u = w[4 * (N + 1) :]
        ctime, self.construction_time = self.construction_time, 0.0
        return CasadiResult(
            x=x,
            u=u,
            cost=float(sol["f"]),
            success=bool(st["success"]),
            status=str(st["return_status"]),
            wall_time=wall,
            iterations=int(st.get("iter_count", -1)),
            construction_time=ctime,
        )


_CACHE: dict[tuple[str, int], CasadiSolver] = {}


def solve_casadi(
    passive: str,
    x0: Sequence[float],
    xf: Target,
    T: float,
    N: int,
    params: ArmParams = ArmParams(),
    x_guess: np.ndarray | None = None,
    u_guess: np.ndarray | None = None,
    max_torque: float | None = None,
    xf_tol: Sequence[float] | None = None,
) -> CasadiResult:
    """Solve the discrete problem with IPOPT; the NLP for ``(passive, N)`` is built on first use and cached."""
    key = (check_passive(passive), int(N))
    if key not in _CACHE:
        _CACHE[key] = CasadiSolver(passive, int(N))
    return _CACHE[key].solve(x0, xf, T, params, x_guess, u_guess, max_torque, xf_tol)


def solve_problem(problem, x_guess: np.ndarray | None = None, u_guess: np.ndarray | None = None) -> CasadiResult:
    """Solve an :class:`expert.Problem` (duck-typed: passive, x0, xf, T, N, params, optional solver_fixed).

    Target components the conservation laws imply (``solver_fixed`` False although fixed) are left free, as the
    expert does; imposing them too would make the discrete constraints redundant (degenerate).  With a
    ``tolerance`` every fixed component is boxed, the implied ones too (an inequality is not redundant).
    """
    tol = getattr(problem, "tolerance", None)
    fixed = (
        tuple(v is not None for v in problem.xf)
        if tol is not None
        else getattr(problem, "solver_fixed", tuple(v is not None for v in problem.xf))
    )
    xf = [v if f else None for v, f in zip(problem.xf, fixed)]
    return solve_casadi(
        problem.passive,
        problem.x0,
        xf,
        problem.T,
        problem.N,
        problem.params,
        x_guess,
        u_guess,
        getattr(problem, "max_torque", None),
        tol,
    )


# -------------------------------------------------------------------------------------------------------------
# Initial guesses
# -------------------------------------------------------------------------------------------------------------
def _with_velocities(q: np.ndarray, T: float) -> np.ndarray:
    N = q.shape[0] - 1
    t = np.linspace(0.0, T, N + 1)
    dq = np.gradient(q, t, axis=0)
    return np.concatenate([q, dq], axis=1)


def guess_line(x0: Sequence[float], xf: Target, N: int, T: float = 1.0) -> np.ndarray:
    """Straight-line states from x0 to xf (free final components: held at their initial value / drifting at x0's velocity)."""
    x0 = np.asarray(x0, dtype=float)
    end = np.array([x0[i] if v is None else v for i, v in enumerate(xf)], dtype=float)
    if xf[0] is None:
        end[0] = x0[0] + T * x0[2]
    if xf[1] is None:
        end[1] = x0[1] + T * x0[3]
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    return (1 - s) * x0[None, :] + s * end[None, :]


def guess_bump(x0: Sequence[float], xf: Target, N: int, T: float = 1.0, a1: float = 0.0, a2: float = 0.0) -> np.ndarray:
    """Straight-line positions plus ``a_i sin(pi t / T)`` on theta_i; velocities by differencing."""
    xl = guess_line(x0, xf, N, T)
    s = np.linspace(0.0, 1.0, N + 1)
    q = xl[:, :2] + np.sin(np.pi * s)[:, None] * np.array([a1, a2])[None, :]
    x = _with_velocities(q, T)
    x[0, 2:] = np.asarray(x0, dtype=float)[2:]
    return x


def guess_random_u(
    passive: str,
    x0: Sequence[float],
    N: int,
    T: float,
    rng: np.random.Generator,
    scale: float,
    params: ArmParams = ArmParams(),
) -> tuple[np.ndarray, np.ndarray]:
    """A random smooth torque (a few sine modes) and its midpoint rollout (feasible dynamics, target missed)."""
    t = (np.arange(N) + 0.5) / N
    u = np.zeros(N)
    for m in range(1, 5):
        u += rng.normal() * scale / m * np.sin(m * np.pi * t + rng.uniform(0, 2 * np.pi))
    try:
        x = rollout(params, passive, np.asarray(x0, float), u, T / N, method="midpoint")
    except Exception:  # a wild rollout: fall back to the line
        x = None
    return x, u


def paper_problems() -> dict[int, tuple[str, tuple, tuple]]:
    """The paper's four problems (T = 1): passive joint, x0, xf (None = free)."""
    h = math.pi / 2
    return {
        1: ("elbow", (0.0, -h, 0.0, 0.0), (h, -h, 0.0, 0.0)),
        2: ("elbow", (0.0, -h, 0.0, 0.0), (h, -h, None, 0.0)),
        3: ("shoulder", (0.0, 0.0, 0.0, 0.0), (None, math.pi, None, 0.0)),
        4: ("shoulder", (0.0, 0.0, 5.0, 0.0), (None, math.pi, None, 0.0)),
    }


# -------------------------------------------------------------------------------------------------------------
# Multi-start study of the paper's problems
# -------------------------------------------------------------------------------------------------------------
def _starts(passive, x0, xf, N, T, rng, n_random):
    yield "line", guess_line(x0, xf, N, T), None
    for a2 in (-2 * math.pi, -math.pi, math.pi, 2 * math.pi, -3 * math.pi, 3 * math.pi, -4 * math.pi, 4 * math.pi):
        yield f"bump th2 {a2 / math.pi:+.0f}pi", guess_bump(x0, xf, N, T, 0.0, a2), None
    for a1 in (-math.pi, math.pi):
        for a2 in (-2 * math.pi, 2 * math.pi):
            yield f"bump th1 {a1 / math.pi:+.0f}pi th2 {a2 / math.pi:+.0f}pi", guess_bump(x0, xf, N, T, a1, a2), None
    for i in range(n_random):
        scale = float(rng.choice([20.0, 60.0, 150.0]))
        xr, u = guess_random_u(passive, x0, N, T, rng, scale)
        if xr is None or not np.all(np.isfinite(xr)):
            xr = guess_line(x0, xf, N, T)
        yield f"random u #{i} (scale {scale:.0f}) + rollout", xr, u
        yield f"random u #{i} (scale {scale:.0f}) + line", guess_line(x0, xf, N, T), u


def study(N: int = 64, n_random: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = {}
    for k, (passive, x0, xf) in paper_problems().items():
        runs = []
        for name, xg, ug in _starts(passive, x0, xf, N, 1.0, rng, n_random):
            r = solve_casadi(passive, x0, xf, 1.0, N, x_guess=xg, u_guess=ug)
            runs.append((name, r))
        out[k] = runs
    return out


def _distinct(values: list[float], rel: float = 1e-6) -> list[tuple[float, int]]:
    vals = sorted(values)
    groups: list[list[float]] = []
    for v in vals:
        if groups and abs(v - groups[-1][0]) <= rel * max(1.0, abs(v)):
            groups[-1].append(v)
        else:
            groups.append([v])
    return [(g[0], len(g)) for g in groups]


@dataclass(frozen=True)
class CasadiMidpointCommand(Command):
    """The paper's four problems solved by CasADi + IPOPT from many starts."""

    N: int = 64
    """Control steps of every problem."""
    random: int = 12
    """Random-torque starts per problem (each used twice)."""
    seed: int = 0
    """Seed of the random starts."""
    md: str | None = None
    """Write the Markdown summary here (without a provenance header)."""
    npz: str | None = None
    """Write the best trajectories here (x1, u1, ..., x4, u4)."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)
        at_least("--random", self.random, 0)
        at_least("--seed", self.seed, 0)

    def check(self) -> None:
        super().check()
        for flag, path in (("--md", self.md), ("--npz", self.npz)):
            if path is not None:
                check_output_file(path, flag)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(CasadiMidpointCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        paper = {
            1: "J = 34518.5",
            2: "J = 5647.2",
            3: "theta1(T) = -1.10248",
            4: "theta1(T) = 6.17172, dtheta1(T) = 9.00163",
        }
        res = study(a.N, a.random, a.seed)
        lines = [
            f"# CasADi + IPOPT on the paper's problems (implicit-midpoint transcription, N = {a.N}, T = 1)",
            "",
            f"Command: `python -m benchmarks.casadi_midpoint --N {a.N} --random {a.random} --seed {a.seed}`",
            "",
            "| problem | paper | starts (converged) | lowest J | theta1(T) | dtheta1(T) | max abs u | median solve s | distinct local optima J (count) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        details = []
        arrays = {}
        for k, runs in res.items():
            ok = [(n, r) for n, r in runs if r.success]
            if not ok:
                lines.append(f"| {k} | {paper[k]} | {len(runs)} (0) | - | - | - | - | - | - |")
                continue
            name, best = min(ok, key=lambda nr: nr[1].cost)
            arrays[f"x{k}"], arrays[f"u{k}"] = best.x, best.u
            dist = _distinct([r.cost for _, r in ok])
            med = float(np.median([r.wall_time for _, r in runs]))
            lines.append(
                f"| {k} | {paper[k]} | {len(runs)} ({len(ok)}) | {best.cost:.6f} | {best.x[-1, 0]:.6f} | {best.x[-1, 2]:.6f} | "
                f"{np.max(np.abs(best.u)):.3f} | {med:.3f} | " + ", ".join(f"{v:.4f} ({c})" for v, c in dist) + " |"
            )
            details.append(
                f"\n## Problem {k} — every start\n\n| start | status | J | theta1(T) | dtheta1(T) | iters | s |\n|---|---|---|---|---|---|---|"
            )
            for n, r in runs:
                details.append(
                    f"| {n} | {r.status} | {r.cost:.6f} | {r.x[-1, 0]:.6f} | {r.x[-1, 2]:.6f} | {r.iterations} | {r.wall_time:.3f} |"
                )
            details.append(f"\nBest start: {name}.")
        text = "\n".join(lines + details) + "\n"
        if a.md:
            with open(a.md, "w") as f:
                f.write(text)
        if a.npz:
            np.savez(a.npz, **arrays)
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
