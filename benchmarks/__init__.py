"""Benchmarks: `python -m benchmarks` runs them all on this machine and prints the figures."""
