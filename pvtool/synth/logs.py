"""Synthetic rig logs from a "truth" rig: the data behind ``pvtool synth``.

The excitation operator (:mod:`pvtool.synth.operator`) runs the recommended excitation on
the truth plant (:mod:`pvtool.synth.truth_plant`: the rig of the truth file with friction,
a tank-pressure ripple and entrained air), simulated by the engine with fixed RK4
substeps (:attr:`SynthSettings.substep`). This rig's valves are large for its cylinder, so the boom
is fast and, as on a real rig, chambers still cavitate now and then (a few % of the
samples); identification excludes those samples.

The logged signals get what a data acquisition adds (:mod:`pvtool.synth.acquisition`):
Gaussian noise and a zero offset on every pressure channel, an angle quantised to the
encoder's counts, sample-time jitter and a few dropped samples; the commands are logged
as held at each sampling instant (1 mV resolution). The settings of the truth plant and
the acquisition are the ``[synth.plant]`` and ``[synth.sensors]`` tables of the truth rig
file (``data/truth.toml``).

Everything is seeded (:class:`numpy.random.Generator` from the seed and the CRC-32 of the
log's file name) and the gzip files carry no time stamp, so a seed gives byte-identical
files, each log independent of the others.
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pvtool.fileio import atomic_path, output_set
from pvtool.identify.readers.units import UNIT_FACTORS
from pvtool.model.params import Rig
from pvtool.sim.engine import Engine, SimConfig
from pvtool.synth.acquisition import SensorSpec, sensor_readings
from pvtool.synth.operator import ExcitationOperator, OperatorParams, excitation_schedule
from pvtool.synth.truth_plant import TruthParams, TruthPlant, TruthPlantParams, tank_pressure


@dataclass(frozen=True)
class LogSpec:
    """One synthetic log: file name, duration (s), payload (kg), sample rate (Hz), the
    valve groups used (names of :data:`~pvtool.synth.operator.UP_PAIRS` /
    :data:`~pvtool.synth.operator.DOWN_PAIRS`), the column
    units written (pressure and angle units of docs/rig-logs.md), the starting
    angle (rad) and whether the ``payload_kg`` metadata line is written."""

    name: str
    duration: float
    payload: float
    rate: float = 1000.0
    up: tuple[str, ...] = ("extend", "regen_extend", "bleed_extend")
    down: tuple[str, ...] = ("retract", "regen_lower")
    pressure_unit: str = "Pa"
    angle_unit: str = "rad"
    q0: float = -0.3
    write_payload: bool = True


#: The bundled logs: two identification logs (empty, 25 kg) and a held-out validation log.
DEFAULT_LOGS = (
    LogSpec("ident_1.csv.gz", 50.0, 0.0, pressure_unit="bar"),
    LogSpec("ident_2.csv.gz", 50.0, 25.0, angle_unit="deg", q0=0.1),
    LogSpec("validation.csv.gz", 30.0, 10.0, pressure_unit="bar", q0=-0.1),
)


def simulate_log(rig: Rig, truth: Rig, spec: LogSpec, rng: np.random.Generator, *,
                 sensors: SensorSpec | None = None, extra: TruthParams | None = None,
                 operator: OperatorParams | None = None, substep: float = 1.0e-4
                 ) -> pd.DataFrame:
    """Run the operator on the truth plant and return the logged signals in SI units.

    Parameters
    ----------
    rig : the nominal rig (what the operator knows: its valve range)
    truth : the truth rig that is simulated
    spec : the log to make
    rng : random generator for the schedule and the sensor noise
    sensors, extra, operator : sensor, truth-plant and operator settings (defaults)

    Returns
    -------
    DataFrame with columns t (s), q2 (rad), P1, P2, Ps, Pt (Pa gauge), v1..v5 (V), as
    :func:`sensor_readings` records them (jittered times, a few rows dropped).
    """
    sensors = sensors or SensorSpec()
    extra = extra or TruthParams()
    dt = 1.0 / spec.rate
    operator = dataclasses.replace(operator or OperatorParams(), dt=dt)
    n = int(round(spec.duration / dt))
    t = np.arange(n) * dt
    v_max = min(v.v_max for v in rig.valves)
    sched = excitation_schedule(rng, n, dt, spec.up, spec.down, v_max)
    Pt_true = tank_pressure(t, truth.supply.Pt, extra)
    ctrl = ExcitationOperator(np.vstack([sched, Pt_true[None, :]]), operator)
    plant = TruthPlant()
    pp = TruthPlantParams(truth, mL=spec.payload, extra=extra)
    substeps = max(1, int(round(dt / substep)))
    # Fixed RK4 substeps: the truth does not depend on a step heuristic.
    engine = Engine(plant, ctrl, pp, SimConfig(dt=dt, substeps=substeps, adaptive=False,
                                               chunk=1000))
    x0 = plant.initial_state(spec.q0, pp, P2=truth.supply.Pt + 2.0e5)
    frame = engine.run(x0, spec.duration, pp).frame
    return sensor_readings(frame, t, truth, extra, sensors, rng)


def _decimals(step: float) -> int:
    return max(0, int(math.ceil(-math.log10(step) - 1e-9)))


def log_csv_text(data: pd.DataFrame, spec: LogSpec, metadata: dict[str, str],
                 sensors: SensorSpec | None = None) -> str:
    """The CSV text of a rig log (docs/rig-logs.md) from SI ``data``.

    Pressures are written in ``spec.pressure_unit``, the angle in ``spec.angle_unit``;
    every number with as many decimals as the sensor resolution needs.
    """
    sensors = sensors or SensorSpec()
    pf = UNIT_FACTORS["pressure"][spec.pressure_unit]
    af = UNIT_FACTORS["angle"][spec.angle_unit]
    dq = 2.0 * np.pi / sensors.encoder_counts / af
    cols: dict[str, tuple[str, np.ndarray, int]] = {
        "t": ("t", data["t"].to_numpy(), _decimals(sensors.time_resolution)),
        "q2": (f"q2[{spec.angle_unit}]", data["q2"].to_numpy() / af, _decimals(dq) + 2),
    }
    pdec = _decimals(sensors.pressure_resolution / pf)
    for c in ("P1", "P2", "Ps", "Pt"):
        cols[c] = (f"{c}[{spec.pressure_unit}]", data[c].to_numpy() / pf, pdec)
    for i in range(1, 6):
        cols[f"v{i}"] = (f"v{i}", data[f"v{i}"].to_numpy(), _decimals(sensors.command_resolution))
    lines = [f"# {k} = {v}" for k, v in metadata.items()]
    lines.append(",".join(name for name, _, _ in cols.values()))
    body = np.column_stack([np.round(v, d) for _, v, d in cols.values()])
    fmt = ",".join(f"%.{d}f" for _, _, d in cols.values())
    buf = io.StringIO()
    np.savetxt(buf, body, fmt=fmt, delimiter=",")
    text = buf.getvalue().replace("-0.000,", "0.000,")
    return "\n".join(lines) + "\n" + text


def write_gzip_to(path: Path, text: str) -> None:
    """Write ``text`` gzip-compressed into ``path``, without a time stamp (reproducible)."""
    with open(path, "wb") as raw, \
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as gz:
        gz.write(text.encode("utf-8"))


def write_gzip_text(path: Path, text: str, *, force: bool = True) -> None:
    """Write ``text`` gzip-compressed, atomically, without a time stamp (reproducible)."""
    with atomic_path(path, force=force) as tmp:
        write_gzip_to(tmp, text)


@dataclass(frozen=True)
class SynthSettings:
    """What :func:`synthesize_logs` writes: the seed of the excitation and the noise (the
    same seed gives identical files), the logs (:data:`DEFAULT_LOGS`: ident_1, ident_2,
    validation), the sensor and truth-plant settings, whether existing files are
    replaced and the substep (s) of the truth simulation's fixed-step RK4."""

    seed: int = 0
    specs: Sequence[LogSpec] = DEFAULT_LOGS
    sensors: SensorSpec = field(default_factory=SensorSpec)
    extra: TruthParams = field(default_factory=TruthParams)
    force: bool = True
    substep: float = 1.0e-4


def synthesize_logs(rig: Rig, truth: Rig, out_dir: str | Path,
                    options: SynthSettings | None = None,
                    progress: Callable[[str], None] | None = None) -> list[Path]:
    """Write synthetic rig logs (gzip CSV, docs/rig-logs.md) made from ``truth``.

    Parameters
    ----------
    rig : Rig
        Nominal rig (the operator's knowledge).
    truth : Rig
        Rig that is simulated (e.g. ``data/truth.toml``).
    out_dir : path
        Folder of the logs (created).
    options : SynthSettings, optional
        Seed, logs, sensor and truth-plant settings, overwriting (defaults of
        :class:`SynthSettings`).
    progress : callable, optional
        Called as ``progress(file name)`` after each log.

    Returns
    -------
    list of Path
        The paths written, in the order of ``options.specs``.
    """
    opt = options or SynthSettings()
    out_dir = Path(out_dir)
    paths = []
    with output_set(force=opt.force) as outs:  # all logs renamed at the end, or none
        for spec in opt.specs:
            _synth_one(rig, truth, spec, opt, outs.stage(out_dir / spec.name))
            paths.append(out_dir / spec.name)
            if progress is not None:
                progress(spec.name)
    return paths


def _synth_one(rig: Rig, truth: Rig, spec: LogSpec, opt: SynthSettings, tmp: Path) -> None:
    """Simulate the log ``spec`` and write it gzip-compressed into ``tmp``."""
    seed, sensors = opt.seed, opt.sensors
    rng = np.random.default_rng([int(seed), zlib.crc32(spec.name.encode("utf-8"))])
    data = simulate_log(rig, truth, spec, rng, sensors=sensors, extra=opt.extra,
                        substep=opt.substep)
    meta = {"rig": f"{truth.name} (synthetic)"}
    if spec.write_payload:
        meta["payload_kg"] = f"{spec.payload:g}"
    meta["note"] = (f"pvtool synth seed {seed}: {spec.duration:g} s at {spec.rate:g} Hz, "
                    f"pairs up {'+'.join(spec.up)}, down {'+'.join(spec.down)}; noise "
                    f"{sensors.pressure_noise:g} Pa, encoder {sensors.encoder_counts} "
                    f"counts/rev, time jitter {sensors.time_jitter:g} s, "
                    f"{sensors.dropped_per_minute:g} dropped samples/min; air "
                    f"{opt.extra.alpha0:g} by volume at 1 atm")
    write_gzip_to(tmp, log_csv_text(data, spec, meta, sensors))
