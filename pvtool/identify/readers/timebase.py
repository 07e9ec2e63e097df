"""Channels sampled at different rates onto one time base (docs/rig-logs.md, "Formats": TDMS,
MDF4 and ControlDesk files give each channel its own time axis).

The time base is the time axis of the fastest channel in use, cut to the span that every
timed channel covers; the other channels are interpolated linearly onto it. Channels
without a time axis must have as many samples as the fastest one. The notice says which
channels were resampled from which rate.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from pvtool.identify.readers.source import Source, plural

Array = NDArray[np.float64]


def on_common_time(src: Source, values: Mapping[str, Array], times: Mapping[str, Array]
                   ) -> tuple[dict[str, Array], Array, str | None]:
    """Put ``values`` (channel -> samples) on one time base.

    Parameters
    ----------
    src : Source
        The file, for the messages.
    values : mapping of str to array
        The channels in use, numbers.
    times : mapping of str to array
        The time axis (s) of each channel that has one (at least one of ``values``).

    Returns
    -------
    values : dict of str to array
        Every channel on the time base.
    base : array
        The time base, s.
    notice : str or None
        What was resampled (None: every channel was on the base already).

    Raises
    ------
    InputError
        A time axis is not increasing or does not match its channel, the axes do not
        overlap, or an untimed channel's length differs from the base.
    """
    timed = {n: _checked_axis(src, n, times[n], values[n]) for n in values if n in times}
    fastest = min(timed, key=lambda n: (_step(timed[n]), list(timed).index(n)))
    start = max(float(t[0]) for t in timed.values())
    end = min(float(t[-1]) for t in timed.values())
    if not start < end:
        raise src.error(None, None, "the channels' time axes do not overlap "
                        f"(latest start {start:.6g} s, earliest end {end:.6g} s)")
    axis = timed[fastest]
    keep = (axis >= start) & (axis <= end)
    base = axis[keep]
    out: dict[str, Array] = {}
    resampled: list[str] = []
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
            out[name] = np.interp(base, t, v)
            resampled.append(f"{name!r} ({_rate(t)})")
    if not resampled and base.size == axis.size:
        return out, base, None
    notice = (f"channels resampled onto the fastest common time base, "
              f"{_step(axis) * 1e3:.4g} ms ({_rate(axis)}) of channel {fastest!r}, "
              f"{base[0]:.6g}-{base[-1]:.6g} s")
    if resampled:
        notice += ", by linear interpolation: " + ", ".join(resampled)
    if base.size < axis.size:
        notice += (f"; {plural(axis.size - base.size, 'sample')} outside the common span "
                   "left out")
    return out, base, notice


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
