"""Synthetic rig logs from a "truth" rig: the data behind ``pvtool synth``.

A closed-loop *operator* (:class:`ExcitationOperator`) runs the recommended excitation of
``RIG_LOG_FORMAT.md`` on the :class:`~pvtool.identify.truth_plant.TruthPlant`:

* moving up: extension (v2 meter-in, v5 meter-out) or cross-port regeneration while
  extending (v2 with v3);
* moving down: retraction (v1 with v4) or regenerative lowering (v3 with v5);
* each segment (0.4..1.6 s) draws the two commands of its valve pair at random, one
  valve opened wide (swept over the valve range), the other restricting the motion
  (around and just above the deadband), held or swept linearly, with short all-closed
  holds in between.

The operator is a controller (CasADi SX, run at the log's sample rate) with three states:
the direction of motion, which it reverses when the boom reaches ``q_high`` or ``q_low``
(so it stays inside the stroke whatever the commands); a speed factor, low-pass
filtered, that throttles the restricting valve of the active pair when ``|qd|`` exceeds
a limit that shrinks near the reversal angles; and an anti-cavitation factor that
throttles the tank valves (v1, v5) when a chamber pressure falls towards the vapour
pressure. Commands change with 40 ms linear cross-fades between segments, as a hand on
a joystick would. This rig's valves are large for its cylinder, so the boom is fast
and, as on a real rig, chambers still cavitate now and then (a few % of the samples);
identification excludes those samples.

The logged signals get what a data acquisition adds
(:mod:`pvtool.identify.acquisition`): Gaussian noise and a zero offset on every pressure
channel, an angle quantised to the encoder's counts, sample-time jitter and a few
dropped samples; the commands are logged as held at each sampling instant (1 mV
resolution). The truth plant (:mod:`pvtool.identify.truth_plant`) adds friction, a
tank-pressure ripple and entrained air. The settings of both are the ``[synth.plant]``
and ``[synth.sensors]`` tables of the truth rig file (``data/truth.toml``).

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

from pvtool.control.base import Controller
from pvtool.fileio import atomic_path, output_set
from pvtool.identify.acquisition import SensorSpec, sensor_readings
from pvtool.identify.truth_plant import TruthParams, TruthPlant, TruthPlantParams, tank_pressure
from pvtool.identify.units import UNIT_FACTORS
from pvtool.model import ops
from pvtool.model.params import Rig
from pvtool.sim.engine import Engine, SimConfig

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
#: Substep of the truth simulation's RK4 integration, s.
SUBSTEP = 1.0e-4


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


@dataclass(frozen=True)
class LogSpec:
    """One synthetic log: file name, duration (s), payload (kg), sample rate (Hz), the
    valve pairs used (names of :data:`UP_PAIRS` / :data:`DOWN_PAIRS`), the column
    units written (pressure and angle units of ``RIG_LOG_FORMAT.md``), the starting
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


class ExcitationOperator(Controller):
    """Closed-loop operator running a precomputed excitation (see module docstring).

    Exogenous inputs per period: the five commands for moving up (``u1..u5``), the five
    for moving down (``d1..d5``), both in V, the index (0..4) of the restricting valve of
    each (``r_up``, ``r_down``), and the tank pressure ``Pt`` (Pa) that the
    :class:`TruthPlant` takes as its sixth input. State: direction (+1 up, -1 down) and
    the speed and guard factors in [0, 1]. Logs all three.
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
        return ([*u, w[12]], [direction, f, g],
                {"dir": direction, "speed_factor": f, "guard_factor": g})

    def exogenous(self, t: np.ndarray) -> np.ndarray:
        n = len(t)
        if n > self._exo.shape[1]:
            pad = np.repeat(self._exo[:, -1:], n - self._exo.shape[1], axis=1)
            return np.hstack([self._exo, pad])[:, :n]
        return self._exo[:, :n]

    def initial_state(self, y0: np.ndarray) -> np.ndarray:
        return np.array([1.0 if y0[0] < 0.0 else -1.0, 1.0, 1.0])


def excitation_schedule(rng: np.random.Generator, n: int, dt: float, spec: LogSpec,
                        v_max: float = 10.0) -> np.ndarray:
    """Up and down command schedules and their restricting valves, ``(12, n)``.

    Rows 0-4: commands for moving up, 5-9: for moving down (V); rows 10, 11: index of
    the restricting valve of each. Segments of 0.4..1.6 s each draw one up group and one
    down group (:data:`UP_PAIRS`, :data:`DOWN_PAIRS`); in each the restricting valve is
    held or swept between two levels in [1.5 V, 5.5 V] (around and just above the
    deadbands), the others are held at ``v_max`` (the group's fully open valves, and in
    :data:`FULL_OPEN_SHARE` of the segments a wide one) or swept between two levels in
    [1 V, v_max]; one segment in seven is an all-closed hold of 0.15..0.5 s. Commands
    cross-fade over 40 ms.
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
        for base, names, pairs in ((0, spec.up, UP_PAIRS), (5, spec.down, DOWN_PAIRS)):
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


def simulate_log(rig: Rig, truth: Rig, spec: LogSpec, rng: np.random.Generator, *,
                 sensors: SensorSpec | None = None, extra: TruthParams | None = None,
                 operator: OperatorParams | None = None) -> pd.DataFrame:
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
    sched = excitation_schedule(rng, n, dt, spec, v_max)
    Pt_true = tank_pressure(t, truth.supply.Pt, extra)
    ctrl = ExcitationOperator(np.vstack([sched, Pt_true[None, :]]), operator)
    plant = TruthPlant()
    pp = TruthPlantParams(truth, mL=spec.payload, extra=extra)
    substeps = max(1, int(round(dt / SUBSTEP)))
    # Fixed RK4 substeps of SUBSTEP s: the truth does not depend on a step heuristic.
    engine = Engine(plant, ctrl, pp, SimConfig(dt=dt, substeps=substeps, adaptive=False,
                                               chunk=1000))
    x0 = plant.initial_state(spec.q0, pp, P2=truth.supply.Pt + 2.0e5)
    frame = engine.run(x0, spec.duration, pp).frame
    return sensor_readings(frame, t, truth, extra, sensors, rng)


def _decimals(step: float) -> int:
    return max(0, int(math.ceil(-math.log10(step) - 1e-9)))


def log_csv_text(data: pd.DataFrame, spec: LogSpec, metadata: dict[str, str],
                 sensors: SensorSpec | None = None) -> str:
    """The CSV text of a rig log (``RIG_LOG_FORMAT.md``) from SI ``data``.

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
    validation), the sensor and truth-plant settings, and whether existing files are
    replaced."""

    seed: int = 0
    specs: Sequence[LogSpec] = DEFAULT_LOGS
    sensors: SensorSpec = field(default_factory=SensorSpec)
    extra: TruthParams = field(default_factory=TruthParams)
    force: bool = True


def synthesize_logs(rig: Rig, truth: Rig, out_dir: str | Path,
                    options: SynthSettings | None = None,
                    progress: Callable[[str], None] | None = None) -> list[Path]:
    """Write synthetic rig logs (gzip CSV, ``RIG_LOG_FORMAT.md``) made from ``truth``.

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
    data = simulate_log(rig, truth, spec, rng, sensors=sensors, extra=opt.extra)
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
