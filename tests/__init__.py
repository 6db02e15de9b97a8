"""The tests, one folder per package (tests/rr_env/, tests/expert/; the training tests at the top level for now)."""
