"""Columns of a simulation result frame (one row per control period, at its start).

======================  ===========================================================
column                  meaning (SI units)
======================  ===========================================================
t                       time, s
q, qd                   boom angle (rad) and velocity (rad/s)
P1, P2                  head and rod chamber pressures, Pa
v1..v5                  valve commands after clipping, V (conventional plant: the
                        equivalent cartridge commands of the spool command ``u``)
u, xs                   conventional plant only: spool command and spool opening, V
P_cmd                   the controller's pump pressure command, Pa (a plant input after
                        the valve commands; the load-sensing pump follows it, the
                        constant supply ignores it; 0: no command)
x1..x5                  valve openings, V (conventional: equivalent openings)
x_L, xp                 cylinder displacement (m) and dx_L/dq (m/rad)
V1, V2                  chamber volumes, m^3
Qv1..Qv5                valve flows in their positive directions, m^3/s
Qc1, Qc2                make-up flows of the anti-cavitation check valves from tank
                        into the head / rod chamber, m^3/s (zero above cracking)
Q1, Q2                  net flow into the head / out of the rod chamber, m^3/s: Eq. (4)
                        with the make-up flows, Q1 = Qv2 - Qv1 - Qv3 + Qc1,
                        Q2 = -Qv3 - Qv4 + Qv5 - Qc2
Qs                      supply flow Qv2 + Qv4, m^3/s (the pump's flow)
Pp                      pump pressure, Pa: Ps for the constant supply, the load-sensing
                        pump's pressure state otherwise
P_fed, P_ref            load-sense pressure (highest fed chamber, Pt when none) and the
                        load-sensing pump's reference pressure, Pa: the higher of P_cmd
                        and P_fed + margin, within standby and relief
P_LS                    pressure of the paper's anticipated load-sensing figure (fed
                        chamber + margin, at most Ps), Pa
P_supply                supply power (Pp - Pt) Qs, W
P_ls_anticipated        the paper's anticipated load-sensing power (P_LS - Pt) Qs, W
P_mech, P_thr           mechanical power PL x' qd and throttling loss of the valves and
                        the check valves, W
P_comp                  power stored in the fluid (P1 V1 dP1 + P2 V2 dP2) / beta, W
qdd, dP1, dP2           rad/s^2, Pa/s
mL, T_dist              the plant's payload (kg) and disturbance torque (N m, positive
                        raising the boom) in the period: the plant inputs of the run's
                        schedules (:mod:`pvtool.sim.schedule`), unknown to the controller
E_pot                   potential energy of boom and payload, J
E_supply                supply energy since t = 0, J
E_ls_anticipated        the paper's anticipated load-sensing energy since t = 0, J
W_mech                  mechanical work on the load since t = 0, J
E_thr1..E_thr5          throttling loss of each valve since t = 0, J
E_thr_check             throttling loss of the anti-cavitation check valves, J
E_thr                   their sum, J
E_compw                 compression work int P_comp dt since t = 0, J
Vin1, Vin2              integrals of Q1 and Q2 since t = 0, m^3
E_tank                  Pt (Vin1 - Vin2), J: the tank pressure's share of the chambers'
                        work on their net inflow Q1 - Q2 (the term that closes the energy
                        balance when Pt is not 0; zero with Pt = 0)
E_comp                  stored compression energy (V1 P1^2 + V2 P2^2)/(2 beta), J
(controller logs)       whatever the controller logs (mode, q_d, z1, estimates, ...)
n_sub                   RK4 substeps used in the period (compiled engine only)
======================  ===========================================================
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from pvtool.codegen.compile import CompileInfo
from pvtool.model.plant import QUADRATURES, PlantParams, compression_energy
from pvtool.model.valves import spool_openings
from pvtool.sim.csvformat import format_rows

#: The throttling-loss quadratures, one per valve and the check valves' (J).
THROTTLING = ("E_thr1", "E_thr2", "E_thr3", "E_thr4", "E_thr5", "E_thr_check")

SIGNALS = (
    "x_L", "xp", "V1", "V2", "x1", "x2", "x3", "x4", "x5",
    "Qv1", "Qv2", "Qv3", "Qv4", "Qv5", "Qc1", "Qc2", "Q1", "Q2", "Qs", "P_fed", "P_ref",
    "P_LS", "P_supply", "P_ls_anticipated", "P_mech", "P_thr", "P_comp", "qdd", "dP1", "dP2",
    "mL", "T_dist", "E_pot",
)


if TYPE_CHECKING:
    import pandas as pd

    #: A run's time series: its frame, or its columns as :func:`assemble_columns` gives
    #: them (what the metrics accept: a sweep skips building the frame).
    Columns: TypeAlias = pd.DataFrame | Mapping[str, np.ndarray]
else:
    # pandas is imported where a frame is built or written, not here: a sweep worker
    # never builds one (its import of pvtool.sweep.run: 1.15 s with pandas, 0.48 s)
    Columns = Mapping


def column(data: Columns, name: str) -> np.ndarray:
    """Column ``name`` of a frame or of a mapping of columns, as an array."""
    return np.asarray(data[name])


#: Columns computed from others by :func:`assemble_columns`: the signals each needs
#: (the plant state, the commands and the quadratures are always logged).
_DERIVED = {"E_comp": ("V1", "V2")}


@dataclass(frozen=True)
class LogRows:
    """What the rows of an engine log matrix hold after the plant state and the clipped
    commands: these plant signals (of :data:`SIGNALS`, in its order), these controller
    logs (in the controller's ``log_names`` order), then the RK4 substep count if
    ``n_sub``."""

    signals: tuple[str, ...]
    controller: tuple[str, ...]
    n_sub: bool = False

    @classmethod
    def keeping(cls, log_names: tuple[str, ...], columns: Collection[str] | None = None,
                n_sub: bool = True) -> LogRows:
        """Every signal and controller log (``columns`` None), or those a frame of only
        ``columns`` needs: an engine that logs no more computes no more."""
        if columns is None:
            return cls(SIGNALS, tuple(log_names), n_sub)
        need = set(columns).union(*(_DERIVED.get(c, ()) for c in columns))
        return cls(tuple(k for k in SIGNALS if k in need),
                   tuple(k for k in log_names if k in need), n_sub and "n_sub" in need)


def assemble_columns(t: np.ndarray, L: np.ndarray, plant, rows: LogRows,
                     plant_params: PlantParams,
                     columns: Collection[str] | None = None) -> dict[str, np.ndarray]:
    """The frame's columns (name -> one value per period, in the frame's order) from
    the engine log matrix ``L`` (rows: plant state, clipped commands, then as ``rows``
    says; one column per period); only the ``columns`` that it has, in their usual
    order and each contiguous in memory, when given (a sweep keeps what its metrics
    read, several times each)."""
    names = plant.state_names
    n_x, n_u = len(names), plant.n_u
    X = L[:n_x]
    U = L[n_x:n_x + n_u]
    S = L[n_x + n_u:n_x + n_u + len(rows.signals)]
    C = L[n_x + n_u + len(rows.signals):]
    cols: dict[str, np.ndarray] = {"t": t}
    for k in ("q", "qd", "P1", "P2", "Pp"):
        cols[k] = X[names.index(k)]
    if plant.kind == "conventional":
        u = U[0]
        for i, v in enumerate(spool_openings(u)):
            cols[f"v{i + 1}"] = v
        cols["u"] = u
        cols["xs"] = X[names.index("xs")]
    else:
        for i in range(5):
            cols[f"v{i + 1}"] = U[i]
    cols["P_cmd"] = U[plant.i_Pcmd]
    for i, k in enumerate(rows.signals):
        cols[k] = S[i]
    for k in QUADRATURES:
        cols[k] = X[names.index(k)]
    if columns is None or "E_thr" in columns:  # a sweep's frame has no use for it
        cols["E_thr"] = sum(cols[k] for k in THROTTLING)
    Pt = plant_params.rig.supply.Pt
    cols["E_tank"] = Pt * (cols["Vin1"] - cols["Vin2"])
    if "V1" in cols:
        cols["E_comp"] = compression_energy(cols["P1"], cols["P2"], cols["V1"], cols["V2"],
                                            plant_params.rig.fluid.beta)
    for i, k in enumerate(rows.controller):
        cols[k] = C[i]
    if rows.n_sub:
        cols["n_sub"] = C[len(rows.controller)]
    if columns is not None:
        cols = {k: np.ascontiguousarray(v) for k, v in cols.items() if k in columns}
    return cols


def columns_frame(cols: dict[str, np.ndarray]) -> pd.DataFrame:
    """The frame of :func:`assemble_columns`' columns."""
    import pandas as pd

    # one float block built at once (pandas would stack ~110 separate columns)
    return pd.DataFrame(np.vstack(list(cols.values())).T, columns=list(cols))


def comment_text(line: str) -> str:
    r"""``line`` as the text of one ``# `` comment line: a backslash and the control
    characters (a newline or carriage return in a quoted path would end the comment and
    start a data line) escaped as ``\\``, ``\n``, ``\r``, ``\t`` and ``\xNN``."""
    out = []
    for ch in line:
        if ch == "\\":
            out.append("\\\\")
        elif ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or 0x7F <= ord(ch) < 0xA0 or ch in "\u2028\u2029":
            out.append(f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return "".join(out)


_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def write_frame_csv(frame: pd.DataFrame, path, comments: tuple[str, ...] = ()) -> None:
    """Write ``frame`` as CSV with numbers in ``%.10g`` (several times faster than pandas),
    after ``comments`` written as ``# `` lines (read back with ``comment="#"``; each
    escaped by :func:`comment_text`, so it stays one line).

    Writes straight to ``path``; callers wrap it in :func:`pvtool.fileio.atomic_path`.
    The float columns are formatted in C++ where a compiler is available
    (:mod:`pvtool.sim.csvformat`, the same bytes), the others in Python.
    """
    cols = list(frame.columns)
    with open(path, "wb") as fh:
        fh.writelines((f"# {comment_text(line)}".rstrip() + "\n").encode()
                      for line in comments)
        fh.write((",".join(cols) + "\n").encode())
        fh.writelines(_body(frame) if len(frame) else [b"\n"])


def _body(frame: pd.DataFrame) -> list[bytes]:
    """The rows of a non-empty ``frame`` as CSV text, each ended by a newline: runs of
    float columns by :func:`~pvtool.sim.csvformat.format_rows`, other columns (and all
    without the C++ formatter) with ``%.10g`` or ``%s`` in Python. When the floats come
    first and the others after them (a run CSV's ``mode_name``), the others' text is
    handed to the C++ formatter as each row's end."""
    cols = list(frame.columns)
    is_float = [frame[c].dtype == np.float64 for c in cols]
    groups = [[c for c, _ in group] for _, group in
              itertools.groupby(zip(cols, is_float, strict=True), key=lambda g: g[1])]
    done: dict[int, list[str]] = {}  # the text of a group already formatted
    if is_float[0] and len(groups) == 2:
        done[1] = _python_rows(frame, groups[1])
        blocks = format_rows(frame[groups[0]].to_numpy(), [("," + r).encode() for r in done[1]])
        if blocks is not None:
            return blocks
    parts: list[list[str]] = []
    for k, names in enumerate(groups):
        blocks = format_rows(frame[names].to_numpy()) if is_float[cols.index(names[0])] \
            else None
        if blocks is not None and len(names) == len(cols):
            return blocks
        if blocks is not None:
            parts.append(b"".join(blocks).decode().split("\n")[:-1])
            continue
        parts.append(done[k] if k in done else _python_rows(frame, names))
    return [("\n".join(map(",".join, zip(*parts, strict=True))) + "\n").encode()]


def _python_rows(frame: pd.DataFrame, names: list[str]) -> list[str]:
    """The columns ``names`` of ``frame`` as CSV text per row (no newline), numbers in
    ``%.10g``, the others in ``%s``."""
    import pandas as pd

    fmt = ",".join("%.10g" if pd.api.types.is_numeric_dtype(frame[c]) else "%s"
                   for c in names)
    return [fmt % row for row in
            zip(*[frame[c].to_numpy().tolist() for c in names], strict=True)]


@dataclass
class SimRun:
    """Result of a run: its time series as columns (name -> one value per control
    period, see the module docstring), the timings (s) and notes; :attr:`frame` is the
    columns as a frame, built when first read (a sweep's metrics read the columns)."""

    columns: dict[str, np.ndarray]
    compile: CompileInfo
    wall_time: float
    notes: list[str] = field(default_factory=list)

    @functools.cached_property
    def frame(self) -> pd.DataFrame:
        """The time-series frame (:func:`columns_frame`)."""
        return columns_frame(self.columns)
