"""Compile once per rig structure (identification's stage-2 pressure model): build
:class:`~pvtool.identify.estimation.pressure_model.PressureModel` for the median sample steps of
the bundled logs ident_1 and ident_2 (0.001000000000000112 and 0.0010000000000012221 s)
one after the other in a fresh compile cache, and print the time and how each of its
three libraries was made ready (compiled or cached). The substep is an input of the
generated code, so the second is a cache hit; before, it compiled all three again.

Usage: python benchmarks/bench_pressure_model.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        os.environ["PVTOOL_CACHE_DIR"] = cache
        from pvtool.identify.estimation.pressure_model import PressureModel
        from pvtool.identify.settings import OutputErrorSettings
        from pvtool.model.rigfile import load_rig

        rig = load_rig(ROOT / "data" / "rig.toml")
        for dt in (0.001000000000000112, 0.0010000000000012221):
            t0 = time.perf_counter()
            pm = PressureModel(rig, dt, OutputErrorSettings())
            wall = time.perf_counter() - t0
            how = ", ".join(f"{k} {v.mode} {v.seconds:.1f} s" for k, v in pm.compile_info.items())
            print(f"dt = {dt!r} s: {wall:.1f} s ({how})")


if __name__ == "__main__":
    main()
