"""Tests of rr_env (mirrors rr_env/); integrators_reference.py holds the test-only reference formulas."""
