"""Reading and checking one run CSV of a matrix folder (what ``pvtool simulate --matrix``
writes): columns, numbers, time, mode ids, and a file cut mid-line (truncated)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pvtool.errors import InputError
from pvtool.sim.metrics import MODE_NAMES

#: Columns every run CSV must have (plant frame and controller logs used by the report).
REQUIRED_COLUMNS = ("t", "q", "qd", "P1", "P2", "Pp", "q_d", "qd_d", "z1", "mode", "Qs",
                    "Qv3", "E_supply", "E_ls_anticipated", "W_mech", "E_thr1", "E_thr2",
                    "E_thr3", "E_thr4", "E_thr5", "E_thr_check", "E_compw", "E_pot")


def _ends_mid_line(path: Path) -> bool:
    """Whether a non-empty file's last byte is not a newline (pvtool ends every line)."""
    with path.open("rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return False
        fh.seek(-1, 2)
        return fh.read(1) != b"\n"


def load_run_csv(path: Path) -> pd.DataFrame:
    """Read and check one run CSV (columns :data:`REQUIRED_COLUMNS`, SI units); a file
    that ends mid-line is refused as truncated."""
    try:
        if _ends_mid_line(path):
            raise InputError(f"{path}: the last line is incomplete (the file ends "
                             "mid-line); it looks truncated: rerun pvtool simulate --matrix")
        frame = pd.read_csv(path, comment="#")
    except FileNotFoundError as err:
        raise InputError(f"{path}: run file not found") from err
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from err
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"{path}: not a readable CSV ({msg})") from err
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(f"{path}: missing column {missing[0]!r}")
    if len(frame) < 2:
        raise InputError(f"{path}: needs at least 2 data rows, has {len(frame)}")
    for c in REQUIRED_COLUMNS:
        col = frame[c]
        if not pd.api.types.is_numeric_dtype(col) or pd.api.types.is_bool_dtype(col):
            num = pd.to_numeric(col, errors="coerce")
            bad = int(np.flatnonzero(num.isna().to_numpy())[0])
            raise InputError(f"{path}: column {c!r}, line {bad + 2}: not a number "
                             f"({str(col.iloc[bad])[:30]!r})")
        vals = col.to_numpy(dtype=float)
        nonfinite = np.flatnonzero(~np.isfinite(vals))
        if nonfinite.size:
            i = int(nonfinite[0])
            raise InputError(f"{path}: column {c!r}, line {i + 2}: not a finite number "
                             f"({float(vals[i])})")
    t = frame["t"].to_numpy(dtype=float)
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(f"{path}: column 't', line {i + 2}: time does not increase "
                         f"({t[i]:.6g} s after {t[i - 1]:.6g} s)")
    mode = frame["mode"].to_numpy(dtype=float)
    bad = np.flatnonzero((np.abs(mode - np.rint(mode)) > 1e-9) | (mode < 1)
                         | (mode > len(MODE_NAMES)))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{path}: column 'mode', line {i + 2}: {mode[i]!r} is not a mode "
                         f"id 1..{len(MODE_NAMES)}")
    return frame
