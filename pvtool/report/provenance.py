"""The report's provenance: the versions and files it comes from, with their sha256
(shared by the HTML and the PDF)."""

from __future__ import annotations

from pvtool.identify.results.summary import IdentificationSummary
from pvtool.report.build import ESTIMATE_NAMES, NOT_RECORDED, ReportInputs
from pvtool.report.tables import Table


def provenance_rows(inputs: ReportInputs) -> list[tuple[str, str]]:
    """(label, value) rows of the report's provenance block: versions, model and plant
    files with their sha256, the runs folder and the identification summary."""
    m, ident = inputs.matrix, inputs.ident
    rows = [("generated", inputs.generated),
            ("report by", f"pvtool {inputs.report_version}"),
            ("simulations by", f"pvtool {m.pvtool_version}"),
            ("model", m.model_path),
            ("model sha256", m.model_sha256)]
    if m.plant_path != NOT_RECORDED:
        rows += [("plant", m.plant_path), ("plant sha256", m.plant_sha256)]
    rows.append(("runs", str(m.runs_dir)))
    if m.adapted is not None:
        held = [n for n in ESTIMATE_NAMES if n not in m.adapted]
        rows.append(("ARC estimates", f"adapted: {', '.join(m.adapted) or 'none'}; held: "
                     f"{', '.join(held) or 'none'} (th1: the payload; "
                     'docs/control.md, "Adaptation")'))
    if ident is not None:
        rows.append(("identification",
                     f"{ident.path} (pvtool {ident.summary.pvtool_version})"))
    return rows


def file_table(key: str, title: str, files: list[tuple[str, str, str]]) -> Table:
    """A list of files: ``(role, path, sha256)`` rows."""
    return Table(key=key, title=title, columns=("role", "file", "sha256"), rows=tuple(files))


def ident_inputs_table(ident: IdentificationSummary) -> Table | None:
    """The logs (and nominal rig) the identification read; None when it lists none."""
    if not ident.inputs:
        return None
    return file_table("ident-inputs", "Logs used by the identification",
                      [(f.role, f.path, f.sha256) for f in ident.inputs])


def inputs_table(inputs: ReportInputs) -> Table:
    """Every file the report reads, with its sha256."""
    return file_table("inputs", "Input files", inputs.input_files())
