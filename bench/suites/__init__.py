"""The pytest-benchmark suites (``pytest bench --benchmark-only``): kernels, GA, BCD, DRL, bound, solves, harness."""
