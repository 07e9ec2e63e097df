"""One time-optimal jerk-limited rest-to-rest move (7 segments), the building block of
the runs of :mod:`pvtool.control.trajectory`.

The jerk is ``+j, 0, -j, 0, -j, 0, +j``: jerk-up, constant acceleration, jerk-down,
cruise at constant velocity, and the mirror image to stop. When the move is too short to
reach ``vmax`` (or ``amax``), the cruise (or the constant-acceleration) segments collapse
to zero length and the peak velocity and acceleration actually reached follow from the
distance. All quantities SI: rad, rad/s, rad/s^2, rad/s^3, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

__all__ = ["MoveProfile", "move_profile"]


@dataclass(frozen=True)
class MoveProfile:
    """Segment durations of one 7-segment jerk-limited move of length ``distance``.

    Attributes
    ----------
    distance : float
        Length of the move ``|dq|``, rad.
    jmax : float
        Jerk magnitude used in the jerk segments, rad/s^3.
    t_jerk : float
        Duration of each of the four constant-jerk segments, s.
    t_acc : float
        Duration of each of the two constant-acceleration segments, s (0 when the
        acceleration limit is not reached).
    t_cruise : float
        Duration of the constant-velocity segment, s (0 when ``vmax`` is not reached).
    v_peak : float
        Peak velocity actually reached, rad/s (``<= vmax``).
    a_peak : float
        Peak acceleration actually reached, rad/s^2 (``<= amax``).
    """

    distance: float
    jmax: float
    t_jerk: float
    t_acc: float
    t_cruise: float
    v_peak: float
    a_peak: float

    @property
    def durations(self) -> tuple[float, ...]:
        """Durations of the seven segments (jerk +j, 0, -j, 0, -j, 0, +j), s."""
        tj, ta = self.t_jerk, self.t_acc
        return (tj, ta, tj, self.t_cruise, tj, ta, tj)

    @property
    def duration(self) -> float:
        """Total duration of the move, s."""
        return float(sum(self.durations))


@lru_cache(maxsize=256)
def move_profile(distance: float, vmax: float, amax: float, jmax: float) -> MoveProfile:
    """Time-optimal 7-segment jerk-limited rest-to-rest move.

    Parameters
    ----------
    distance : float
        Length of the move, rad (``>= 0``; the sign of the move is handled by the caller).
    vmax, amax, jmax : float
        Velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits, all ``> 0``.

    Returns
    -------
    MoveProfile
        Segment durations and the peak velocity and acceleration actually reached.
    """
    d = float(distance)
    v, a, j = float(vmax), float(amax), float(jmax)
    if d < 0 or not (v > 0 and a > 0 and j > 0):
        raise ValueError("move_profile needs distance >= 0 and positive limits")
    if d == 0:
        return MoveProfile(0.0, j, 0.0, 0.0, 0.0, 0.0, 0.0)
    # Acceleration phase from rest to vmax: is amax reached on the way?
    if v * j >= a * a:
        tj = a / j
        ta = max(v / a - tj, 0.0)
    else:
        tj = math.sqrt(v / j)
        ta = 0.0
    t1 = 2.0 * tj + ta  # duration of the accelerating half, s
    if d >= v * t1:  # vmax is reached: cruise for the rest
        return MoveProfile(d, j, tj, ta, max(d / v - t1, 0.0), v, j * tj)
    # vmax is not reached: peak velocity vp solves vp * t1(vp) = d.
    if d >= 2.0 * a**3 / j**2:  # amax still reached: vp^2 + vp a^2/j - a d = 0
        c = a * a / j
        vp = 2.0 * a * d / (c + math.sqrt(c * c + 4.0 * a * d))
        tj = a / j
        ta = max(vp / a - tj, 0.0)
    else:  # pure jerk: d = 2 j tj^3
        tj = (d / (2.0 * j)) ** (1.0 / 3.0)
        ta = 0.0
        vp = j * tj * tj
    return MoveProfile(d, j, tj, ta, 0.0, min(vp, v), min(j * tj, a))
