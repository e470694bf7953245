"""Fixtures for the safety tests: the real CLI entry point (exit codes included) and a tiny
two-state capture on disk (shared with tests/faults, defined in helpers.safety)."""

from helpers.safety import capture_dir, cli  # noqa: F401 - fixtures
