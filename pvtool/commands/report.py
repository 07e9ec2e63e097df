"""``pvtool report``: read a run matrix (and an identification summary), write HTML
and/or PDF reports (the format follows each output's suffix)."""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path

from pvtool import __version__
from pvtool.errors import InputError
from pvtool.fileio import atomic_path, check_outputs
from pvtool.report.build import load_inputs

#: Output formats by file suffix.
FORMATS = {".html": "html", ".htm": "html", ".pdf": "pdf"}


@dataclass
class ReportResult:
    """What :func:`run_report` wrote: ``(path, format, detail)`` per output, and the
    notices about the inputs (also shown in the report)."""

    outputs: list[tuple[Path, str, str]] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """Human summary, one line per output and notice."""
        out = [f"wrote {p} ({fmt}, {detail})" for p, fmt, detail in self.outputs]
        return out + [f"notice: {n}" for n in self.notices]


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


def run_report(runs_dir: Path, outs: list[Path], identify: Path | None,
               generated: str | None, force: bool) -> ReportResult:
    """Build the report of a run matrix directory.

    Parameters
    ----------
    runs_dir : Path
        What ``pvtool simulate --matrix --out DIR`` wrote (``metrics.json`` + run CSVs).
    outs : list of Path
        Output files; ``.html`` gives the self-contained HTML, ``.pdf`` the PDF.
    identify : Path or None
        Identification summary JSON (``pvtool identify --summary``), optional.
    generated : str or None
        The report's one date field; None gives today's date (ISO). Pin it for
        byte-identical output.
    force : bool
        Replace existing outputs.

    Raises
    ------
    InputError
        Bad or inconsistent inputs, or an output that exists (without ``force``), is an
        input, or has an unknown suffix. Nothing is written then.
    """
    runs_dir, outs = Path(runs_dir), [Path(o) for o in outs]
    identify = Path(identify) if identify is not None else None
    candidates = [runs_dir / "metrics.json", *sorted(runs_dir.glob("*.csv"))] \
        if runs_dir.is_dir() else []
    if identify is not None:
        candidates.append(identify)
    _check_outputs(outs, candidates, force)
    if generated is None:
        generated = datetime.date.today().isoformat()
    generated = str(generated).strip()
    if not generated or "\n" in generated:
        raise InputError(f"generated {generated!r}: must be a non-empty single line "
                         "(e.g. 2024-05-01)")
    inputs = load_inputs(runs_dir, identify, generated, __version__)
    input_paths = [Path(p) for _, p, _ in inputs.input_files()]
    formats = _check_outputs(outs, input_paths, force)
    result = ReportResult(notices=list(inputs.notices))
    html_text = None
    for out, fmt in zip(outs, formats, strict=True):
        with atomic_path(out, force=force) as tmp:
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
