"""``pvtool demo``: the main job on the bundled data: identify the model from the rig
logs, simulate the paper's matrix on it and write report.html and report.pdf."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from pvtool.commands import Output
from pvtool.commands.identify import IdentifyOptions, run_identify
from pvtool.commands.report import ReportOptions, run_report
from pvtool.commands.simulate import MatrixExtras, matrix_lines, run_paper_matrix
from pvtool.control.gainsfile import load_settings
from pvtool.errors import InputError
from pvtool.fileio import check_folder, physical
from pvtool.model.rigfile import load_rig
from pvtool.progress import ProgressFactory, silent


@dataclass(frozen=True)
class DemoOptions:
    """Inputs of ``pvtool demo``: the output folder, the data folder (``rig.toml`` and
    ``logs/ident_*.csv*``, ``logs/validation.csv.gz``; None: the data shipped in the
    package, :func:`packaged_data`), whether to replace outputs, a gains file of the
    ARC settings (None: the defaults) and whether identification cross-validates
    leave-one-log-out (one more fit per log)."""

    out: Path = Path("out")
    data: Path | None = None
    force: bool = False
    gains: Path | None = None
    cross_validate: bool = True


def packaged_data() -> Path:
    """The demo data installed with pvtool (the repository's ``data/rig.toml`` and
    ``data/logs``, linked into the package as ``pvtool/demodata``)."""
    return Path(str(resources.files("pvtool").joinpath("demodata")))


def run_demo(opts: DemoOptions, progress: ProgressFactory = silent,
             matrix_progress: ProgressFactory = silent,
             emit: Callable[[Output], None] | None = None) -> Output:
    """Identify, simulate and report into ``opts.out``; return all the text.

    ``emit``, when given, receives each step's text as soon as the step is done (the CLI
    prints it, so the user sees the steps as they happen).
    """
    out, data = physical(opts.out), opts.data if opts.data is not None else packaged_data()
    rig = data / "rig.toml"
    logs = tuple(sorted((data / "logs").glob("ident_*.csv*")))
    heldout = data / "logs" / "validation.csv.gz"
    if not rig.exists() or not logs or not heldout.exists():
        raise InputError(f"{data}: expected rig.toml, logs/ident_*.csv.gz and "
                         "logs/validation.csv.gz (pass --data DIR)")
    check_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    model, summary = out / "model.toml", out / "summary.json"
    total = Output()

    def step(text: Output) -> None:
        total.extend(text)
        if emit is not None:
            emit(text)

    step(Output([f"== identify ({len(logs)} logs, validated on {heldout.name})"]))
    step(run_identify(IdentifyOptions(logs=logs, rig=rig, out=model, validate=heldout,
                                      summary=summary, force=opts.force,
                                      cross_validate=opts.cross_validate), progress).output)
    step(Output(["== simulate the paper's matrix on the identified model"]))
    settings = load_settings(opts.gains) if opts.gains else None
    step(matrix_lines(run_paper_matrix(load_rig(model), model, out / "runs", opts.force,
                                       matrix_progress,
                                       MatrixExtras(settings=settings,
                                                    settings_path=opts.gains))))
    step(Output(["== report"]))
    rep = run_report(ReportOptions(out / "runs", (out / "report.html", out / "report.pdf"),
                                   summary, None, opts.force))
    step(rep.output)
    step(Output([f"open {out / 'report.html'} or {out / 'report.pdf'}"]))
    return total
