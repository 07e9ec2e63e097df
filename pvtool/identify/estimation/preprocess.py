"""Preprocessing of rig logs for identification: motion, pressure rates, valve openings.

From a :class:`~pvtool.identify.readers.riglog.RigLog` (SI units) and the rig's geometry:

* ``x_L(q2)`` (docs/EQUATIONS.md, "Plant") and its rate ``xLd = dx_L/dt`` by a
  Savitzky-Golay filter (:class:`SavGol`: cubic, window ``sg_window_s``), so that
  ``A1 xLd`` is the cylinder used as a flow meter; the chamber volumes ``V1, V2`` from the
  smoothed ``x_L``;
* the chamber pressure rates ``dP1, dP2`` by the same filter;
* the valve openings ``x1..x5`` (and their rates) from the commands through the valve
  dynamics ``wv^2/(s^2 + 2 zv wv s + wv^2)``, discretised exactly for commands held
  between samples (zero-order hold), starting at rest at the first command;
* a mask of the samples usable for the chamber equations: not within ``edge_s`` of the
  ends, not near a chamber pressure below ``cavitation_limit`` (the model has no
  cavitation, the rig has) and not near a gap in the time stamps (rows dropped with
  ``--drop-bad-rows``); the settings are
  :class:`~pvtool.identify.settings.PreprocessSettings`.

A log sampled more slowly than the valves respond (:func:`coarse_sampling`: a sample
time above ``2 zv / wv``) is refused before any of this.

The sampling is taken as uniform with the log's median time step (the reader has checked
that the jitter is small); the angle and the chamber pressures, sampled at jittered
instants, are first interpolated onto the nominal ones (:func:`sampling_grid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter, lfilter_zi, savgol_coeffs, savgol_filter, ss2tf

from pvtool.errors import InputError
from pvtool.identify.readers.riglog import RigLog
from pvtool.identify.settings import PreprocessSettings
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position
from pvtool.model.params import Rig, ValveDynamics
from pvtool.model.valves import valve_state_matrix


@dataclass(frozen=True)
class SavGol:
    """The Savitzky-Golay filter of a log: its window (samples, odd) and polynomial order.
    Every regressor and both sides of the chamber equations go through it (a linear
    filter applied to an equation that holds at every instant keeps it exact)."""

    window: int
    order: int

    @staticmethod
    def for_step(dt: float, settings: PreprocessSettings) -> SavGol:
        """The filter of ``settings`` at sample time ``dt`` (s): the window of
        ``sg_window_s`` in samples, odd, at least ``order + 2``."""
        n = max(int(round(settings.sg_window_s / dt)), settings.sg_order + 2)
        return SavGol(window=n if n % 2 else n + 1, order=settings.sg_order)

    def smooth(self, y: np.ndarray, deriv: int = 0, dt: float = 1.0) -> np.ndarray:
        """Smoothing (``deriv = 0``) or derivative (``deriv = 1``, per s) along the last
        axis."""
        return savgol_filter(y, self.window, self.order, deriv=deriv, delta=dt, axis=-1,
                             mode="interp")

    def kernel(self) -> np.ndarray:
        """The smoothing kernel (``window`` coefficients)."""
        return savgol_coeffs(self.window, self.order)


@dataclass(frozen=True, eq=False)
class Prepared:
    """One log ready for identification (SI units; arrays of length ``n`` unless noted).

    Attributes
    ----------
    path : the log file
    dt : sample time, s
    t : time, s
    q : boom angle as logged (quantised), rad
    x_L, xLd : smoothed cylinder displacement (m) and its rate (m/s)
    V1, V2 : chamber volumes, m^3
    P1, P2, Ps, Pt : measured pressures, Pa gauge
    dP1, dP2 : Savitzky-Golay pressure rates, Pa/s
    v : commands clipped to the valve range, V, shape (5, n)
    x, xd : valve openings (V) and opening rates (V/s) at the samples, shape (5, n)
    mask : samples usable for the chamber equations
    n_cavitation : number of samples with a chamber pressure below the limit
    payload_kg : payload from the metadata, kg, or None
    sg : the Savitzky-Golay filter
    """

    path: Path
    dt: float
    t: np.ndarray
    q: np.ndarray
    x_L: np.ndarray
    xLd: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Ps: np.ndarray
    Pt: np.ndarray
    dP1: np.ndarray
    dP2: np.ndarray
    v: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    mask: np.ndarray
    n_cavitation: int
    payload_kg: float | None
    sg: SavGol

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.t.size

    @property
    def window(self) -> int:
        """The Savitzky-Golay window, samples."""
        return self.sg.window


def min_rows(dt: float, settings: PreprocessSettings) -> int:
    """Fewest samples a log needs for identification at sample time ``dt`` (s): the
    ``edge_s`` and smoothing window trimmed at each end plus one usable sample (131 at
    1 kHz with the default settings). The log reader's own floor (10 rows) only makes a
    file readable."""
    return 2 * (int(round(settings.edge_s / dt)) + SavGol.for_step(dt, settings).window) + 1


def valve_time_constant(dyn: ValveDynamics) -> float:
    """The valves' time constant ``2 zv / wv`` (s): the mean delay of their response
    ``wv^2 / (s^2 + 2 zv wv s + wv^2)`` (the centroid of its impulse response; the sum of
    the two time constants when overdamped), 5.8 ms on the nominal rig."""
    return 2.0 * dyn.zv / dyn.wv


def coarse_sampling(dt: float, dyn: ValveDynamics) -> str | None:
    """Why a log sampled every ``dt`` s is too coarse to identify the valves of ``dyn``,
    or None: the sample time must not exceed the valves' time constant
    (:func:`valve_time_constant`); a coarser log does not resolve the openings, whose
    response is what stage 1's flows and stage 2's pressure model are made of."""
    tau = valve_time_constant(dyn)
    if dt <= tau * (1.0 + 1e-9):
        return None
    return (f"sampled too coarsely for the valve dynamics: {dt * 1e3:.4g} ms between "
            f"samples ({1.0 / dt:.4g} Hz), more than the valves' time constant 2 zv / wv = "
            f"{tau * 1e3:.3g} ms ([valve_dynamics] of the rig); log at "
            f"{math.ceil(1.0 / tau)} Hz or faster")


def valve_discretisation(dyn: ValveDynamics, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Ad 2x2, Bd 2) of the valve dynamics for
    the state ``[x, xd]`` (V, V/s) and a command held over ``dt`` s."""
    E = expm(valve_state_matrix(dyn) * dt)
    return E[:2, :2], E[:2, 2]


def valve_openings(v: np.ndarray, dyn: ValveDynamics, dt: float) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """Openings ``x`` (V) and rates ``xd`` (V/s), shape of ``v`` (valves, n), for commands
    ``v`` held from each sample to the next, starting at rest at ``v[:, 0]``."""
    Ad, Bd = valve_discretisation(dyn, dt)
    out = []
    for row in range(2):
        C = np.zeros((1, 2))
        C[0, row] = 1.0
        b, a = ss2tf(Ad, Bd[:, None], C, np.zeros((1, 1)))
        b = np.atleast_1d(b.squeeze())
        zi = lfilter_zi(b, a)
        # Output at sample k is the state before the command of sample k acts.
        y, _ = lfilter(b, a, v, axis=-1, zi=zi[None, :] * v[:, :1])
        out.append(y)
    return out[0], out[1]


def _dilate(bad: np.ndarray, width: int) -> np.ndarray:
    if width <= 0 or not bad.any():
        return bad
    kernel = np.ones(2 * width + 1)
    return np.convolve(bad.astype(float), kernel, mode="same") > 0


def sampling_grid(t: np.ndarray, dt: float):
    """A function that moves a signal sampled at the (jittered) times ``t`` (s) onto the
    nominal instants ``t[0] + dt round((t - t[0]) / dt)`` by linear interpolation, so that
    the filters, which take the sampling as uniform, see it at the instants they assume;
    gaps of missing samples stay gaps. Samples already on their instant are kept as they
    are (bit for bit)."""
    nominal = t[0] + dt * np.round((t - t[0]) / dt)
    off = np.abs(t - nominal) > 1e-9 * dt

    def on_grid(y: np.ndarray) -> np.ndarray:
        if not off.any():
            return y
        return np.where(off, np.interp(nominal, t, y), y)

    return on_grid


def prepare(log: RigLog, rig: Rig, settings: PreprocessSettings) -> Prepared:
    """Preprocess a rig log for identification (see module docstring).

    Raises
    ------
    InputError
        The log is sampled too coarsely for the valves (:func:`coarse_sampling`) or has
        fewer rows than :func:`min_rows` needs.
    """
    d = log.data
    dt = float(log.sample_time)
    coarse = coarse_sampling(dt, rig.valve_dynamics)
    if coarse:
        raise InputError(f"{log.path}: {coarse}")
    n = len(d)
    need = min_rows(dt, settings)
    sg = SavGol.for_step(dt, settings)
    if n < need:
        raise InputError(f"{log.path}: too short to identify: {n} rows, need {need} (at "
                         f"{1.0 / dt:.4g} Hz: {settings.edge_s:g} s and the "
                         f"{sg.window}-sample smoothing window are trimmed at each end)")
    t = d["t"].to_numpy(dtype=float)
    on_grid = sampling_grid(t, dt)
    q = on_grid(d["q2"].to_numpy(dtype=float))
    window = sg.window
    x_L_raw = np.asarray(cylinder_position(q, rig.geometry), dtype=float)
    x_L = sg.smooth(x_L_raw)
    xLd = sg.smooth(x_L_raw, 1, dt)
    V1, V2 = chamber_volumes(x_L, rig.cylinder)
    P1 = on_grid(d["P1"].to_numpy(dtype=float))
    P2 = on_grid(d["P2"].to_numpy(dtype=float))
    dP1 = sg.smooth(P1, 1, dt)
    dP2 = sg.smooth(P2, 1, dt)
    v = np.vstack([np.clip(d[f"v{i + 1}"].to_numpy(dtype=float), val.v_min, val.v_max)
                   for i, val in enumerate(rig.valves)])
    x, xd = valve_openings(v, rig.valve_dynamics, dt)
    limit = settings.cavitation_limit
    cav = (sg.smooth(P1) < limit) | (sg.smooth(P2) < limit)
    bad = _dilate(cav, window + int(round(settings.cavitation_margin_s / dt)))
    # Gaps left by dropped rows: the filters assume uniform sampling, so mask around them.
    gap = np.zeros(n, dtype=bool)
    gap[1:] = np.abs(np.diff(t) - dt) > 0.5 * dt
    bad |= _dilate(gap, window)
    edge = int(round(settings.edge_s / dt)) + window
    bad[:edge] = True
    bad[max(0, n - edge):] = True
    return Prepared(
        path=Path(log.path), dt=dt, t=t, q=q, x_L=x_L, xLd=xLd, V1=np.asarray(V1),
        V2=np.asarray(V2), P1=P1, P2=P2, Ps=d["Ps"].to_numpy(dtype=float),
        Pt=d["Pt"].to_numpy(dtype=float), dP1=dP1, dP2=dP2, v=v, x=x, xd=xd, mask=~bad,
        n_cavitation=int(cav.sum()), payload_kg=log.payload_kg, sg=sg)
