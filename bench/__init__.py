"""Benchmarks by job: ``harness`` (run sweeps into a results file), ``report`` (render it), ``studies``
(one-off measurement scripts) and ``suites`` (pytest-benchmark); ``sweeps`` holds the shipped sweep files."""
