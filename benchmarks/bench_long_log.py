"""Benchmark: time and peak memory of identification against the log length
(docs/identification.md, "Long logs").

Usage::

    python benchmarks/bench_long_log.py [SECONDS ...]   # default: 50 100 200

Each log is data/logs/ident_1.csv.gz repeated (its time stamps continued) to the given
length, so the excitation per second is that of the bundled log; the joins are steps
in the signals, each after a gap of ``JOIN_GAP`` missing samples in the time stamps (a
recording resumed), so that identification leaves the samples around them out of the
fits as at a dropped sample (without the gap, the steps' huge pressure rates at low
pressure drove stage 1's entrained air to 0.058). Each length runs in a fresh
process (the log written before by the parent); the peak resident memory of every stage
is sampled from /proc every 20 ms, and the memory per sample is the peak above the
process's memory after its imports. Wall and CPU time (the process's, all threads) are
both printed: on a shared machine the wall time depends on the load (printed too).
"""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Missing samples between two copies of the log.
JOIN_GAP = 5


def tiled_log(seconds: float, out: Path) -> Path:
    """ident_1 repeated to ``seconds`` s, written as a plain CSV."""
    lines = gzip.decompress((ROOT / "data/logs/ident_1.csv.gz").read_bytes()).decode()
    lines = lines.splitlines()
    head = [ln for ln in lines if ln.startswith("#")] + [lines[len(
        [ln for ln in lines if ln.startswith("#")])]]
    rows = [ln.split(",", 1) for ln in lines[len(head):]]
    dt = round(float(rows[-1][0]) - float(rows[0][0]), 3) / (len(rows) - 1)  # the median step
    n = int(round(seconds / dt))
    # each copy starts after a gap of JOIN_GAP samples, as a recording resumed: the
    # reader leaves the samples around it out of the fits, as at a dropped sample
    body = [f"{(k + JOIN_GAP * (k // len(rows))) * dt:.4f},{rows[k % len(rows)][1]}"
            for k in range(n)]
    out.write_text("\n".join(head + body) + "\n")
    return out


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 1e6


def one(seconds: float, log: Path) -> dict:
    """Identify the tiled log ``log`` (``seconds`` s) in this process; stage times and
    peaks."""
    from pvtool.identify.pipeline import identify
    from pvtool.model.rigfile import load_rig

    rig = load_rig(ROOT / "data/rig.toml")
    n_samples = sum(1 for ln in log.open() if ln[:1].isdigit() or ln[:1] == "-")
    peaks: list[tuple[str, float, float]] = []
    base = rss_mb()  # after the imports, before reading the log
    state = {"peak": base, "t": time.perf_counter(), "cpu": time.process_time(), "run": True}

    def sample() -> None:
        while state["run"]:
            state["peak"] = max(state["peak"], rss_mb())
            time.sleep(0.02)

    def step(label: str) -> None:
        now, cpu = time.perf_counter(), time.process_time()
        peaks.append((label, now - state["t"], cpu - state["cpu"],
                      max(state["peak"], rss_mb())))
        state["t"], state["cpu"], state["peak"] = now, cpu, rss_mb()

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    t0 = state["t"] = time.perf_counter()
    cpu0 = state["cpu"] = time.process_time()
    load0 = os.getloadavg()[0]
    identify([log], rig, None, progress=step)
    step("rest (full-log validation, summary)")
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    state["run"] = False
    return {"seconds": seconds, "wall_s": wall, "cpu_s": cpu, "base_MB": base,
            "samples": n_samples, "load": (load0 + os.getloadavg()[0]) / 2,
            "stages": [{"stage": s, "s": round(d, 2), "cpu_s": round(c, 2),
                        "peak_MB": round(p)} for s, d, c, p in peaks]}


def main(argv: list[str]) -> int:
    if argv[:1] == ["--one"]:
        print(json.dumps(one(float(argv[1]), Path(argv[2]))))
        return 0
    for seconds in [float(a) for a in argv] or [50.0, 100.0, 200.0]:
        with tempfile.TemporaryDirectory() as tmp:
            log = tiled_log(seconds, Path(tmp) / "long.csv")
            res = subprocess.run([sys.executable, __file__, "--one", str(seconds),
                                  str(log)], capture_output=True, text=True, check=True)
        r = json.loads(res.stdout.strip().splitlines()[-1])
        peak = max(s["peak_MB"] for s in r["stages"])
        stages = ", ".join(f"{s['stage']} {s['s']:.1f} s ({s['cpu_s']:.1f} s CPU) / "
                           f"{s['peak_MB']} MB" for s in r["stages"])
        per_sample = (peak - r["base_MB"]) * 1e6 / r["samples"]
        print(f"{seconds:6.0f} s log: {r['wall_s']:6.1f} s wall, {r['cpu_s']:6.1f} s CPU "
              f"(load average {r['load']:.1f}), peak {peak} MB, {per_sample:.0f} B per "
              f"sample above the imports ({stages})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
