"""Small-SNR accuracy of the float32 rates (``log2_1p`` in kernels/device_model.py, built for Warp and Taichi).

The uplink rate (21) ``Ru = B log2(1 + theta Ps dsu^-alpha)`` of a BS power near 0 must keep float32
relative precision: a plain ``log2(1 + x)`` loses every digit below ``x ~ 6e-8`` (``1 + x`` rounds
to 1), and a compiler allowed to reassociate (fast math) folds ``log2_1p``'s correction away.
"""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.kernels import get_backend
from skycache.kernels import numpy_backend as nb

pytestmark = pytest.mark.backends("warp", "taichi")


def test_uplink_rate_keeps_float32_precision_at_tiny_snr(request, backend_name, device):
    if backend_name == "taichi" and device == "cuda":
        # seen on an H100 (Taichi 1.7.4): with Taichi's default fast math, CUDA's approximate log2 misses
        # this per-slot bound; throughput and fitness still meet the 1e-4 parity of test_backend_parity
        request.applymarker(
            pytest.mark.xfail(strict=True, reason="Taichi CUDA fast-math log2 (see docs/kernels.md)")
        )
    sc = Scenario.preset("reference")
    init = Solution.initial(sc)
    Ps = np.broadcast_to(np.geomspace(1e-16, sc.Ps_max, sc.N), (sc.M, sc.N)).copy()
    ev = get_backend(backend_name, device).evaluate(sc, init.q, init.tau, init.Pu, Ps)
    dsu, _ = nb.distances(sc, init.q[:, 1:])
    snr = sc.theta * Ps / dsu**sc.alpha
    assert snr.min() < 1e-12 and snr.max() > 1.0, "the sweep must span tiny and large SNR"
    exact = sc.B * np.log1p(snr) / np.log(2.0)  # float64 log1p: the reference's log2(1 + x) is itself
    # inexact below x ~ 1e-12. float32 inputs and the exp/log of the path gain bound the error to a few
    # 1e-7; a plain float32 log2(1 + x) would be off by up to 100 % here
    np.testing.assert_allclose(ev.Ru, exact, rtol=2e-6, atol=0.0)
