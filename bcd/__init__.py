"""Block coordinate descent of the paper (Algorithm 1, Section III), with cvxpy subproblems built once per run.

>>> from skycache import Scenario
>>> from skycache.schemes import make_scheme
>>> from skycache.bcd import BCDConfig, solve, run_bcd
>>> result = solve(make_scheme(Scenario.preset("reference"), "com"), BCDConfig())   # doctest: +SKIP
>>> result = run_bcd(Scenario.preset("reference"), BCDConfig(), scheme="3d-op")     # doctest: +SKIP

``dts_closed_form`` (Theorem 1) is the numpy reference's; the solver names are imported on first
use, so ``from skycache.bcd import dts_closed_form`` does not import cvxpy.
"""

import importlib

from skycache.kernels.numpy_backend import dts_closed_form

_LAZY = {"BCDConfig": "skycache.bcd.config", "run_bcd": "skycache.bcd.solver", "solve": "skycache.bcd.solver"}
__all__ = ["BCDConfig", "dts_closed_form", "run_bcd", "solve"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'skycache.bcd' has no attribute {name!r}")
