"""A direct NLP solver of P1 (CasADi + IPOPT): every constraint, exact derivatives, many starts.

>>> from skycache import Scenario
>>> from skycache.nlp import run_nlp, NLPConfig
>>> result = run_nlp(Scenario.preset("reference"), NLPConfig())   # doctest: +SKIP

``solve(scheme, config, backend, device, progress)`` is the solver face shared with the other
packages; ``polish(scheme, solution, config)`` refines another solver's answer (tau LP, then a
local NLP). The names are imported on first use, so importing the package does not load CasADi.
"""

import importlib

_LAZY = {
    "NLPConfig": "skycache.nlp.config",
    "START_KINDS": "skycache.nlp.config",
    "solve": "skycache.nlp.solver",
    "run_nlp": "skycache.nlp.solver",
    "polish": "skycache.nlp.solver",
}
__all__ = ["START_KINDS", "NLPConfig", "polish", "run_nlp", "solve"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'skycache.nlp' has no attribute {name!r}")
