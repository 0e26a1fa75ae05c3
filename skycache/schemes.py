"""The three schemes of the paper's figures (MODEL.md section 8), shared by the GA and the BCD.

- ``com``: all M UAVs, full joint optimisation.
- ``3d-op``: UAV 1 alone, full optimisation, ``c_r = 0.9``.
- ``2d-2uav``: every UAV at a fixed altitude ``H`` (start and end points moved to it), powers
  fixed at ``Ps = 16 dBm`` and ``Pu = 5 mW`` (clipped to the scenario's bounds); trajectory in
  the plane z = H and tau optimised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skycache.arguments import require
from skycache.errors import ParameterTypeError, ScenarioError
from skycache.scenario import Scenario
from skycache.solution import INITIAL_PS_DBM, INITIAL_PU
from skycache.units import dbm_to_w

SCHEMES = ("com", "3d-op", "2d-2uav")
OP3D_CACHE_RATIO = 0.9
DEFAULT_ALTITUDE = 5.0
"""H [m] of ``2d-2uav`` in the S and P_WPT sweeps; the T sweep uses 10 m."""


@dataclass(frozen=True)
class Scheme:
    """A scheme applied to a scenario: the scenario to solve and what the scheme holds fixed.

    ``altitude`` [m] fixes every waypoint's z (None: free); ``Pu``/``Ps`` [W] fix the powers of
    every slot (None: optimised).
    """

    name: str
    scenario: Scenario
    altitude: float | None = None
    Pu: float | None = None
    Ps: float | None = None

    @property
    def fixed_powers(self) -> bool:
        """True when the scheme fixes Pu and Ps."""
        return self.Pu is not None


def make_scheme(scenario: Scenario, name: str = "com", H: float = DEFAULT_ALTITUDE) -> Scheme:
    """Apply scheme ``name`` (one of :data:`SCHEMES`) to ``scenario``; ``H`` is used by ``2d-2uav``."""
    require(scenario, Scenario, "scenario")
    if name == "com":
        return Scheme(name, scenario)
    if name == "3d-op":
        return Scheme(
            name, scenario.replace(M=1, qI=[scenario.qI[0]], qF=[scenario.qF[0]], c_r=OP3D_CACHE_RATIO)
        )
    if name == "2d-2uav":
        lo, hi = scenario.box_lo[2], scenario.box_hi[2]
        if isinstance(H, bool) or not isinstance(H, (int, float, np.integer, np.floating)):
            raise ParameterTypeError(f"H (the 2d-2uav altitude) must be a number [m], got {H!r}")
        if not lo <= H <= hi:
            raise ScenarioError(
                f"2d-2uav altitude H = {H} m must lie in the flight box's z range [{lo}, {hi}]"
            )
        flat = scenario.replace(
            qI=[(x, y, H) for x, y, _ in scenario.qI], qF=[(x, y, H) for x, y, _ in scenario.qF]
        )
        Pu = min(INITIAL_PU, scenario.Pu_max)
        Ps = max(0.0, min(dbm_to_w(INITIAL_PS_DBM), scenario.Ps_max, scenario.P_max - Pu))
        return Scheme(name, flat, altitude=float(H), Pu=Pu, Ps=Ps)
    raise ScenarioError(f"unknown scheme {name!r}; available schemes: {', '.join(SCHEMES)}")
