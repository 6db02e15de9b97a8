"""The project's measurements: every module of this package is a command, run from the repository's root.

    python -m benchmarks.integrator_accuracy --markdown results/integrator_accuracy.md
    python -m benchmarks.<name> --help

Each command's arguments are a config dataclass (:class:`benchmarks.common.Command`, parsed by
:mod:`rr_env.cli`): its field docstrings are the help, a bad value is one ``error: ...`` line and exit status 2
before any work starts, and ``--markdown PATH`` also writes what is printed to ``results/`` under a provenance
header (:mod:`benchmarks.report`).  Work over many tasks runs on the project's process pool
(:func:`benchmarks.common.map_tasks`, over :func:`training.common.parallel.run_tasks`).  ``make bench`` runs them all.

The package is not installed with ``rr-underactuated`` (it needs a checkout); the helper modules are
:mod:`benchmarks.common` (the command line and the pool), :mod:`benchmarks.report` (the results files),
:mod:`benchmarks.casadi_midpoint` (the CasADi + IPOPT reference, also a command) and
:mod:`benchmarks.limits_check` (the env replay of torque-limited solutions).
"""
