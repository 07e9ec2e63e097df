"""The excitation operator of synthetic logs: a closed-loop controller that runs the
recommended excitation of docs/rig-logs.md ("Recommended excitation") on the truth plant.

* moving up: extension (v2 meter-in, v5 meter-out) or cross-port regeneration while
  extending (v2 with v3), or extension with v1 bleeding the head chamber;
* moving down: retraction (v1 with v4) or regenerative lowering (v3 with v5);
* each segment (0.4..1.6 s) draws the commands of its valve group at random, one valve
  opened wide (swept over the valve range), the other restricting the motion (around and
  just above the deadband), held or swept linearly, with short all-closed holds in
  between (:func:`excitation_schedule`).

The operator (:class:`ExcitationOperator`, CasADi SX, run at the log's sample rate) has
three states: the direction of motion, which it reverses when the boom reaches
``q_high`` or ``q_low`` (so it stays inside the stroke whatever the commands); a speed
factor, low-pass filtered, that throttles the restricting valve of the active group when
``|qd|`` exceeds a limit that shrinks near the reversal angles; and an anti-cavitation
factor that throttles the tank valves (v1, v5) when a chamber pressure falls towards the
vapour pressure. Commands change with 40 ms linear cross-fades between segments, as a
hand on a joystick would.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.control.base import Controller
from pvtool.model import ops

#: Valve groups of the excitation (indices 0..4 = v1..v5): for each, its valves, the ones
#: that may restrict the motion and the ones held fully open; the others are opened wide
#: (swept over the valve range, or held at full opening). Lowering is an overrunning
#: load: only the head-side outlet (v1, v3) may restrict it, else the rod chamber cannot
#: be filled fast enough and cavitates. So that v1 also opens fully, ``bleed_extend``
#: extends with v1 bleeding the head chamber to tank while v2 feeds it fully open (v1 at
#: most as large as v2 keeps the head pressure above half the supply) and v5 meters out.
UP_PAIRS = {"extend": ((1, 4), (1, 4), ()), "regen_extend": ((1, 2), (1, 2), ()),
            "bleed_extend": ((0, 1, 4), (4,), (1,))}
DOWN_PAIRS = {"retract": ((0, 3), (0,), ()), "regen_lower": ((2, 4), (2, 4), ())}
#: Share of the segments in which a wide-open valve is held at full opening (v_max).
FULL_OPEN_SHARE = 0.25
@dataclass(frozen=True)
class OperatorParams:
    """Operator settings: reversal angles ``q_low``, ``q_high`` (rad); speed limit
    ``qd_max`` (rad/s), lowered to ``k_approach`` (1/s) times the distance to the next
    reversal angle, with throttle slope ``k_limit`` (s/rad) and filter time ``tau`` (s),
    acting on the restricting valve of the pair; ``v_closed`` (V), below every deadband,
    that the throttles close towards; the anti-cavitation guard that throttles the
    tank-side valves v1 and v5 when the lower chamber pressure falls below ``P_low +
    dP_guard`` (Pa, fully closed at ``P_low``), filtered with ``tau_guard`` (s); the
    control period ``dt`` (s)."""

    q_low: float = -0.42
    q_high: float = 0.42
    qd_max: float = 0.5
    k_approach: float = 1.2
    k_limit: float = 1.5
    tau: float = 0.05
    v_closed: float = 1.4
    P_low: float = -2.0e4
    dP_guard: float = 1.0e5
    tau_guard: float = 0.01
    dt: float = 1.0e-3


class ExcitationOperator(Controller):
    """Closed-loop operator running a precomputed excitation (see module docstring).

    Exogenous inputs per period: the five commands for moving up (``u1..u5``), the five
    for moving down (``d1..d5``), both in V, the index (0..4) of the restricting valve of
    each (``r_up``, ``r_down``), and the tank pressure ``Pt`` (Pa) that the
    :class:`~pvtool.synth.truth_plant.TruthPlant` takes as its last input (after the
    valve commands and a pump pressure command of 0: the excitation does not command
    the pump). State:
    direction (+1 up, -1 down) and the speed and guard factors in [0, 1]. Logs all three.
    """

    name = "excitation-operator"
    state_names = ("dir", "speed_factor", "guard_factor")
    log_names = ("dir", "speed_factor", "guard_factor")
    exo_names = (*(f"u{i}" for i in range(1, 6)), *(f"d{i}" for i in range(1, 6)),
                 "r_up", "r_down", "Pt")

    def __init__(self, exo: np.ndarray, params: OperatorParams) -> None:
        self._exo = np.asarray(exo, dtype=float)
        self._params = params

    @property
    def params(self) -> OperatorParams:
        return self._params

    def step(self, t, y, c, w, P):
        q, qd = y[0], y[1]
        direction = ops.if_else(q > P.q_high, -1.0, ops.if_else(q < P.q_low, 1.0, c[0]))
        room = ops.if_else(direction > 0, P.q_high - q, q - P.q_low)
        qd_lim = ops.fmin(P.qd_max, 0.05 + P.k_approach * ops.fmax(room, 0.0))
        target = ops.clip(1.0 - P.k_limit * (ops.fabs(qd) - qd_lim), 0.0, 1.0)
        f = c[1] + P.dt / P.tau * (target - c[1])
        g_target = ops.clip((ops.fmin(y[2], y[3]) - P.P_low) / P.dP_guard, 0.0, 1.0)
        g = c[2] + P.dt / P.tau_guard * (g_target - c[2])
        restrictor = ops.if_else(direction > 0, w[10], w[11])
        u = []
        for i in range(5):
            cmd = ops.if_else(direction > 0, w[i], w[5 + i])
            scale = ops.if_else(ops.fabs(restrictor - i) < 0.5, f, 1.0)
            if i in (0, 4):
                scale = scale * g
            u.append(ops.if_else(cmd > P.v_closed, P.v_closed + scale * (cmd - P.v_closed),
                                 cmd))
        return ([*u, 0.0 * q, w[12]], [direction, f, g],
                {"dir": direction, "speed_factor": f, "guard_factor": g})

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        n = len(t)
        if n > self._exo.shape[1]:
            pad = np.repeat(self._exo[:, -1:], n - self._exo.shape[1], axis=1)
            return np.hstack([self._exo, pad])[:, :n]
        return self._exo[:, :n]

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        return np.array([1.0 if y0[0] < 0.0 else -1.0, 1.0, 1.0])


def excitation_schedule(rng: np.random.Generator, n: int, dt: float, up: Sequence[str],
                        down: Sequence[str], v_max: float = 10.0) -> np.ndarray:
    """Up and down command schedules and their restricting valves, ``(12, n)``.

    Rows 0-4: commands for moving up, 5-9: for moving down (V); rows 10, 11: index of
    the restricting valve of each. Segments of 0.4..1.6 s each draw one up group of the
    names ``up`` and one down group of ``down`` (:data:`UP_PAIRS`, :data:`DOWN_PAIRS`); in
    each the restricting valve is held or swept between two levels in [1.5 V, 5.5 V]
    (around and just above the deadbands), the others are held at ``v_max`` (the group's
    fully open valves, and in :data:`FULL_OPEN_SHARE` of the segments a wide one) or
    swept between two levels in [1 V, v_max]; one segment in seven is an all-closed hold
    of 0.15..0.5 s. Commands cross-fade over 40 ms.
    """
    out = np.zeros((12, n))
    k = 0
    while k < n:
        if rng.random() < 1.0 / 7.0:
            k += int(rng.uniform(0.15, 0.5) / dt)
            continue
        m_full = max(1, int(rng.uniform(0.4, 1.6) / dt))
        m = min(n - k, m_full)
        ramp = np.linspace(0.0, 1.0, m_full)[:m]  # a log's end cuts, not squeezes, it
        for base, names, pairs in ((0, up, UP_PAIRS), (5, down, DOWN_PAIRS)):
            group, restrictors, full = pairs[names[int(rng.integers(len(names)))]]
            restrictor = restrictors[int(rng.integers(len(restrictors)))]
            for wide in (i for i in group if i != restrictor):
                a, b = rng.uniform(1.0, v_max, 2)
                if wide in full or rng.random() < FULL_OPEN_SHARE:
                    a = b = v_max
                out[base + wide, k:k + m] = a + (b - a) * ramp
            lo = rng.uniform(1.5, 5.5)
            hi = lo if rng.random() < 0.5 else rng.uniform(1.5, 5.5)
            out[base + restrictor, k:k + m] = lo + (hi - lo) * ramp
            out[10 + base // 5, k:k + m] = restrictor
        k += m
    width = max(1, int(round(0.04 / dt)))
    kernel = np.ones(width) / width
    smooth = [np.convolve(np.concatenate([np.full(width - 1, row[0]), row]), kernel,
                          mode="valid") for row in out[:10]]
    return np.vstack([*smooth, out[10:]])
