"""``pvtool report``: read a run matrix (and an identification summary), or a sweep
folder (``pvtool sweep --out DIR``: :mod:`pvtool.report.sweep_pages`), write HTML and/or
PDF reports (the format follows each output's suffix)."""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path

from pvtool import __version__
from pvtool.commands import Output
from pvtool.errors import InputError
from pvtool.fileio import check_outputs, output_set
from pvtool.report.build import load_inputs

#: Output formats by file suffix.
FORMATS = {".html": "html", ".htm": "html", ".pdf": "pdf"}


@dataclass(frozen=True)
class ReportOptions:
    """Inputs of ``pvtool report``: the run matrix folder (what ``pvtool simulate
    --matrix --out DIR`` wrote), the output files (``.html`` and/or ``.pdf``), the
    identification summary JSON (optional), the text of the report's one date field (None:
    today, ISO; pin it for byte-identical output), whether to replace outputs, and the
    energy floors (floor.json files of ``pvtool floor`` or folders of them; optional)."""

    runs_dir: Path
    outs: tuple[Path, ...]
    identify: Path | None = None
    generated: str | None = None
    force: bool = False
    floors: tuple[Path, ...] = ()


@dataclass
class ReportResult:
    """What :func:`run_report` wrote: ``(path, format, detail)`` per output, and the
    notices about the inputs (also shown in the report)."""

    outputs: list[tuple[Path, str, str]] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)

    @property
    def output(self) -> Output:
        """The text to print: a line per output written, then the notices."""
        lines = [f"wrote {p} ({fmt}, {detail})" for p, fmt, detail in self.outputs]
        return Output(lines + [f"notice: {n}" for n in self.notices])


def _check_outputs(outs: list[Path], input_files: list[Path], force: bool) -> list[str]:
    """Formats of the outputs; refuse unknown suffixes, then what
    :func:`pvtool.fileio.check_outputs` refuses (inputs, duplicates, existing files)."""
    if not outs:
        raise InputError("no output given: pass --out report.html and/or --out report.pdf")
    formats = []
    for out in outs:
        fmt = FORMATS.get(out.suffix.lower())
        if fmt is None:
            raise InputError(f"{out}: unknown report format {out.suffix!r}; use .html or .pdf")
        formats.append(fmt)
    check_outputs(outs, input_files, force)
    return formats


def run_report(opts: ReportOptions) -> ReportResult:
    """Build the report of a run matrix directory (see :class:`ReportOptions`).

    Raises
    ------
    InputError
        Bad or inconsistent inputs, or an output that exists (without ``force``), is an
        input, or has an unknown suffix. Nothing is written then.
    """
    from pvtool.report.sweep_pages import is_sweep_folder

    if is_sweep_folder(opts.runs_dir):
        return run_sweep_report(opts)
    runs_dir, outs, identify, force = (opts.runs_dir, list(opts.outs), opts.identify,
                                       opts.force)
    generated = opts.generated
    candidates = [runs_dir / "metrics.json", *sorted(runs_dir.glob("*.csv"))] \
        if runs_dir.is_dir() else []
    if identify is not None:
        candidates.append(identify)
    candidates += [f for f in opts.floors if f.is_file()]
    _check_outputs(outs, candidates, force)
    generated = _generated(generated)
    inputs = load_inputs(runs_dir, identify, generated, __version__, opts.floors)
    input_paths = [Path(p) for _, p, _ in inputs.input_files()]
    formats = _check_outputs(outs, input_paths, force)
    result = ReportResult(notices=list(inputs.notices))
    html_text = None
    with output_set(force=force) as staged:  # every output renamed at the end, or none
        for out, fmt in zip(outs, formats, strict=True):
            tmp = staged.stage(out)
            if fmt == "html":
                if html_text is None:
                    from pvtool.report.html import render_html
                    html_text = render_html(inputs)
                tmp.write_text(html_text, encoding="utf-8")
                detail = f"{len(html_text.encode('utf-8')) / 1e6:.1f} MB"
            else:
                from pvtool.report.pdf import write_pdf
                pages = write_pdf(inputs, tmp)
                detail = f"{pages} pages"
            result.outputs.append((out, fmt, detail))
    return result


def _generated(generated: str | None) -> str:
    """The report's date text: ``generated`` checked, or today (ISO)."""
    if generated is None:
        generated = datetime.date.today().isoformat()
    generated = str(generated).strip()
    if not generated or "\n" in generated:
        raise InputError(f"generated {generated!r}: must be a non-empty single line "
                         "(e.g. 2024-05-01)")
    return generated


def run_sweep_report(opts: ReportOptions) -> ReportResult:
    """The report of a sweep folder (no ``--identify``): the same output rules."""
    from pvtool.report.sweep_pages import load_sweep
    from pvtool.report.sweep_render import render_sweep_html, write_sweep_pdf

    if opts.identify is not None:
        raise InputError("--identify: not with a sweep folder (its report has no "
                         "identification pages)")
    if opts.floors:
        raise InputError("--floor: not with a sweep folder (its report has no floor page)")
    outs = list(opts.outs)
    formats = _check_outputs(outs, sorted(opts.runs_dir.glob("*.*")), opts.force)
    inputs = load_sweep(opts.runs_dir, _generated(opts.generated), __version__)
    result = ReportResult(notices=list(inputs.notices))
    with output_set(force=opts.force) as staged:
        for out, fmt in zip(outs, formats, strict=True):
            tmp = staged.stage(out)
            if fmt == "html":
                text = render_sweep_html(inputs)
                tmp.write_text(text, encoding="utf-8")
                detail = f"{len(text.encode('utf-8')) / 1e6:.1f} MB"
            else:
                detail = f"{write_sweep_pdf(inputs, tmp)} pages"
            result.outputs.append((out, fmt, detail))
    return result
