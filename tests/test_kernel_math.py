"""Warp's float32 ``log2`` and ``pow`` without libm (``kernels/warp_math.py``): within a few ulp of the
correctly rounded value over the arguments the device model gives them, exact where the reduction leaves
nothing to approximate, NaN outside their domain."""

import numpy as np
import pytest

wp = pytest.importorskip("warp")

from skycache.kernels import warp_math as wm

LOG2_ULP = 5.0
"""Measured: 3.8 ulp at most, near x = 1 where log2 x is small (the rounding of ``m + 1`` and of the division)."""
POW_ULP = 4.0
"""Measured: 2.7 ulp at most for the exponents below."""


@wp.kernel
def apply(x: wp.array(dtype=float), y: float, p: wp.array(dtype=float), lg: wp.array(dtype=float)):
    i = wp.tid()
    p[i] = wm.pow(x[i], y)
    lg[i] = wm.log2(x[i])


def run(x: np.ndarray, y: float, device: str) -> tuple[np.ndarray, np.ndarray]:
    xs = wp.array(np.asarray(x, dtype=np.float32), dtype=float, device=device)
    p = wp.zeros(len(x), dtype=float, device=device)
    lg = wp.zeros(len(x), dtype=float, device=device)
    wp.launch(apply, dim=len(x), inputs=[xs, float(y), p, lg], device=device)
    return p.numpy().astype(np.float64), lg.numpy().astype(np.float64)


def ulps(value: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """|value - exact| in units of the float32 spacing at ``exact``."""
    return np.abs(value - exact) / np.spacing(np.abs(exact).astype(np.float32)).astype(np.float64)


def arguments() -> np.ndarray:
    """Squared distances (1e-2 .. 1e9 m^2), mantissas across [1/2, 2) and ``1 + SNR`` just above 1."""
    rng = np.random.default_rng(7)
    x = np.concatenate(
        [10 ** rng.uniform(-2, 9, 100_000), rng.uniform(0.5, 2, 50_000), 1 + 10 ** rng.uniform(-7, 0, 50_000)]
    )
    return x.astype(np.float32)


@pytest.mark.parametrize("y", [-1.1, -1.0, -1.5, -2.0, 0.5])
def test_pow_and_log2_are_within_a_few_ulp_of_the_float64_values(y, device):
    x = arguments()
    p, lg = run(x, y, device)
    X = x.astype(np.float64)
    assert ulps(p, X ** np.float64(np.float32(y))).max() <= POW_ULP
    nonzero = X != 1.0
    assert ulps(lg[nonzero], np.log2(X[nonzero])).max() <= LOG2_ULP


def test_powers_of_two_are_exact_and_arguments_outside_the_domain_give_nan(device):
    x = np.array([2.0**k for k in range(-120, 121, 7)])
    p, lg = run(x, 0.5, device)
    np.testing.assert_array_equal(lg, np.arange(-120, 121, 7))
    even = np.arange(-120, 121, 7) % 2 == 0
    np.testing.assert_array_equal(p[even], np.sqrt(x[even]))
    p, lg = run(np.array([0.0, -1.0, np.inf, np.nan, 1e-40]), -1.1, device)
    assert np.isnan(p).all() and np.isnan(lg).all()
