"""A Gymnasium environment of problem P1: one episode is one horizon of N slots for the M UAVs.

A step adds up the slot's rates and energies of eqs. (7), (9), (21), (22) per UAV in Python floats
(:class:`drl.slot.SlotPhysics`, the formulas of :mod:`kernels.numpy_backend` for one slot); this
module decides *which* point and powers a UAV uses in a slot (the action decoding) and how
constraint violations are turned into a shaped reward.
At the end of an episode the visited trajectory and radio variables form a
:class:`~skycache.solution.Solution`, which is re-evaluated by a kernels backend: that
evaluation, never the sum of shaped rewards, is the throughput the environment reports.

Action, per UAV ``m`` and slot (``6 M`` values in [-1, 1], UAV-major: ``a[6m : 6m+6]``)
    ``(vx, vy, vz, a_tau, a_Pu, a_Ps)``. The move is relative to a *base path*: the proposal
    ``b[n] + Vmax dt * v / max(1, ||v||)`` is pulled into the ``Vmax dt`` ball around ``q[n-1]`` (29f)
    and clipped into the box (which moves it no farther from ``q[n-1]``, a point of the box). With
    ``base_path="initial"`` (default) ``b[n]`` is waypoint n of the authors' initial trajectory
    (MODEL.md section 8: start -> midpoint of Ws and Wd at 5 m -> end, the BCD start; at the scheme's
    altitude where it fixes one); with ``"straight"``, ``b[n] = q[n-1] + (qF - q[n-1]) / r`` (``r``
    slots left, this one included: the straight line to ``qF`` at the pace that arrives on time).
    ``v = 0`` follows the base path.
    ``tau = (a_tau + 1)/2`` (29h); ``Pu = min(1, 1 + a_Pu) * Pu_max``;
    ``Ps = min(1, 1 + a_Ps) * min(Ps_max, P_max - Pu)`` (29e): full power for ``a >= 0``, as both
    rates (21), (22) grow with it. For M = 2 this is the paper's 12-dimensional action. A scheme
    that fixes the altitude ignores ``vz``; one that fixes the powers ignores ``a_Pu, a_Ps``.

Projection of the move (:func:`project_waypoint`)
    The target point is clipped into the flight box, then pulled back towards the straight step to
    ``qF`` until ``qF`` stays reachable in the remaining slots (``||q[n] - qF|| <= (N - n) Vmax dt``);
    the last waypoint is set to ``qF`` exactly (29g). The step never exceeds ``Vmax dt``.

Safety layer (``safety=True``, the default; :mod:`drl.safety` derives each clip)
    The projected waypoint is pulled back further towards the backup step (straight to ``qF`` in
    equal steps, harvesting) until the flight still left can keep the battery non-negative, and
    ``tau`` is clipped so that (29d) holds with that reserve and the (29b) excess stays within
    ``c_r S``. Hence (29b) and (29d) hold for *every* action wherever the backup from ``qI`` is
    itself feasible (``info["guaranteed"]``); only (29c) can fail, and ``repair=True`` solves the
    exact tau LP of the visited path at the end of the episode (:func:`drl.safety.repair_tau`).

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

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from skycache.drl.config import RewardWeights
from skycache.drl.config import base_path as check_base_path
from skycache.drl.safety import SafetyLayer, repair_tau
from skycache.drl.slot import Point, SlotPhysics
from skycache.kernels import get_backend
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


def project_waypoint(q_prev: Point, target: Point, qF: Point, step_max: float, remaining: int) -> Point:
    """The waypoint closest to ``target`` along the segment from the safe step that keeps ``qF`` reachable.

    Parameters
    ----------
    q_prev : 3 floats [m]   current waypoint, inside the box, with ``||q_prev - qF|| <= (remaining+1) step_max``
    target : 3 floats [m]   proposed next waypoint, inside the box, ``||target - q_prev|| <= step_max``
    qF : 3 floats [m]       end point (inside the box)
    step_max : float        ``Vmax dt`` [m], (29f)
    remaining : int         slots left after this one

    Returns
    -------
    (x, y, z) [m]: ``target`` if ``||target - qF|| <= remaining step_max``, else the point of the segment
    ``f -> target`` at that distance from ``qF``, where ``f`` is the step of length
    ``min(step_max, ||qF - q_prev||)`` straight towards ``qF``. ``f`` and ``target`` lie in the box and
    in the ``step_max`` ball around ``q_prev`` (both convex), so the result does too; for
    ``remaining = 0`` it is ``qF`` itself.
    """
    if remaining == 0:
        return tuple(qF)
    radius = remaining * step_max
    if math.dist(target, qF) <= radius:
        return tuple(target)
    dist = math.dist(qF, q_prev)
    k = min(1.0, step_max / dist) if dist > 0 else 0.0
    f = [p + (e - p) * k for p, e in zip(q_prev, qF)]
    u = [t - g for t, g in zip(target, f)]
    w = [g - e for g, e in zip(f, qF)]
    a = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    b = u[0] * w[0] + u[1] * w[1] + u[2] * w[2]
    c = w[0] * w[0] + w[1] * w[1] + w[2] * w[2] - radius * radius
    if a <= 0.0:
        return tuple(f)
    t = min(max((-b + math.sqrt(max(b * b - a * c, 0.0))) / a, 0.0), 1.0)
    return tuple(g + t * d for g, d in zip(f, u))


class UavCacheEnv(gym.Env):
    """P1 as an episodic MDP: action, observation and reward as in the module docstring.

    Parameters
    ----------
    scheme : Scheme or Scenario   what to solve (a Scenario means scheme ``com``)
    weights : RewardWeights       penalty weights of the shaped reward
    backend, device : str         kernels backend that re-evaluates the final Solution
    safety : bool                 apply the safety layer (module docstring; False: projection only)
    repair : bool                 end each episode with the exact tau LP (:func:`drl.safety.repair_tau`); the
                                  last reward then adds the LP's gain and charges (29b)/(29c) of the repaired tau
    base_path : str               what ``v = 0`` follows: "initial" (the authors' initial trajectory) or
                                  "straight" (the straight line to qF); module docstring

    After the last slot, ``info`` holds ``solution`` (Solution), ``evaluation`` (the backend's
    Evaluation of it), ``throughput`` (its total F [bit]), ``feasible`` (bool), and the
    environment's own running sums ``delivered``, ``uplink``, ``energy_margin_min`` and the 1-based
    slot ``first_violation_29d`` where its cumulative energy margin first went negative (-1: never),
    per UAV, and ``guaranteed`` (per UAV: the safety layer's backup from ``qI`` meets (29d), so
    (29b) and (29d) hold by construction). With ``repair``, ``solution``, ``evaluation`` (then the
    numpy float64 reference's), ``throughput`` and ``feasible`` are those of the repaired episode,
    ``raw_throughput`` and ``raw_feasible`` those of the flown one, ``repaired`` says per UAV
    whether the LP's tau was taken.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        scheme: Scheme | Scenario,
        weights: RewardWeights | None = None,
        backend: str = "numpy",
        device: str = "cpu",
        safety: bool = True,
        repair: bool = False,
        base_path: str = "initial",
    ) -> None:
        super().__init__()
        self.scheme = make_scheme(scheme, "com") if isinstance(scheme, Scenario) else scheme
        self.sc = sc = self.scheme.scenario
        self.weights = weights or RewardWeights()
        self.backend = get_backend(backend, device)
        self.physics = SlotPhysics.of(sc)
        self.safety, self.repair = safety, repair
        self.layer = SafetyLayer(self.physics, sc)
        self.M, self.N = sc.M, sc.N
        self.lo, self.hi = np.asarray(sc.box_lo, dtype=float), np.asarray(sc.box_hi, dtype=float)
        self.E_unit = max(sc.dt * (sc.Pb + sc.Pu_max), E_UNIT_FLOOR)
        self._box = [(float(lo), float(hi)) for lo, hi in zip(sc.box_lo, sc.box_hi)]
        self._step_max = float(sc.step_max)
        self._qF = [tuple(map(float, p)) for p in sc.qF]
        self._powers = (self.scheme.Pu, self.scheme.Ps) if self.scheme.fixed_powers else None
        self.base_path = check_base_path(base_path)
        self._base = None if base_path == "straight" else self._initial_path()
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_PER_UAV * self.M,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, (6 * self.M + 1,), dtype=np.float32)
        self._reset_state()

    # ------------------------------------------------------------------ decoding
    def decode(self, m: int, a: list[float]) -> tuple[Point, float, float, float]:
        """UAV ``m``'s six action values -> next waypoint [m], ``tau``, ``Pu``, ``Ps`` [W].

        The values are clipped to [-1, 1] first (module docstring for the rest).
        """
        sc, step_max = self.sc, self._step_max
        vx, vy, vz, a_tau, a_pu, a_ps = (min(max(x, -1.0), 1.0) for x in a)
        if self.scheme.altitude is not None:
            vz = 0.0
        norm = max(1.0, math.sqrt(vx * vx + vy * vy + vz * vz))
        q_prev, qF, left = self._pos[m], self._qF[m], self.N - self.n
        if self._base is None:  # the straight step to qF
            d = [(e - p) / left + step_max * (v / norm) for p, e, v in zip(q_prev, qF, (vx, vy, vz))]
        else:  # the step to the base path's next waypoint
            b = self._base[m][self.n + 1]
            d = [g - p + step_max * (v / norm) for p, g, v in zip(q_prev, b, (vx, vy, vz))]
        length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        k = step_max / length if length > step_max else 1.0  # into the Vmax dt ball (29f)
        target = tuple(min(max(p + k * x, lo), hi) for p, x, (lo, hi) in zip(q_prev, d, self._box))
        q_next = project_waypoint(q_prev, target, qF, step_max, left - 1)
        tau = 0.5 * (a_tau + 1.0)
        if self._powers is not None:
            Pu, Ps = self._powers
        else:
            Pu = min(1.0, 1.0 + a_pu) * sc.Pu_max
            Ps = min(1.0, 1.0 + a_ps) * max(0.0, min(sc.Ps_max, sc.P_max - Pu))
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
        n, physics = self.n, self.physics
        a = np.asarray(action, dtype=float).ravel().tolist()
        gained = deepened = 0.0
        layer, remaining = self.layer, self.N - n - 1
        for m in range(self.M):
            q_next, tau, Pu, Ps = self.decode(m, a[ACTION_PER_UAV * m : ACTION_PER_UAV * (m + 1)])
            q_prev = self._pos[m]
            if self.safety:
                e = self._energy[m]
                q_next, gain, res = layer.safe_move(q_prev, q_next, self._qF[m], e, remaining)
                Rd, Ru, h = physics.channel(q_next, Pu, Ps)
                tau = min(
                    tau, layer.tau_cap(e, gain, res, h, Pu, Rd, Ru, self._delivered[m] - self._uplink[m])
                )
            else:
                Rd, Ru, h = physics.channel(q_next, Pu, Ps)
            delivered, uplink, d_energy = physics.totals(q_prev, q_next, tau, Pu, Rd, Ru, h)
            self._pos[m] = q_next
            self.q[m, n + 1], self.tau[m, n], self.Pu[m, n], self.Ps[m, n] = q_next, tau, Pu, Ps
            self._delivered[m] += delivered
            self._uplink[m] += uplink
            energy = self._energy[m] = self._energy[m] + d_energy
            self._energy_min[m] = min(self._energy_min[m], energy)
            deficit = max(0.0, -energy)
            if deficit > 0.0 and self._first_29d[m] < 0:
                self._first_29d[m] = n + 1
            deepened += max(0.0, deficit - self._deficit[m])
            self._deficit[m] = deficit
            gained += delivered
        self.n += 1
        w = self.weights
        reward = gained / 1e6 - w.w_29d * deepened / self.E_unit
        terminated = self.n == self.N
        info: dict[str, Any] = {}
        if terminated:
            sc = self.sc
            excess_29b = sum(max(0.0, d - u - sc.c_r * sc.S) for d, u in zip(self._delivered, self._uplink))
            short_29c = sum(max(0.0, sc.S - d) for d in self._delivered)
            reward -= (w.w_29b * excess_29b + w.w_29c * short_29c) / 1e6
            info = self._final_info()
            if (
                self.repair
            ):  # the episode is judged as repaired: its LP gain, and (29b)/(29c) of the repaired tau
                ev = info["evaluation"]
                F, U = ev.throughput, ev.uplink
                reward += (info["throughput"] - info["raw_throughput"]) / 1e6 + (
                    w.w_29b * (excess_29b - float(np.maximum(0.0, F - U - sc.c_r * sc.S).sum()))
                    + w.w_29c * (short_29c - float(np.maximum(0.0, sc.S - F).sum()))
                ) / 1e6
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
        info = {
            "solution": sol,
            "evaluation": ev,
            "throughput": float(np.sum(ev.throughput)),
            "feasible": bool(np.all(ev.feasible)),
            "delivered": np.array(self._delivered),
            "uplink": np.array(self._uplink),
            "energy_margin_min": np.array(self._energy_min),
            "first_violation_29d": np.array(self._first_29d),
            "guaranteed": np.array(self._guaranteed),
        }
        if self.repair:
            fixed, ev_fixed, taken = repair_tau(self.sc, sol)
            info.update(
                raw_throughput=info["throughput"],
                raw_feasible=info["feasible"],
                solution=fixed,
                evaluation=ev_fixed,
                throughput=float(np.sum(ev_fixed.throughput)),
                feasible=bool(np.all(ev_fixed.feasible)),
                repaired=np.array(taken),
            )
        return info

    def _initial_path(self) -> list[list[Point]]:
        """The authors' initial trajectory (MODEL.md section 8, :meth:`Solution.initial`) per UAV, at the
        scheme's altitude where it fixes one: the ``initial`` base path of the moves."""
        q = Solution.initial(self.sc).q
        if self.scheme.altitude is not None:
            q[..., 2] = self.scheme.altitude
        return [[tuple(map(float, p)) for p in q_m] for q_m in q]

    def _reset_state(self) -> None:
        sc, M = self.sc, self.M
        self.n = 0
        self.q = np.zeros((M, self.N + 1, 3))
        self.q[:, 0] = sc.qI_array
        self.tau, self.Pu, self.Ps = (np.zeros((M, self.N)) for _ in range(3))
        self._pos = [tuple(map(float, p)) for p in sc.qI]
        self._delivered, self._uplink = [0.0] * M, [0.0] * M
        self._energy = [float(sc.E0)] * M
        self._energy_min = list(self._energy)
        self._deficit = [max(0.0, -e) for e in self._energy]
        self._first_29d = [-1] * M
        self._guaranteed = [
            self.safety and e >= self.layer.reserve(p, qF, self.N)
            for p, qF, e in zip(self._pos, self._qF, self._energy)
        ]

    def _observation(self) -> np.ndarray:
        sc = self.sc
        S = max(sc.S, 1.0)
        e_scale = 1.0 / (ENERGY_OBS_SLOTS * self.E_unit)
        obs = [2.0 * (p - lo) / (hi - lo) - 1.0 for q in self._pos for p, (lo, hi) in zip(q, self._box)]
        obs.append(self.n / self.N)
        obs += [e * e_scale for e in self._energy]
        obs += [d / S for d in self._delivered]
        obs += [(u + sc.c_r * sc.S - d) / S for u, d in zip(self._uplink, self._delivered)]
        return np.array([min(max(x, -OBS_CLIP), OBS_CLIP) for x in obs], dtype=np.float32)
