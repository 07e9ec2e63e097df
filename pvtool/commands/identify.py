"""``pvtool identify``: identify a model from rig logs, write model.toml (and
summary.json), and report a short result table."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pvtool.commands import Output
from pvtool.errors import InputError
from pvtool.fileio import check_outputs, file_sha256, output_set
from pvtool.identify.parameters import Estimate
from pvtool.identify.pipeline import IdentifyResult, identify, n_progress_steps
from pvtool.identify.readers import ReadOptions
from pvtool.identify.readers.channelmap import check_dialect
from pvtool.identify.results.modelfile import model_toml
from pvtool.identify.results.summary import CrossValidationFold
from pvtool.identify.settings import load_settings
from pvtool.model.params import VALVE_NAMES
from pvtool.model.rigfile import load_rig
from pvtool.model.valves import full_open_gain
from pvtool.progress import ProgressFactory, silent

#: A log, ``--out`` or ``--summary`` of standard input or output.
STDIN = Path("-")
#: The name of standard input in the messages and the provenance.
STDIN_LABEL = "<stdin>"


@dataclass(frozen=True)
class IdentifyOptions:
    """Inputs of ``pvtool identify``: the identification logs, the nominal rig TOML, the
    model TOML to write, an optional held-out log and summary JSON to write, whether to
    drop rows with missing values, whether to replace existing outputs, the date of
    the model's provenance (None: ``$SOURCE_DATE_EPOCH`` or today), the channel map of
    the logs (None: ``columns.toml`` beside each log, if any), the text dialect
    (None: detected), whether to cross-validate leaving one log out (with two or
    more logs; one more fit per log) and the identification settings file (None: the
    defaults of :class:`~pvtool.identify.settings.IdentifySettings`)."""

    logs: tuple[Path, ...]
    rig: Path
    out: Path
    validate: Path | None = None
    summary: Path | None = None
    drop_bad_rows: bool = False
    force: bool = False
    date: str | None = None
    columns: Path | None = None
    separator: str | None = None
    decimal: str | None = None
    cross_validate: bool = True
    settings: Path | None = None


@dataclass(frozen=True)
class IdentifyOutcome:
    """The identification result and the text to print."""

    result: IdentifyResult
    output: Output


def _scalar_line(name: str, e: Estimate, fmt: str, unit: str, what: str) -> str:
    """``NAME  value +- SE UNIT  (WHAT nominal N)`` of a scalar estimate, marked when not
    identified."""
    return (f"{name}  {e.text(fmt)}{unit}  ({what}nominal {e.nominal:{fmt}})"
            + ("" if e.identified else "  NOT IDENTIFIED"))


def result_table(result: IdentifyResult) -> list[str]:
    """Short text table of an identification result, with "not identified" marks."""
    s = result.summary
    lines = [
        _scalar_line("beta", s.beta, ".4g", " Pa", ""),
        *([] if s.alpha0 is None else [_scalar_line(
            "alpha0", s.alpha0, ".3g", "", "entrained air by volume at 1 atm; ")]),
        f"{'valve':<6}{'status':<16}{'deadband V':<{_DB_WIDTH}}"
        f"{'K full open m^3/s/sqrt(Pa)':<30}"
        "knots identified",
    ]
    for i, name in enumerate(VALVE_NAMES):
        lines.append(_valve_row(name, s.valves[name], float(full_open_gain(
            result.model.valves[i]))))
    val = s.validation
    if val is not None:
        lines.append(f"validation {Path(val.file).name}: NRMSE fit P1 {val.fit_P1:.1f} %,"
                     f" P2 {val.fit_P2:.1f} % (free run over {val.n_stretches} "
                     f"cavitation-free stretches, longest {val.horizon_s:.2f} s, each "
                     "from its measured first sample)")
    lines += cross_validation_lines(s.cross_validation)
    sub = s.subset
    if sub is not None and sub.used:
        fits = ", ".join(f"{f} P1 {a:.1f} % P2 {b:.1f} %" for f, a, b in zip(
            sub.files, sub.full_log_fit_P1, sub.full_log_fit_P2, strict=True)
            if a is not None and b is not None)
        lines.append(f"fitted on {sum(sub.seconds_used):.0f} s of "
                     f"{sum(sub.seconds_total):.0f} s chosen by excitation; free-run fit "
                     f"on the full identification logs: {fits}")
    s2 = s.stage2
    if s2 is not None and s2.stage1_cov_scale > 1.0:
        lines.append(f"values kept from stage 1: its covariance x {s2.stage1_cov_scale:.3g}"
                     " from its discrepancy with stage 2 on the parameters both estimate")
    if s2 is not None and s2.grid_knots:
        lines.append(f"table knots: the SE of {s2.grid_knots} includes the grid term (the "
                     "tables' curvature between knots), at most "
                     f"{100 * s2.grid_se_rel_max:.2g} % of the valve's full-open gain")
    eq = s.equation_error
    if eq.fit_P1 is not None:
        lines.append(f"equation-error fit ({eq.data} data): P1 rate {eq.fit_P1:.1f} %, "
                     f"P2 rate {eq.fit_P2:.1f} %")
    lines.append(f"identification time {s.timing_s.total:.1f} s" + (
        f" ({s.timing_s.cross_validation:.1f} s of it cross-validation)"
        if s.cross_validation is not None else ""))
    return lines


def cross_validation_lines(folds: tuple[CrossValidationFold, ...] | None) -> list[str]:
    """The leave-one-log-out folds of :func:`result_table`: per left-out log its fit and
    the fold's beta and deadbands, or why the fold has none; nothing without folds."""
    if folds is None:
        return []
    lines = ["leave-one-log-out cross-validation (fitted on the other logs, free run on "
             "the log left out):"]
    for f in folds:
        parts = []
        if f.reason is None:
            parts.append(f"NRMSE fit P1 {_pct(f.fit_P1)} %, P2 {_pct(f.fit_P2)} %")
        if f.beta is not None:
            dbs = " ".join("-" if d is None else f"{d:.3f}" for d in f.deadbands)
            parts.append(f"beta {f.beta:.4g} Pa, deadbands v1..v5 {dbs} V")
        if f.reason is not None:
            parts.append(f"not {'validated' if f.beta is not None else 'identified'}: "
                         f"{f.reason}")
        lines.append(f"  without {f.file}: " + "; ".join(parts))
    return lines


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


#: Width of the deadband column: "1.940 +- 0.012 (from stage 1)" and a space.
_DB_WIDTH = 30


def _valve_row(name: str, v, kfull: float) -> str:
    """One valve's line of :func:`result_table`."""
    n_knots = len(v.K) - 1
    if v.identified:
        db = (v.deadband.text(".3f") if v.deadband.identified or v.deadband.stderr
              else f"{v.deadband.value:.3f} (nominal)")
        missing = [g for g, k in zip(v.opening_grid, v.knot_identified, strict=True)
                   if not k]
        knots = f"{sum(v.knot_identified[1:])}/{n_knots}" + (
            f" (not identified: {', '.join(f'{g:g}' for g in missing)} V)" if missing
            else "")
        status = "identified"
    else:
        db = v.deadband.text(".3f")  # nominal, with the design range's SE
        knots = f"0/{n_knots} (nominal map)"
        status = "NOT IDENTIFIED"
    return f"{name:<6}{status:<16}{db:<{_DB_WIDTH}}{kfull:<30.3e}{knots}"


def run_identify(opts: IdentifyOptions, progress: ProgressFactory = silent
                 ) -> IdentifyOutcome:
    """Identify a model from ``opts.logs`` and write it (and the summary).

    Raises
    ------
    InputError
        No log given, a bad input file, or an output that is an input or exists (without
        ``force``); nothing is written then.
    """
    if not opts.logs:
        raise InputError("identify: give at least one log file")
    if opts.logs.count(STDIN) > 1:
        raise InputError("identify: '-' (standard input) given more than once")
    if opts.validate == STDIN:
        raise InputError("--validate -: give the held-out log as a file (standard input "
                         "is for one identification log)")
    if opts.out == STDIN and opts.summary == STDIN:
        raise InputError("--out - and --summary -: only one output can go to standard "
                         "output")
    outputs = [p for p in (opts.out, opts.summary) if p is not None and p != STDIN]
    check_outputs(outputs, [*opts.logs, opts.rig, opts.validate, opts.columns, opts.settings],
                  opts.force)
    with stdin_as_file(opts.logs) as logs:
        return _identified(dataclasses.replace(opts, logs=logs), progress)


@contextmanager
def stdin_as_file(logs: tuple[Path, ...]) -> Iterator[tuple[Path, ...]]:
    """``logs`` with ``-`` (standard input) buffered to a file ``stdin`` in a private
    temporary folder (mode 0700, removed after), which the readers need to seek; its
    path in the messages is ``<stdin>``."""
    if STDIN not in logs:
        yield logs
        return
    folder = Path(tempfile.mkdtemp(prefix="pvtool-stdin-"))
    path = folder / "stdin"
    try:
        with open(path, "wb") as fh:
            shutil.copyfileobj(sys.stdin.buffer, fh)
        try:
            yield tuple(path if p == STDIN else p for p in logs)
        except InputError as err:
            raise InputError(str(err).replace(str(path), STDIN_LABEL)) from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _identified(opts: IdentifyOptions, progress: ProgressFactory) -> IdentifyOutcome:
    """:func:`run_identify` once the logs are files."""
    notices = same_logs(opts.logs, opts.validate)
    sep, decimal = check_dialect("identify", opts.separator, opts.decimal)
    read = ReadOptions(columns=opts.columns, separator=sep, decimal=decimal,
                       drop_bad_rows=opts.drop_bad_rows)
    rig = load_rig(opts.rig)
    settings = load_settings(opts.settings) if opts.settings is not None else None
    others = [(opts.rig, "nominal rig")] + (
        [(opts.settings, "settings")] if opts.settings is not None else [])
    steps = n_progress_steps(len(opts.logs), opts.validate is not None, opts.cross_validate)
    with progress(steps, "identify") as advance:
        result = identify(list(opts.logs), rig, opts.validate, progress=advance,
                          other_inputs=others, read=read,
                          cross_validate=opts.cross_validate, settings=settings)
    result = _labelled(result)
    texts = {opts.out: model_toml(result, opts.date)}
    if opts.summary is not None:
        texts[opts.summary] = json.dumps(result.summary.to_dict(), indent=1,
                                         allow_nan=False) + "\n"
    # Both outputs renamed at the end, or neither (e.g. a full disk).
    with output_set(force=opts.force) as outs:
        for path, text in texts.items():
            if path != STDIN:
                outs.stage(path).write_text(text, encoding="utf-8")
    lines = result_table(result)
    files = [str(p) for p in texts if p != STDIN]
    lines += [f"wrote {' and '.join(files)}"] if files else []
    return IdentifyOutcome(result, Output(lines, [*notices, *result.notices],
                                          data=texts.get(STDIN)))


def _labelled(result: IdentifyResult) -> IdentifyResult:
    """``result`` with a log read from standard input named ``<stdin>`` among the inputs
    (not its temporary file)."""
    inputs = tuple(dataclasses.replace(i, path=STDIN_LABEL) if Path(i.path).name == "stdin"
                   and Path(i.path).parent.name.startswith("pvtool-stdin-") else i
                   for i in result.summary.inputs)
    return dataclasses.replace(result, summary=dataclasses.replace(result.summary,
                                                                   inputs=inputs))


def _content_hash(path: Path) -> str | None:
    """SHA-256 of a regular file's bytes; None for anything else (missing, a FIFO: the
    log reader refuses those with its own message, and a FIFO is never opened here)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        return file_sha256(path)
    except OSError:
        return None


def same_logs(logs: tuple[Path, ...], validate: Path | None) -> list[str]:
    """Refuse a log given twice (the same bytes under one name or two: its samples
    would count twice, and the standard errors shrink as if there were twice the data);
    the notice of a validation log that is one of the identification logs (its
    figures are then no held-out test).

    Raises
    ------
    InputError
        Naming both paths.
    """
    seen: dict[str, Path] = {}
    for path in logs:
        digest = _content_hash(path)
        if digest is None:
            continue
        if digest in seen:
            what = ("given twice" if path == seen[digest]
                    else f"the same log as {seen[digest]} (identical bytes)")
            raise InputError(f"{path}: {what}; give each identification log once")
        seen[digest] = path
    digest = _content_hash(validate) if validate is not None else None
    if digest is not None and digest in seen:
        return [f"the validation log {validate} is the identification log {seen[digest]} "
                "(identical bytes): its fit figures are no held-out test; give a log the "
                "fit has not seen"]
    return []
