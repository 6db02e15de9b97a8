"""The core of the expert: the discrete system (38)-(39) of one problem with a fixed horizon, a full initial
state and no torque limit, and its solution by Newton's method (Sections 5-7 of the paper).

| module | job |
|--------|-----|
| :mod:`expert.core.formulation` | the integrand G of eq. (50) / (75) and its derivatives |
| :mod:`expert.core.band` | the band LU with partial pivoting and its solves (compiled): the one band solver of every Newton loop |
| :mod:`expert.core.system` | the residual of eq. (38)-(39) and its Jacobian in band storage (compiled) |
| :mod:`expert.core.nodes` | node values of the extended vector and the trajectories they stand for; warm-start nodes |
| :mod:`expert.core.discretization` | :class:`~expert.core.discretization.Discretization` (the system of one problem) and the solver's :class:`~expert.core.discretization.Workspace` |
| :mod:`expert.core.newton` | damped Newton with affine-covariant step control (the warm path; one compiled loop) |
| :mod:`expert.core.globalization` | Newton globalised for far-away starts: regularisation, filter line search, restoration (one compiled loop) |
| :mod:`expert.core.initial` | the default starts and warm starts |
| :mod:`expert.core.multistart` | :func:`~expert.core.multistart.solve_plain`: warm start or multistart, the replay check |
| :mod:`expert.core.scaling` | canonical units of the arm and the horizon |
| :mod:`expert.core.certificate` | the second-order certificate of a solution |

The compiled kernels are cached by numba in ``__pycache__`` (``cache=True``): the first process compiles them,
later ones load the machine code (``benchmarks/expert_startup.py``).  Numba invalidates a cached function only when
its own file changes, not when a compiled function it calls from another file does (a documented limitation of
numba's cache): after editing :mod:`~expert.core.band`, :mod:`~expert.core.system` or
:mod:`~expert.core.nodes`, delete the caches (``find expert -name '*.nb[ic]' -delete``) before measuring.
"""

from __future__ import annotations

import numpy as np

from expert.core import nodes, system
from expert.core.globalization import regularized_newton_loop
from expert.core.newton import damped_newton_loop

__all__ = ["warm_up"]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels of every solve by calling each once on a tiny system."""
    NX = system.NX
    N = 2
    U = np.zeros((N, NX))
    X0 = np.zeros(NX)
    cf = system.pack(3.5, 0.5, 1.25, 1.0, 0.0, 0.5)
    fixed = np.zeros(NX, dtype=np.int64)
    fixed[:4] = 1
    pos = np.arange(NX, dtype=np.int64)
    pos.setflags(write=False)  # as Workspace passes it (read-only arrays are a distinct numba type)
    R = np.empty((N, NX))
    system.residual(U, X0, cf, fixed, np.zeros(NX), R)
    abT = np.zeros((NX * N, system.LDAB))
    system.assemble(U, X0, cf, fixed, pos, abT)
    solver = system.BAND
    lu = np.zeros_like(abT)
    solver.add_diagonal(lu, abT, np.arange(NX * N, dtype=np.int64), 1.0)
    piv = np.zeros(NX * N, dtype=np.int64)
    solver.lu(lu, piv)
    b = np.ones(NX * N)
    solver.solve(lu, piv, b)
    solver.matvec(abT, b, np.empty(NX * N))
    perm = np.arange(NX * N, dtype=np.int64)
    perm.setflags(write=False)
    damped_newton_loop(U, X0, cf, fixed, np.zeros(NX), pos, perm, 1e-9, 2, 1e-8, 0.5, 0.1, np.zeros(8), np.zeros(8))
    pidx = np.arange(5, dtype=np.int64)
    consts = np.array([1e-5, 1e-5, 1.0, 1.1, 2.3, 1e4, 0.9, 8.0, 0.25, 1e6, 50.0, 1e8, 1e14, 3.0])
    for resume in (0, 1):
        regularized_newton_loop(
            U,
            X0,
            cf,
            fixed,
            np.zeros(NX),
            pos,
            perm,
            pidx,
            np.ones(NX * N),
            1e-9,
            2,
            1e-10,
            1e-8,
            1e-3,
            1e12,
            1e-4,
            consts,
            np.zeros(3),
            np.zeros(3),
            np.zeros(4),
            np.zeros(4),
            np.zeros(8),
            resume,
        )
    X = np.zeros((N + 1, NX))
    nodes.start_unknowns(X, fixed, np.zeros(NX))
    nodes.node_trajectory(U, X0, 0.5)
    nodes.energy(U, X0, 0.5)
    nodes.warm_nodes_kernel(
        np.zeros((N + 1, 4)),
        np.zeros(N),
        np.zeros((N, 4)),
        1.0,
        np.zeros(4),
        np.zeros(4, dtype=np.bool_),
        np.zeros(4),
        0.5,
    )
