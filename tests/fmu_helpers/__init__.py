"""Helpers of tests/test_fmus.py (run in fresh subprocesses)."""
