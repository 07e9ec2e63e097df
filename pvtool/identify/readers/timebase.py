"""Channels sampled at different rates onto one time base (docs/rig-logs.md, "Formats": TDMS,
MDF4 and ControlDesk files give each channel its own time axis).

The time base is the time axis of the fastest channel in use, cut to the span that every
timed channel covers (a command's span ends a sample period after its last stamp, less
half a base step). Measured channels (pressures, the angle) are interpolated linearly
onto it; the valve commands, piecewise constant as the drivers hold them, by zero-order
hold: each command holds from its time stamp until the next (a base sample up to half a
base step before a stamp counts as its own: time-stamp jitter). Channels without a time
axis must have as many samples as the fastest one. The notice says which channels were
resampled from which rate and how; the rate of each is returned for the warnings of
:mod:`~pvtool.identify.readers.plausibility`.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping

import numpy as np
from numpy.typing import NDArray

from pvtool.identify.readers.source import Source, plural

Array = NDArray[np.float64]


def on_common_time(src: Source, values: Mapping[str, Array], times: Mapping[str, Array],
                   held: Collection[str] = ()
                   ) -> tuple[dict[str, Array], Array, str | None, dict[str, float]]:
    """Put ``values`` (channel -> samples) on one time base.

    Parameters
    ----------
    src : Source
        The file, for the messages.
    values : mapping of str to array
        The channels in use, numbers.
    times : mapping of str to array
        The time axis (s) of each channel that has one (at least one of ``values``).
    held : collection of str
        The channels resampled by zero-order hold (the commands); the others linearly.

    Returns
    -------
    values : dict of str to array
        Every channel on the time base.
    base : array
        The time base, s.
    notice : str or None
        What was resampled (None: every channel was on the base already).
    rates : dict of str to float
        The sample rate (Hz) of each resampled channel as recorded.

    Raises
    ------
    InputError
        A time axis is not increasing or does not match its channel, the axes do not
        overlap, or an untimed channel's length differs from the base.
    """
    timed = {n: _checked_axis(src, n, times[n], values[n]) for n in values if n in times}
    fastest = min(timed, key=lambda n: (_step(timed[n]), list(timed).index(n)))
    half = 0.5 * _step(timed[fastest])
    # a held command covers its sample period after its last stamp (and the jitter
    # before its first)
    start = max(float(t[0]) - (half if n in held else 0.0) for n, t in timed.items())
    end = min(float(t[-1]) + (_step(t) - half if n in held else 0.0)
              for n, t in timed.items())
    if not start < end:
        raise src.error(None, None, "the channels' time axes do not overlap "
                        f"(latest start {start:.6g} s, earliest end {end:.6g} s)")
    axis = timed[fastest]
    keep = (axis >= start) & (axis <= end)
    base = axis[keep]
    out: dict[str, Array] = {}
    resampled: dict[str, list[str]] = {"linear interpolation": [], "zero-order hold": []}
    rates: dict[str, float] = {}
    for name, v in values.items():
        t = timed.get(name)
        if t is None:
            if v.size != axis.size:
                raise src.error(name, None, f"{v.size} samples without a time axis, but the "
                                f"time base (channel {fastest!r}) has {axis.size}")
            out[name] = v[keep]
        elif t is axis or (t.size == axis.size and np.array_equal(t, axis)):
            out[name] = v[keep]
        else:
            hold = name in held
            out[name] = zero_order_hold(base, t, v, _step(axis)) if hold \
                else np.interp(base, t, v)
            resampled["zero-order hold" if hold else "linear interpolation"].append(
                f"{name!r} ({_rate(t)})")
            rates[name] = 1.0 / _step(t)
    if not rates and base.size == axis.size:
        return out, base, None, rates
    notice = (f"channels resampled onto the fastest common time base, "
              f"{_step(axis) * 1e3:.4g} ms ({_rate(axis)}) of channel {fastest!r}, "
              f"{base[0]:.6g}-{base[-1]:.6g} s")
    for how, names in resampled.items():
        if names:
            what = " (commands, held between their samples)" if how == "zero-order hold" \
                else ""
            notice += f"; by {how}{what}: " + ", ".join(names)
    if base.size < axis.size:
        notice += (f"; {plural(axis.size - base.size, 'sample')} outside the common span "
                   "left out")
    return out, base, notice, rates


def zero_order_hold(base: Array, t: Array, v: Array, base_step: float) -> Array:
    """``v`` (samples at the times ``t``, s) held from each time stamp until the next, at
    the times ``base``; a base time up to half ``base_step`` (s) before a stamp takes that
    stamp's value (time-stamp jitter)."""
    k = np.searchsorted(t, base + 0.5 * base_step, side="right") - 1
    return np.asarray(v)[np.clip(k, 0, t.size - 1)]


def _checked_axis(src: Source, name: str, t: Array, v: Array) -> Array:
    t = np.asarray(t, dtype=np.float64)
    if t.size != v.size:
        raise src.error(name, None, f"{v.size} samples but its time axis has {t.size}")
    if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise src.error(name, None, "time axis not finite and strictly increasing")
    return t


def _step(t: Array) -> float:
    return float(np.median(np.diff(t)))


def _rate(t: Array) -> str:
    return f"{1.0 / _step(t):.4g} Hz"
