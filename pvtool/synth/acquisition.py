"""What the data acquisition of a rig records: the sensor side of ``pvtool synth``.

:class:`SensorSpec` holds the transducer noise and offsets, the encoder resolution, the
sample-time jitter and the dropped samples; :func:`sensor_readings` turns a simulated
run into the rows a logger writes. :func:`load_synth_effects` reads these settings and
those of the truth plant (:class:`~pvtool.synth.truth_plant.TruthParams`) from the
``[synth.sensors]`` and ``[synth.plant]`` tables of a truth rig file (``data/truth.toml``
documents every key; a key left out takes the dataclass default).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pvtool.errors import InputError
from pvtool.model.params import Rig
from pvtool.synth.truth_plant import TruthParams, tank_pressure
from pvtool.tomlfile import read_toml


@dataclass(frozen=True)
class SensorSpec:
    """What the logged signals get (defaults: the ``[synth.sensors]`` table of
    ``data/truth.toml``).

    Attributes
    ----------
    pressure_noise : float
        Standard deviation of the Gaussian noise on every pressure channel, Pa.
    encoder_counts : int
        Encoder counts per revolution (the angle is quantised to 2 pi / counts).
    command_resolution, pressure_resolution : float
        Resolution the numbers are written with (V, Pa).
    offset_P1, offset_P2, offset_Ps, offset_Pt : float
        Zero offset of each pressure transducer, Pa (added to what it reads).
    time_jitter : float
        Standard deviation of the sample-time jitter, s (each sample taken at
        ``k dt + e``, ``e`` clipped to +-0.2 dt; the time column shows the instants).
    time_resolution : float
        Resolution the time column is written with, s.
    dropped_per_minute : float
        Single samples the acquisition drops per minute of log on average (missing
        rows, so a time step of two sample times), at random instants.
    """

    pressure_noise: float = 3.0e3
    encoder_counts: int = 2**16
    command_resolution: float = 1.0e-3
    pressure_resolution: float = 100.0
    offset_P1: float = 2.0e3
    offset_P2: float = 1.5e3
    offset_Ps: float = 1.0e3
    offset_Pt: float = 0.0
    time_jitter: float = 2.0e-5
    time_resolution: float = 1.0e-6
    dropped_per_minute: float = 6.0


#: No sample is dropped this close to either end of a log, s.
DROP_MARGIN_S = 0.5

#: The allowed range of each key of ``[synth.plant]`` (:class:`TruthParams`) and
#: ``[synth.sensors]`` (:class:`SensorSpec`), both ends included: what a rig and its data
#: acquisition can have. Beyond it a log is no use (a resolution of 0, a billion drops a
#: minute), and some values never finish: the drops are drawn one at a time.
RANGES: dict[str, tuple[float, float]] = {
    "Fc": (0.0, 1.0e5), "v_eps": (1.0e-6, 1.0), "alpha0": (0.0, 0.5), "n_air": (1.0, 1.4),
    "P_atm": (5.0e4, 1.5e5), "Pt_ripple": (0.0, 1.0e6), "ripple_hz": (0.0, 500.0),
    "pressure_noise": (0.0, 1.0e6), "encoder_counts": (16, 2**31),
    "command_resolution": (1.0e-6, 1.0), "pressure_resolution": (1.0e-3, 1.0e5),
    **{f"offset_{c}": (-1.0e6, 1.0e6) for c in ("P1", "P2", "Ps", "Pt")},
    "time_jitter": (0.0, 1.0e-2), "time_resolution": (1.0e-9, 1.0e-4),
    "dropped_per_minute": (0.0, 600.0),
}


def sensor_readings(frame: pd.DataFrame, t: np.ndarray, truth: Rig, extra: TruthParams,
                    sensors: SensorSpec, rng: np.random.Generator) -> pd.DataFrame:
    """What the acquisition records of a simulated ``frame`` (rows at the times ``t``, s).

    Each sample is taken at ``t + e`` (jitter ``e``, see :class:`SensorSpec`): the angle
    and the chamber pressures interpolated there (linear), the tank pressure evaluated
    there; the commands as the controller sent them for that control period (logged by
    the controller, not sampled); then the angle is
    quantised and the pressures get their transducer offsets and noise; finally
    single samples are removed (:func:`dropped_samples`). Jitter, noise and drops draw
    from their own streams spawned from ``rng``, so the first seconds of a log do not
    depend on its duration. SI units, columns as :func:`~pvtool.synth.logs.simulate_log`.
    """
    n, dt = len(t), float(t[1] - t[0])
    jitter_rng, noise_rng, drop_rng = rng.spawn(3)
    e = np.clip(sensors.time_jitter * jitter_rng.standard_normal(n), -0.2 * dt, 0.2 * dt)
    e[0] = max(e[0], 0.0)
    ts = t + e
    res_q = 2.0 * np.pi / sensors.encoder_counts

    def read(p: np.ndarray, offset: float) -> np.ndarray:
        return p + offset + sensors.pressure_noise * noise_rng.standard_normal(p.shape)

    def at(name: str) -> np.ndarray:
        return np.interp(ts, t, frame[name].to_numpy())

    out = {
        "t": ts,
        "q2": np.round(at("q") / res_q) * res_q,
        "P1": read(at("P1"), sensors.offset_P1),
        "P2": read(at("P2"), sensors.offset_P2),
        "Ps": read(np.full(n, truth.supply.Ps), sensors.offset_Ps),
        "Pt": read(tank_pressure(ts, truth.supply.Pt, extra), sensors.offset_Pt),
    }
    for i in range(1, 6):
        out[f"v{i}"] = frame[f"v{i}"].to_numpy()
    drop = dropped_samples(n, dt, sensors.dropped_per_minute, drop_rng)
    return pd.DataFrame(out).drop(index=drop).reset_index(drop=True)


def dropped_samples(n: int, dt: float, per_minute: float, rng: np.random.Generator
                    ) -> np.ndarray:
    """Rows (of ``n`` at ``dt`` s) the acquisition drops: a Poisson process of
    ``per_minute`` drops per minute, none in the first and last :data:`DROP_MARGIN_S`,
    at most one in a row (no two adjacent)."""
    if per_minute <= 0.0:
        return np.zeros(0, dtype=int)
    times, t = [], DROP_MARGIN_S
    while True:
        t += rng.exponential(60.0 / per_minute)
        if t > n * dt - DROP_MARGIN_S:
            break
        times.append(t)
    rows = np.unique(np.round(np.asarray(times) / dt).astype(int))
    return rows[np.concatenate([[True], np.diff(rows) > 1])] if rows.size else rows


def _settings(cls: type, table: Any, src: str, prefix: str) -> Any:
    """``cls`` from a TOML table: known keys only, finite numbers (integers where the
    field is an int) within :data:`RANGES`, the defaults for the keys left out."""
    if not isinstance(table, dict):
        raise InputError(f"{src}: [{prefix}] must be a table")
    kinds = {f.name: f.type for f in fields(cls)}
    unknown = sorted(set(table) - set(kinds))
    if unknown:
        raise InputError(f"{src}: unknown key {prefix}.{unknown[0]} (expected one of "
                         f"{', '.join(kinds)})")
    kwargs: dict[str, Any] = {}
    for name, value in table.items():
        want_int = kinds[name] == "int"
        ok = (isinstance(value, int) if want_int else isinstance(value, int | float)) \
            and not isinstance(value, bool) and np.isfinite(value)
        if not ok:
            what = "an integer" if want_int else "a finite number"
            raise InputError(f"{src}: {prefix}.{name} must be {what}, got {value!r}")
        lo, hi = RANGES[name]
        if not lo <= value <= hi:
            raise InputError(f"{src}: {prefix}.{name} = {value!r} is out of its range "
                             f"{lo:g} ... {hi:g} (data/truth.toml documents the keys)")
        kwargs[name] = int(value) if want_int else float(value)
    return cls(**kwargs)


def load_synth_effects(path: str | Path) -> tuple[TruthParams, SensorSpec]:
    """The truth-plant and sensor settings of a truth rig file (its ``[synth.plant]`` and
    ``[synth.sensors]`` tables; defaults where the file has none).

    Raises
    ------
    InputError
        One line naming the file and the key (unknown key or table, not a number).
    """
    src = str(path)
    synth = read_toml(path).get("synth", {})
    if not isinstance(synth, dict):
        raise InputError(f"{src}: [synth] must be a table")
    unknown = sorted(set(synth) - {"plant", "sensors"})
    if unknown:
        raise InputError(f"{src}: unknown table [synth.{unknown[0]}] (expected "
                         "[synth.plant], [synth.sensors])")
    plant = _settings(TruthParams, synth.get("plant", {}), src, "synth.plant")
    sensors = _settings(SensorSpec, synth.get("sensors", {}), src, "synth.sensors")
    for name in _POSITIVE_SENSORS:
        if getattr(sensors, name) <= 0:
            raise InputError(f"{src}: synth.sensors.{name} = {getattr(sensors, name)} must "
                             "be > 0 (a resolution: counts per revolution, or a step)")
    for name in ("pressure_noise", "time_jitter", "dropped_per_minute"):
        if getattr(sensors, name) < 0:
            raise InputError(f"{src}: synth.sensors.{name} = {getattr(sensors, name)} must "
                             "be >= 0 (0: none)")
    return plant, sensors


#: Sensor settings that are divided by (resolutions): > 0.
_POSITIVE_SENSORS = ("encoder_counts", "command_resolution", "pressure_resolution",
                     "time_resolution")
