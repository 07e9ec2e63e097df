"""Figures of merit of one run, computed from its result frame (SI units).

Keys of :func:`run_metrics`: ``max_abs_z1``, ``rms_z1``, ``final_abs_z1`` (rad);
``max_P1``, ``max_P2`` (Pa); ``E_cp``, ``E_ls``, ``W_mech``, ``E_thr`` (J, whole run);
``duration`` (s).
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def run_metrics(frame: pd.DataFrame) -> dict[str, float]:
    """Tracking, pressure and energy figures of a run frame (see module docstring)."""
    out: dict[str, float] = {"duration": float(frame["t"].iloc[-1] - frame["t"].iloc[0])}
    if "z1" in frame:
        z1 = frame["z1"].to_numpy()
        out["max_abs_z1"] = float(np.max(np.abs(z1)))
        out["rms_z1"] = float(np.sqrt(np.mean(z1**2)))
        out["final_abs_z1"] = float(abs(z1[-1]))
    out["max_P1"] = float(frame["P1"].max())
    out["max_P2"] = float(frame["P2"].max())
    for k in ("E_cp", "E_ls", "W_mech", "E_thr"):
        out[k] = float(frame[k].iloc[-1] - frame[k].iloc[0])
    return out


def summary_line(label: str, m: dict[str, float], wall: float) -> str:
    """One-line human summary of :func:`run_metrics` output."""
    parts = [label]
    if "max_abs_z1" in m:
        parts.append(f"max|z1| = {m['max_abs_z1'] * 1e3:.3g} mrad, "
                     f"final |z1| = {m['final_abs_z1'] * 1e3:.3g} mrad")
    parts.append(f"E_cp = {m['E_cp'] / 1e3:.3g} kJ, E_ls = {m['E_ls'] / 1e3:.3g} kJ")
    rtf = m["duration"] / wall if wall > 0 else float("inf")
    parts.append(f"{m['duration']:.3g} s simulated in {wall:.3g} s ({rtf:.0f}x real time)")
    return "; ".join(parts)
