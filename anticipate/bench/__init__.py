"""Benchmarks behind `anticipate bench`: one module per experiment (nav, carry, perception, perf)."""
