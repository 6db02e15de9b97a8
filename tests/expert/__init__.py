"""Tests of the expert (mirrors expert/); *_reference.py are the test-only reference formulas."""
