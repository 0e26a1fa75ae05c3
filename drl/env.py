"""A Gymnasium environment of problem P1: one episode is one horizon of N slots for the M UAVs.

Every physical quantity comes from the model functions of :mod:`kernels.numpy_backend`
(eqs. (7), (9), (21), (22)); this module only decides *which* point and powers a UAV uses in a
slot (the action decoding) and how constraint violations are turned into a shaped reward.
At the end of an episode the visited trajectory and radio variables form a
:class:`~skycache.solution.Solution`, which is re-evaluated by a kernels backend: that
evaluation, never the sum of shaped rewards, is the throughput the environment reports.

Action, per UAV ``m`` and slot (``6 M`` values in [-1, 1], UAV-major: ``a[6m : 6m+6]``)
    ``(vx, vy, vz, a_tau, a_Pu, a_Ps)``. The move is ``Vmax dt * v / max(1, ||v||)`` (29f);
    ``tau = (a_tau + 1)/2`` (29h); ``Pu = (a_Pu + 1)/2 * Pu_max``;
    ``Ps = (a_Ps + 1)/2 * min(Ps_max, P_max - Pu)`` (29e). For M = 2 this is the paper's
    12-dimensional action. A scheme that fixes the altitude ignores ``vz``; one that fixes the
    powers ignores ``a_Pu, a_Ps``.

Projection of the move (:func:`project_waypoint`)
    The target point is clipped into the flight box, then pulled back towards the straight step to
    ``qF`` until ``qF`` stays reachable in the remaining slots (``||q[n] - qF|| <= (N - n) Vmax dt``);
    the last waypoint is set to ``qF`` exactly (29g). The step never exceeds ``Vmax dt``.

Observation (``6 M + 1`` float32 values; 13 for M = 2), in this order
    ``q_norm`` (3 M)    waypoint ``q[m, n]`` scaled linearly from the flight box to [-1, 1], UAV-major
    ``n / N`` (1)       slots done
    ``e_norm`` (M)      cumulative (29d) energy margin ``E0 + sum(E_h) - sum(s E_fly + E_tx)`` / (10 E_unit)
    ``d_norm`` (M)      delivered data ``sum(tau dt Rd)`` / S
    ``b_norm`` (M)      (29b) slack ``sum(tau dt Ru) + c_r S - sum(tau dt Rd)`` / S
    where ``E_unit = dt (Pb + Pu_max)`` (floored at 1 uJ) is the radio energy of one full slot and
    ``s = flight_energy_scale``; every value is clipped to [-10, 10].

Reward of slot n [Mbit]
    ``sum_m tau dt Rd / 1e6 - w_29d * sum_m (deficit_m[n] - deficit_m[n-1])^+ / E_unit`` with
    ``deficit = max(0, -margin)``: the (29d) term charges each slot for how much it deepens the
    cumulative energy deficit (so the episode's total charge is ``w_29d`` times the deficit built
    up, not that times its duration). At the last slot additionally
    ``- w_29b * sum_m max(0, F_m - U_m - c_r S) / 1e6 - w_29c * sum_m max(0, S - F_m) / 1e6``
    with ``F_m = sum tau dt Rd`` and ``U_m = sum tau dt Ru`` (see :class:`drl.config.RewardWeights`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from skycache.drl.config import RewardWeights
from skycache.kernels import get_backend
from skycache.kernels.numpy_backend import (
    distances,
    flight_energy,
    harvested_energy,
    radio_energy,
    sink_rate,
    uplink_rate,
)
from skycache.scenario import Scenario
from skycache.schemes import Scheme, make_scheme
from skycache.solution import Solution

ACTION_PER_UAV = 6
"""(vx, vy, vz, a_tau, a_Pu, a_Ps) per UAV and slot."""
OBS_CLIP = 10.0
"""Observations are clipped to [-OBS_CLIP, OBS_CLIP]."""
ENERGY_OBS_SLOTS = 10.0
"""The energy margin is observed in units of this many full slots of radio energy."""
E_UNIT_FLOOR = 1e-6
"""Floor [J] of ``E_unit`` so a scenario with ``Pb = Pu_max = 0`` still normalises."""


def project_waypoint(q_prev: np.ndarray, target: np.ndarray, qF: np.ndarray, step_max: float,
                     remaining: int) -> np.ndarray:
    """The waypoint closest to ``target`` along the segment from the safe step that keeps ``qF`` reachable.

    Parameters
    ----------
    q_prev : (3,) [m]   current waypoint, inside the box, with ``||q_prev - qF|| <= (remaining+1) step_max``
    target : (3,) [m]   proposed next waypoint, inside the box, ``||target - q_prev|| <= step_max``
    qF : (3,) [m]       end point (inside the box)
    step_max : float    ``Vmax dt`` [m], (29f)
    remaining : int     slots left after this one

    Returns
    -------
    (3,) [m]: ``target`` if ``||target - qF|| <= remaining step_max``, else the point of the segment
    ``f -> target`` at that distance from ``qF``, where ``f`` is the step of length
    ``min(step_max, ||qF - q_prev||)`` straight towards ``qF``. ``f`` and ``target`` lie in the box and
    in the ``step_max`` ball around ``q_prev`` (both convex), so the result does too; for
    ``remaining = 0`` it is ``qF`` itself.
    """
    if remaining == 0:
        return qF.copy()
    radius = remaining * step_max
    w_t = target - qF
    if w_t @ w_t <= radius * radius:
        return target
    to_end = qF - q_prev
    dist = float(np.sqrt(to_end @ to_end))
    f = q_prev + to_end * (min(1.0, step_max / dist) if dist > 0 else 0.0)
    u = target - f
    w = f - qF
    a, b, c = u @ u, u @ w, w @ w - radius * radius
    if a <= 0.0:
        return f
    t = (-b + np.sqrt(max(b * b - a * c, 0.0))) / a
    return f + min(max(t, 0.0), 1.0) * u


class UavCacheEnv(gym.Env):
    """P1 as an episodic MDP: action, observation and reward as in the module docstring.

    Parameters
    ----------
    scheme : Scheme or Scenario   what to solve (a Scenario means scheme ``com``)
    weights : RewardWeights       penalty weights of the shaped reward
    backend, device : str         kernels backend that re-evaluates the final Solution

    After the last slot, ``info`` holds ``solution`` (Solution), ``evaluation`` (the backend's
    Evaluation of it), ``throughput`` (its total F [bit]), ``feasible`` (bool), and the
    environment's own running sums ``delivered``, ``uplink``, ``energy_margin_min`` and the 1-based
    slot ``first_violation_29d`` where its cumulative energy margin first went negative (-1: never),
    per UAV.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, scheme: Scheme | Scenario, weights: RewardWeights | None = None,
                 backend: str = "numpy", device: str = "cpu") -> None:
        super().__init__()
        self.scheme = make_scheme(scheme, "com") if isinstance(scheme, Scenario) else scheme
        self.sc = sc = self.scheme.scenario
        self.weights = weights or RewardWeights()
        self.backend = get_backend(backend, device)
        self.M, self.N = sc.M, sc.N
        self.lo, self.hi = np.asarray(sc.box_lo, dtype=float), np.asarray(sc.box_hi, dtype=float)
        self.E_unit = max(sc.dt * (sc.Pb + sc.Pu_max), E_UNIT_FLOOR)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_PER_UAV * self.M,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (6 * self.M + 1,), dtype=np.float32)
        self._reset_state()

    # ------------------------------------------------------------------ decoding
    def decode(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Action ``(6 M,)`` -> next waypoints ``(M, 3)`` [m] and ``tau, Pu, Ps`` ``(M,)`` (module docstring)."""
        sc, scheme = self.sc, self.scheme
        a = np.clip(np.asarray(action, dtype=float).reshape(self.M, ACTION_PER_UAV), -1.0, 1.0)
        v = a[:, :3].copy()
        if scheme.altitude is not None:
            v[:, 2] = 0.0
        v /= np.maximum(1.0, np.linalg.norm(v, axis=1))[:, None]
        target = np.clip(self.q[:, self.n] + sc.step_max * v, self.lo, self.hi)
        remaining = self.N - self.n - 1
        q_next = np.stack([project_waypoint(self.q[m, self.n], target[m], sc.qF_array[m], sc.step_max, remaining)
                           for m in range(self.M)])
        tau = 0.5 * (a[:, 3] + 1.0)
        if scheme.fixed_powers:
            Pu, Ps = np.full(self.M, scheme.Pu), np.full(self.M, scheme.Ps)
        else:
            Pu = 0.5 * (a[:, 4] + 1.0) * sc.Pu_max
            Ps = 0.5 * (a[:, 5] + 1.0) * np.maximum(0.0, np.minimum(sc.Ps_max, sc.P_max - Pu))
        return q_next, tau, Pu, Ps

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a horizon at ``qI`` with ``E0`` stored and nothing delivered."""
        super().reset(seed=seed)
        self._reset_state()
        return self._observation(), {}

    def step(self, action: np.ndarray):
        """Fly one slot for every UAV; see the module docstring for the reward."""
        if self.n >= self.N:
            raise RuntimeError("episode is over; call reset() first")
        sc, n = self.sc, self.n
        q_next, tau, Pu, Ps = self.decode(action)
        dsu, ddu = distances(sc, q_next)
        D = np.linalg.norm(q_next - self.q[:, n], axis=1)
        delivered = tau * sc.dt * sink_rate(sc, Ps, Pu, dsu, ddu)                     # eq. (22) [bit]
        self.delivered += delivered
        self.uplink += tau * sc.dt * uplink_rate(sc, Ps, dsu)                          # eq. (21) [bit]
        self.energy += (harvested_energy(sc, tau, dsu)                                 # eq. (7) [J]
                        - sc.flight_energy_scale * flight_energy(sc, D) - radio_energy(sc, tau, Pu))
        self.energy_min = np.minimum(self.energy_min, self.energy)
        deficit = np.maximum(0.0, -self.energy)
        self.first_violation_29d = np.where((self.first_violation_29d < 0) & (deficit > 0), n + 1,
                                            self.first_violation_29d)
        deepened = np.maximum(0.0, deficit - self.deficit)
        self.deficit = deficit
        self.q[:, n + 1], self.tau[:, n], self.Pu[:, n], self.Ps[:, n] = q_next, tau, Pu, Ps
        self.n += 1
        w = self.weights
        reward = delivered.sum() / 1e6 - w.w_29d * deepened.sum() / self.E_unit
        terminated = self.n == self.N
        info: dict[str, Any] = {}
        if terminated:
            excess_29b = np.maximum(0.0, self.delivered - self.uplink - sc.c_r * sc.S)
            short_29c = np.maximum(0.0, sc.S - self.delivered)
            reward -= (w.w_29b * excess_29b.sum() + w.w_29c * short_29c.sum()) / 1e6
            info = self._final_info()
        return self._observation(), float(reward), terminated, False, info

    # ------------------------------------------------------------------ helpers
    def solution(self) -> Solution:
        """The waypoints and radio variables visited so far (complete after the last slot)."""
        if self.n < self.N:
            raise RuntimeError(f"episode not finished: {self.n} of {self.N} slots flown")
        return Solution(q=self.q.copy(), tau=self.tau.copy(), Pu=self.Pu.copy(), Ps=self.Ps.copy())

    def _final_info(self) -> dict[str, Any]:
        sol = self.solution()
        ev = self.backend.evaluate(self.sc, sol.q, sol.tau, sol.Pu, sol.Ps)
        return {"solution": sol, "evaluation": ev, "throughput": float(np.sum(ev.throughput)),
                "feasible": bool(np.all(ev.feasible)), "delivered": self.delivered.copy(),
                "uplink": self.uplink.copy(), "energy_margin_min": self.energy_min.copy(),
                "first_violation_29d": self.first_violation_29d.copy()}

    def _reset_state(self) -> None:
        sc = self.sc
        self.n = 0
        self.q = np.zeros((self.M, self.N + 1, 3))
        self.q[:, 0] = sc.qI_array
        self.tau, self.Pu, self.Ps = (np.zeros((self.M, self.N)) for _ in range(3))
        self.delivered, self.uplink = np.zeros(self.M), np.zeros(self.M)
        self.energy = np.full(self.M, sc.E0)
        self.energy_min = self.energy.copy()
        self.deficit = np.maximum(0.0, -self.energy)
        self.first_violation_29d = np.full(self.M, -1)

    def _observation(self) -> np.ndarray:
        sc = self.sc
        S = max(sc.S, 1.0)
        q_norm = 2.0 * (self.q[:, self.n] - self.lo) / (self.hi - self.lo) - 1.0
        parts = [q_norm.ravel(), [self.n / self.N], self.energy / (ENERGY_OBS_SLOTS * self.E_unit),
                 self.delivered / S, (self.uplink + sc.c_r * sc.S - self.delivered) / S]
        return np.clip(np.concatenate(parts), -OBS_CLIP, OBS_CLIP).astype(np.float32)
