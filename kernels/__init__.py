"""The system model evaluated by interchangeable backends: numpy (float64 reference), Warp, Taichi.

>>> from skycache.kernels import get_backend
>>> be = get_backend("numpy")
"""

from skycache.evaluation import CONSTRAINTS, Evaluation
from skycache.kernels.registry import get_backend

__all__ = ["CONSTRAINTS", "Evaluation", "get_backend"]
