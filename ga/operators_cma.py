r"""sep-CMA-ES, the ``"sep-cma"`` operator set: a CMA evolution strategy with a diagonal covariance per population.

Each population keeps a mean ``m``, a diagonal covariance ``C``, a step size ``sigma`` and the two
evolution paths ``p_sigma``, ``p_c`` (all in gene space, [0, 1]). A generation draws ``lambda = I`` samples

    x_i = clip(m + sigma sqrt(C) z_i, 0, 1),   z_i ~ N(0, 1)^G,

ranks them by Deb's feasibility key (:mod:`ga.operators_feasibility`) and moves ``m`` to the weighted mean
of the best ``mu = I/2`` (log weights, rank-mu update), with cumulative step-size adaptation and the
rank-one + rank-mu update of ``C`` (Hansen 2016, "The CMA Evolution Strategy: A Tutorial",
arXiv:1604.00772, eqs. 39-47). The learning rates of ``C`` are those of the full CMA-ES times
``(n + 2) / 3`` (Ros and Hansen 2008, "A Simple Modification in CMA-ES Achieving Linear Time and Space
Complexity", PPSN X). The clipped samples enter the update (repair: genes that sit on a bound of the box,
where this problem's optimum puts z, tau and the powers, are reached exactly). Genes that no population
of the batch evolves (a pinned altitude, fixed powers) are masked: they keep their initial value and do
not count in ``n``.

The population the driver sees is elitist: the I best points ever sampled (plus the initial ones), sorted
by the key, so the best fitness never decreases. Every function works over the leading population axis B.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

C_FLOOR = 1e-4
"""Smallest initial diagonal entry of C (relative to sigma^2): a gene the initial population does not
spread still gets explored."""
STATE_MIN = 1e-20
"""Floor of every entry of C and of sigma after an update. Once ``sigma sqrt(C)`` is below the
resolution of the genes the samples equal the mean, ``y = 0`` and both would shrink geometrically until
they underflow (after some hundred generations in float32) and ``y = 0 / 0``; the floor keeps them finite."""


@dataclass(frozen=True)
class CMAParameters:
    """Strategy parameters of sep-CMA-ES for ``n`` evolved genes and ``lam`` samples (Hansen 2016, Table 1).

    ``weights (mu,)`` positive log weights summing to 1, ``mueff = 1 / sum w^2``; ``cs, ds`` step-size
    learning rate and damping; ``cc`` rank-one path rate; ``c1, cmu`` the sep-CMA covariance rates;
    ``chin = E||N(0, I_n)||``; ``hs_limit`` the stall threshold of ``h_sigma``.
    """

    n: int
    lam: int
    mu: int
    weights: np.ndarray
    mueff: float
    cs: float
    ds: float
    cc: float
    c1: float
    cmu: float
    chin: float
    hs_limit: float


def parameters(n: int, lam: int) -> CMAParameters:
    """The default strategy parameters for ``n`` genes and ``lam`` samples per generation (``mu = lam // 2``)."""
    mu = lam // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mueff = 1.0 / float(np.sum(w**2))
    cs = (mueff + 2.0) / (n + mueff + 5.0)
    ds = 1.0 + 2.0 * max(0.0, np.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + cs
    cc = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
    c1 = 2.0 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1.0 - c1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
    sep = (n + 2.0) / 3.0
    c1, cmu = min(1.0, c1 * sep), cmu * sep
    cmu = min(1.0 - c1, cmu)
    chin = np.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
    return CMAParameters(
        n=n,
        lam=lam,
        mu=mu,
        weights=w,
        mueff=mueff,
        cs=cs,
        ds=ds,
        cc=cc,
        c1=c1,
        cmu=cmu,
        chin=float(chin),
        hs_limit=1.4 + 2.0 / (n + 1.0),
    )


@dataclass
class CMAState:
    """Strategy state of B populations: ``mean, C, ps, pc (B, G)``, ``sigma (B,)``."""

    mean: np.ndarray
    C: np.ndarray
    sigma: np.ndarray
    ps: np.ndarray
    pc: np.ndarray


def initial_state(genes: np.ndarray, mask: np.ndarray) -> CMAState:
    """Start from the initial population ``genes (B, I, G)`` (best first): ``m`` = its best individual,
    ``sigma`` = the root mean square of the evolved genes' standard deviations, ``C`` = each gene's
    variance over ``sigma^2`` (at least :data:`C_FLOOR`), paths zero. ``mask (G,)`` marks the evolved genes."""
    var = genes.var(axis=1)
    sigma = np.sqrt(np.mean(var[:, mask], axis=1))
    C = np.where(mask, np.maximum(var / sigma[:, None] ** 2, C_FLOOR), 1.0)
    zeros = np.zeros_like(C)
    return CMAState(mean=genes[:, 0].copy(), C=C, sigma=sigma, ps=zeros, pc=zeros.copy())


def sample(state: CMAState, z: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Samples ``x = clip(m + sigma sqrt(C) z, 0, 1)`` on the evolved genes (the others keep ``m``), ``z (B, lam, G)``."""
    step = state.sigma[:, None, None] * np.sqrt(state.C)[:, None] * np.where(mask, z, 0.0)
    return np.clip(state.mean[:, None] + step, 0.0, 1.0)


def update(state: CMAState, best: np.ndarray, p: CMAParameters, generation: int) -> CMAState:
    """One sep-CMA-ES update from the ``mu`` best samples ``best (B, mu, G)`` (best first) of generation
    ``generation`` (0-based), Hansen 2016 eqs. 39-47 with a diagonal C:

    ``y_j = (x_j - m) / sigma``, ``y_w = sum w_j y_j``, ``m' = m + sigma y_w``,
    ``p_sigma' = (1 - cs) p_sigma + sqrt(cs (2 - cs) mueff) y_w / sqrt(C)``,
    ``h_sigma = [||p_sigma'|| / sqrt(1 - (1 - cs)^(2 (g + 1))) < hs_limit chin]``,
    ``p_c' = (1 - cc) p_c + h_sigma sqrt(cc (2 - cc) mueff) y_w``,
    ``C' = (1 - c1 - cmu) C + c1 (p_c'^2 + (1 - h_sigma) cc (2 - cc) C) + cmu sum w_j y_j^2``,
    ``sigma' = sigma exp(cs / ds (||p_sigma'|| / chin - 1))``; C and sigma floored at :data:`STATE_MIN`.
    """
    w = p.weights[None, :, None]
    y = (best - state.mean[:, None]) / state.sigma[:, None, None]
    yw = np.sum(w * y, axis=1)
    ps = (1.0 - p.cs) * state.ps + np.sqrt(p.cs * (2.0 - p.cs) * p.mueff) * yw / np.sqrt(state.C)
    norm = np.linalg.norm(ps, axis=1)
    hs = (norm / np.sqrt(1.0 - (1.0 - p.cs) ** (2 * (generation + 1))) < p.hs_limit * p.chin).astype(float)
    pc = (1.0 - p.cc) * state.pc + (hs * np.sqrt(p.cc * (2.0 - p.cc) * p.mueff))[:, None] * yw
    C = (
        (1.0 - p.c1 - p.cmu) * state.C
        + p.c1 * (pc**2 + ((1.0 - hs) * p.cc * (2.0 - p.cc))[:, None] * state.C)
        + p.cmu * np.sum(w * y**2, axis=1)
    )
    sigma = state.sigma * np.exp(p.cs / p.ds * (norm / p.chin - 1.0))
    return CMAState(
        mean=state.mean + state.sigma[:, None] * yw,
        C=np.maximum(C, STATE_MIN),
        sigma=np.maximum(sigma, STATE_MIN),
        ps=ps,
        pc=pc,
    )


# columns of the device engines' strategy table (device_table)
K_CS, K_DS, K_CC, K_C1, K_CMU, K_MUEFF, K_CHIN, K_HS_LIMIT = range(8)


def device_table(p: CMAParameters) -> np.ndarray:
    """``(8,)`` float32: the scalar strategy parameters in the columns ``K_*``, for the Warp and Taichi kernels."""
    return np.array([p.cs, p.ds, p.cc, p.c1, p.cmu, p.mueff, p.chin, p.hs_limit], dtype=np.float32)
