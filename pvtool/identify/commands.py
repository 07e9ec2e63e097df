"""What the ``pvtool synth`` and ``pvtool identify`` commands do, minus argument parsing.

Both load their inputs, refuse to overwrite an input or (without ``force``) an existing
output, write their outputs atomically, report progress on stderr unless ``quiet``, and
print a short result table on stdout. Errors are :class:`pvtool.errors.InputError`
(one line, exit code 2).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from pvtool.errors import InputError
from pvtool.fileio import atomic_path, check_outputs
from pvtool.identify.pipeline import IdentifyResult, identify, n_progress_steps, save_model
from pvtool.identify.synth import DEFAULT_LOGS, synthesize_logs
from pvtool.model.params import VALVE_NAMES
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import full_open_gain


@contextmanager
def _progress(total: int, title: str, quiet: bool) -> Iterator[Callable[[str], None]]:
    """``advance(label)`` callbacks: a progress bar on a terminal, plain lines otherwise."""
    if quiet:
        yield lambda label: None
        return
    if sys.stderr.isatty():
        from pvtool.progress import progress_bar

        with progress_bar(total, title, enabled=True) as advance:
            yield advance
        return
    t0 = time.perf_counter()

    def line(label: str) -> None:
        print(f"{title}: {label} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr,
              flush=True)

    yield line


def run_synth(rig_path: str | Path, truth_path: str | Path, out_dir: str | Path,
              seed: int = 0, force: bool = False, quiet: bool = False) -> list[Path]:
    """``pvtool synth``: write the synthetic logs of :data:`DEFAULT_LOGS` into ``out_dir``.

    Returns the paths written.
    """
    rig_path, truth_path, out_dir = Path(rig_path), Path(truth_path), Path(out_dir)
    rig = load_rig(rig_path)
    truth = load_rig(truth_path)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    outputs = [out_dir / spec.name for spec in DEFAULT_LOGS]
    check_outputs(outputs, [rig_path, truth_path], force)
    with _progress(len(DEFAULT_LOGS), "synth", quiet) as advance:
        paths = synthesize_logs(rig, truth, out_dir, seed, specs=DEFAULT_LOGS, force=True,
                                progress=advance)
    width = max(len(str(p)) for p in paths) + 2
    print(f"{'file':<{width}}{'duration':>9} {'payload':>8} {'rate':>8} {'size':>9}")
    for spec, path in zip(DEFAULT_LOGS, paths, strict=True):
        print(f"{str(path):<{width}}{spec.duration:>7.1f} s {spec.payload:>5.1f} kg "
              f"{spec.rate:>5.0f} Hz {path.stat().st_size / 1e6:>6.2f} MB")
    print(f"truth: {truth_path} (seed {seed})")
    return paths


def result_table(result: IdentifyResult) -> str:
    """Short text table of an identification result, with "not identified" marks."""
    s = result.summary
    b = s.beta
    lines = [
        f"beta  {b.value:.4g} Pa +- {b.stderr:.2g}  (nominal {b.nominal:.4g})"
        + ("" if b.identified else "  NOT IDENTIFIED"),
        f"{'valve':<6}{'status':<16}{'deadband V':<20}{'K full open m^3/s/sqrt(Pa)':<30}"
        "knots identified",
    ]
    for i, name in enumerate(VALVE_NAMES):
        v = s.valves[name]
        valve = result.model.valves[i]
        kfull = float(full_open_gain(valve))
        n_knots = len(v.K) - 1
        n_id = sum(v.knot_identified[1:]) if v.identified else 0
        if v.identified:
            db = (f"{v.deadband.value:.3f} +- {v.deadband.stderr:.1g}"
                  if v.deadband.identified else f"{v.deadband.value:.3f} (nominal)")
            missing = [g for g, k in zip(v.opening_grid, v.knot_identified, strict=True)
                       if not k]
            knots = f"{n_id}/{n_knots}" + (
                f" (not identified: {', '.join(f'{g:g}' for g in missing)} V)"
                if missing else "")
            status = "identified"
        else:
            db = f"{v.deadband.value:.3f} (nominal)"
            knots = f"0/{n_knots} (nominal map)"
            status = "NOT IDENTIFIED"
        lines.append(f"{name:<6}{status:<16}{db:<20}{kfull:<30.3e}{knots}")
    val = s.validation
    if val is not None:
        lines.append(f"validation {Path(val.file).name}: NRMSE fit P1 {val.fit_P1:.1f} %,"
                     f" P2 {val.fit_P2:.1f} % (free run over {val.n_stretches} "
                     f"cavitation-free stretches, longest {val.horizon_s:.2f} s, each "
                     "from its measured first sample)")
    eq = s.equation_error
    if eq.fit_P1 is not None:
        lines.append(f"equation-error fit ({eq.data} data): P1 rate {eq.fit_P1:.1f} %, "
                     f"P2 rate {eq.fit_P2:.1f} %")
    lines.append(f"identification time {s.timing_s.total:.1f} s")
    return "\n".join(lines)


def run_identify(logs: Sequence[str | Path], rig_path: str | Path,
                 validate: str | Path | None, out: str | Path, summary: str | Path | None,
                 drop_bad_rows: bool = False, force: bool = False, quiet: bool = False,
                 date: str | None = None) -> IdentifyResult:
    """``pvtool identify``: identify a model from ``logs`` and write it to ``out`` (and
    the summary JSON to ``summary``); returns the result."""
    logs = [Path(p) for p in logs]
    rig_path = Path(rig_path)
    validate = Path(validate) if validate is not None else None
    out = Path(out)
    summary = Path(summary) if summary is not None else None
    if not logs:
        raise InputError("identify: give at least one log file")
    outputs = [out] + ([summary] if summary is not None else [])
    check_outputs(outputs, [*logs, rig_path, validate], force)
    rig = load_rig(rig_path)
    steps = n_progress_steps(len(logs), validate is not None)
    with _progress(steps, "identify", quiet) as advance:
        result = identify(logs, rig, validate, drop_bad_rows=drop_bad_rows,
                          progress=advance, rig_path=rig_path)
    save_model(result, out, force=True, date=date)
    if summary is not None:
        with atomic_path(summary, force=True) as tmp:
            tmp.write_text(json.dumps(result.summary.to_dict(), indent=1, allow_nan=False) + "\n",
                           encoding="utf-8")
    if not quiet:
        for note in result.notices:
            print(f"note: {note}", file=sys.stderr)
    print(result_table(result))
    print(f"wrote {out}" + (f" and {summary}" if summary is not None else ""))
    return result
