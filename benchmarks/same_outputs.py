"""Check that two pvtool builds give the same output bytes (a restructuring check).

    python benchmarks/same_outputs.py --before OLD/bin/pvtool --after .venv/bin/pvtool

Runs, with each build in turn and into the *same* absolute folders (paths are recorded in
the outputs), from the repository root:

* ``pvtool demo --out W/demo`` (identify -> matrix -> report on the bundled data);
* ``pvtool simulate --model data/rig.toml --matrix --out W/matrix``;

then compares every output file byte for byte: ``model.toml``, ``summary.json``, the run
CSVs, both ``metrics.json`` and ``report.html`` (``report.pdf`` too, reported separately).
The only values normalised before the comparison are the wall-clock timings in
``summary.json`` (``timing_s``), which differ between two runs of the same build, and
hence the sha256 of ``summary.json`` that ``report.html`` lists among its inputs. The PDF
carries that hash too, as drawn text, so its bytes are reported but not counted.
``--ignore-key K`` drops a top-level key of ``summary.json`` on both sides (for a key that
a change adds on purpose); the report's sha256 of ``summary.json`` then differs too and is
reported as such. Exit code 0 when every compared file is identical.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_build(pvtool: str, work: Path, keep: Path) -> None:
    """Run the two jobs with ``pvtool`` into ``work`` and move the outputs to ``keep``."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    env = dict(os.environ, MPLBACKEND="Agg", SOURCE_DATE_EPOCH="1765843200")
    for args in (["demo", "--out", str(work / "demo")],
                 ["simulate", "--model", "data/rig.toml", "--matrix", "--out",
                  str(work / "matrix")]):
        res = subprocess.run([pvtool, "--quiet", *args], cwd=ROOT, env=env,
                             capture_output=True, text=True)
        if res.returncode:
            sys.exit(f"{pvtool} {' '.join(args)} failed ({res.returncode}):\n{res.stderr}")
    if keep.exists():
        shutil.rmtree(keep)
    shutil.move(str(work), str(keep))


def normalised(path: Path, ignore: list[str]) -> bytes:
    """File bytes; for summary.json with the timings (and ``ignore`` keys) blanked, for
    report.html with the sha256 of summary.json blanked."""
    raw = path.read_bytes()
    if path.name == "report.html":
        return re.sub(rb"(identification summary</th><td>[^<]*</td><td class=\"hash\">)"
                      rb"[0-9a-f]{64}", rb"\1<sha256 of summary.json>", raw)
    if path.name != "summary.json":
        return raw
    doc = json.loads(raw)
    if "timing_s" in doc:
        doc["timing_s"] = {k: 0.0 for k in doc["timing_s"]}
    for k in ignore:
        doc.pop(k, None)
    return json.dumps(doc, indent=1).encode()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="pvtool executable of the old build")
    ap.add_argument("--after", required=True, help="pvtool executable of the new build")
    ap.add_argument("--work", default=None, help="folder the jobs write into (default: a "
                    "temporary folder)")
    ap.add_argument("--ignore-key", action="append", default=[],
                    help="top-level key of summary.json added on purpose")
    ap.add_argument("--reuse-before", action="store_true",
                    help="keep the old build's outputs from an earlier call with the same "
                         "--work instead of running it again")
    a = ap.parse_args()
    base = Path(a.work or tempfile.mkdtemp(prefix="pv-same-"))
    work = base / "w"
    results = {}
    for name, exe in (("before", a.before), ("after", a.after)):
        results[name] = base / name
        if name == "before" and a.reuse_before and (base / name).is_dir():
            continue
        run_build(exe, work, base / name)
    files = sorted(p.relative_to(results["before"]) for p in results["before"].rglob("*")
                   if p.is_file())
    after_files = sorted(p.relative_to(results["after"]) for p in results["after"].rglob("*")
                         if p.is_file())
    bad = 0
    for rel in sorted(set(files) | set(after_files)):
        b, c = results["before"] / rel, results["after"] / rel
        if not b.exists() or not c.exists():
            print(f"MISSING  {rel} ({'before' if not b.exists() else 'after'})")
            bad += 1
            continue
        same = normalised(b, a.ignore_key) == normalised(c, a.ignore_key)
        print(f"{'same' if same else 'DIFFERS':8s} {rel} ({c.stat().st_size} bytes)")
        if not same and rel.suffix != ".pdf":
            bad += 1
            lb = normalised(b, a.ignore_key).decode(errors="replace").splitlines()
            lc = normalised(c, a.ignore_key).decode(errors="replace").splitlines()
            for line in list(difflib.unified_diff(lb, lc, lineterm="", n=0))[:8]:
                print("    " + line[:160])
    print(f"{len(files)} files compared in {base}: "
          + ("all identical" if not bad else f"{bad} differ"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
