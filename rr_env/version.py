"""The version of the project (``rr_env.__version__``, ``training.__version__``, ``--version`` of every command line):
the installed package's, read from its metadata (``pyproject.toml``'s ``version`` is the one place it is written), so
the command lines and the results' provenance always agree."""

from importlib.metadata import PackageNotFoundError, version

__all__ = ["__version__", "DISTRIBUTION"]

DISTRIBUTION = "rr-underactuated"
"""The distribution name (``pip install rr-underactuated``)."""

try:
    __version__ = version(DISTRIBUTION)
except PackageNotFoundError:  # pragma: no cover - the source tree on sys.path without an install
    __version__ = "0+unknown"
