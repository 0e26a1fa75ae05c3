"""The system model evaluated by interchangeable backends: numpy (float64 reference), Warp, Taichi.

Every backend meets :class:`Backend`, Warp and Taichi also :class:`DeviceBackend`. Importing this package
sets the quiet start-up defaults Taichi reads when any module first imports it (``jit_cache.TAICHI_ENV``).

>>> from skycache.kernels import get_backend
>>> be = get_backend("numpy")
"""

from skycache.evaluation import CONSTRAINTS, Evaluation
from skycache.kernels.jit_cache import quiet_taichi_environment
from skycache.kernels.protocol import Backend, DeviceBackend
from skycache.kernels.registry import get_backend

quiet_taichi_environment()

__all__ = ["CONSTRAINTS", "Backend", "DeviceBackend", "Evaluation", "get_backend"]
