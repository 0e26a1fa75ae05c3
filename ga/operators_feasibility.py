"""Constraint handling of the strong operator sets: Deb's feasibility rules as one scalar ranking key.

The GA fitness (MODEL.md section 6) is 0 for every point that breaks a hard constraint, so it cannot tell
a nearly feasible point from a hopeless one. The operator sets other than the paper's rank candidates by

    key = fitness            where fitness > 0,
    key = -violation         otherwise,   violation = sum over GA_HARD of max(0, -margin),

with the evaluation's normalised margins (``skycache.evaluation``): a feasible point beats an infeasible
one, two feasible points compare by fitness, two infeasible ones by their total violation (Deb 2000,
"An efficient constraint handling method for genetic algorithms", CMAME 186). The device engines compute
the same key from the same margins (:func:`ga.warp_engine.row_value`).
"""

from __future__ import annotations

import numpy as np

from skycache.evaluation import GA_HARD, Evaluation


def violation(ev: Evaluation) -> np.ndarray:
    """Total violation of the hard constraints, ``sum_k max(0, -margin_k)`` over ``GA_HARD`` (>= 0)."""
    return np.sum([np.maximum(0.0, -ev.margins[k]) for k in GA_HARD], axis=0)


def ranking_key(fitness: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """The scalar key of Deb's rules (maximised): fitness where positive, else minus the violation."""
    return np.where(fitness > 0.0, fitness, -violation)
