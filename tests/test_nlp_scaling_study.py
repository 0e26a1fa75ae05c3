"""bench/studies/nlp_scaling.py: the fitted exponent of the NLP's time against N (issue 24's measure)."""

from __future__ import annotations

import pytest

from skycache.bench.studies.nlp_scaling import cpu_seconds, exponent


def test_the_exponent_is_the_least_squares_slope_in_log_log():
    N = [40, 60, 80, 100, 200, 400]
    assert exponent(N, [2.0 * n**1.3 for n in N]) == pytest.approx(1.3, abs=1e-12)
    noisy = [n**1.5 * f for n, f in zip(N, (1.1, 0.9, 1.0, 1.05, 0.95, 1.0), strict=True)]
    assert 1.4 < exponent(N, noisy) < 1.6  # a fit, not the end points
    assert exponent(N, [3.0 * t for t in noisy]) == pytest.approx(exponent(N, noisy))  # units do not matter
    assert exponent([40, 400], [1.0, 10.0**1.49]) == pytest.approx(1.49)


def test_cpu_seconds_counts_this_process_and_grows_with_work():
    before = cpu_seconds()
    sum(i * i for i in range(300_000))
    assert cpu_seconds() > before
