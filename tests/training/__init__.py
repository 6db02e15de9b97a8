"""The training tests, mirroring the package (tests/training/test_<behaviour>.py)."""
