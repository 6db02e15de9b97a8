"""The tests, one folder per package (tests/rr_env/, tests/expert/, tests/training/)."""
