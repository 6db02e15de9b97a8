"""The version of the project's packages (``training.__version__``, ``--version`` of every training CLI)."""

__version__ = "0.2.0"
