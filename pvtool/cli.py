"""pvtool's command line (thin: it parses arguments and calls library functions)."""

from __future__ import annotations

import logging
import sys
import traceback
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any

import typer

from pvtool import __version__
from pvtool.errors import InputError, PvtoolError
from pvtool.fileio import check_outputs

app = typer.Typer(
    name="pvtool",
    help="Identify, simulate and report on programmable-valve hydraulic booms.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_STATE = {"debug": False, "quiet": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"pvtool {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Show the version and exit.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
) -> None:
    """pvtool: programmable-valve identification, ARC simulation and energy reports."""
    _STATE["debug"], _STATE["quiet"] = debug, quiet
    logging.basicConfig(level=logging.WARNING, format="pvtool: %(message)s", stream=sys.stderr)


def _guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Map pvtool errors to one-line messages and exit codes (2 input, 1 numerical)."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except PvtoolError as err:
            if _STATE["debug"]:
                traceback.print_exc()
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(err.exit_code) from None
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        except Exception as err:  # internal failure: short message unless --debug
            if _STATE["debug"]:
                traceback.print_exc()
            typer.echo(f"internal error: {type(err).__name__}: {err} (rerun with --debug)",
                       err=True)
            raise typer.Exit(1) from None

    return wrapper


@app.command()
@_guarded
def simulate(
    model: Annotated[Path, typer.Option("--model", "--rig",
                                        help="Identified model or rig TOML: the controller's "
                                             "model, and the plant unless --plant is given.")],
    out: Annotated[Path, typer.Option("--out", help="Output CSV (one run) or folder "
                                                    "(--matrix).")],
    trajectory: Annotated[str, typer.Option(help="Preset (slow, fast) or a trajectory TOML.")
                          ] = "slow",
    payload: Annotated[float, typer.Option(help="Payload in kg (unknown to the controller).")
                       ] = 0.0,
    controller: Annotated[str, typer.Option(help="offside, constp0, conventional, position or "
                                                 "position-conventional.")] = "offside",
    plant: Annotated[Path | None, typer.Option(help="Rig TOML of the simulated plant, when it "
                                                    "differs from the model.")] = None,
    matrix: Annotated[bool, typer.Option("--matrix", help="Run the paper's matrix: slow and "
                                         "fast x 0 and 25 kg x offside, constp0, conventional."
                                         )] = False,
    substeps: Annotated[str, typer.Option(help="RK4 substeps per 1 ms period: 'auto' (from "
                                               "the plant's stiffness bound) or a number.")
                        ] = "auto",
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Simulate the closed loop and write time series (and metrics for --matrix).

    Examples:

      pvtool simulate --model data/rig.toml --trajectory slow --payload 25 --out run.csv

      pvtool simulate --model model.toml --matrix --out runs/
    """
    from pvtool.control.trajectory import get_trajectory
    from pvtool.model.rigfile import load_rig
    from pvtool.sim.matrix import write_run_csv
    from pvtool.sim.metrics import run_metrics, summary_line
    from pvtool.sim.scenario import CONTROLLERS, Scenario, run_scenario

    if payload < 0:
        raise InputError(f"--payload {payload}: must be >= 0 kg")
    if controller not in CONTROLLERS:
        raise InputError(f"--controller {controller}: choose one of {', '.join(CONTROLLERS)}")
    config = _sim_config(substeps)
    model_rig = load_rig(model)
    plant_rig = load_rig(plant) if plant else None
    if matrix:
        res = _matrix(model_rig, model, out, force, plant_rig, plant, config)
        typer.echo(f"{len(res.runs)} runs in {res.wall_time:.2f} s of simulation; "
                   f"wrote {out}/metrics.json")
        return
    check_outputs([out], [model, plant], force)
    sc = Scenario(model=model_rig, trajectory=get_trajectory(trajectory), payload=payload,
                  controller=controller, plant=plant_rig)
    run = run_scenario(sc, config)
    write_run_csv(run.frame, out)
    typer.echo(summary_line(sc.label, run_metrics(run.frame), run.wall_time))


@app.command()
@_guarded
def report(
    runs_dir: Annotated[Path, typer.Argument(help="Folder written by simulate --matrix.")],
    out: Annotated[list[Path], typer.Option("--out", help="report.html and/or report.pdf "
                                                          "(the suffix picks the format).")],
    identify: Annotated[Path | None, typer.Option(help="summary.json of pvtool identify.")
                        ] = None,
    generated: Annotated[str | None, typer.Option(help="Text of the report's 'generated' "
                                                       "field (default: today's date).")
                         ] = None,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Write the HTML and/or PDF report of a run matrix (and an identification).

    Example: pvtool report runs/ --identify summary.json --out report.html --out report.pdf
    """
    from pvtool.report.commands import run_report

    res = run_report(runs_dir, list(out), identify, generated, force)
    for line in res.lines():
        typer.echo(line)


@app.command()
@_guarded
def synth(
    rig: Annotated[Path, typer.Option(help="Nominal rig TOML.")],
    truth: Annotated[Path, typer.Option(help="Truth rig TOML the logs are made from.")],
    out: Annotated[Path, typer.Option(help="Output folder of the rig logs.")],
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same bytes).")] = 0,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Write synthetic rig logs (RIG_LOG_FORMAT.md) from a truth rig.

    Example: pvtool synth --rig data/rig.toml --truth data/truth.toml --out logs/ --seed 1
    """
    from pvtool.identify.commands import run_synth

    run_synth(rig, truth, out, seed=seed, force=force, quiet=_STATE["quiet"])


@app.command()
@_guarded
def identify(
    logs: Annotated[list[Path], typer.Argument(help="Rig logs (.csv or .csv.gz).")],
    rig: Annotated[Path, typer.Option(help="Nominal rig TOML (start values, fixed data).")],
    out: Annotated[Path, typer.Option(help="Output model TOML.")],
    validate: Annotated[Path | None, typer.Option(help="Held-out log for validation.")
                        ] = None,
    summary: Annotated[Path | None, typer.Option(help="Output JSON with every figure (for "
                                                      "pvtool report --identify).")] = None,
    drop_bad_rows: Annotated[bool, typer.Option(help="Drop rows with missing values "
                                                     "instead of refusing the log.")] = False,
    date: Annotated[str | None, typer.Option(help="Date recorded in the model's provenance "
                                                  "(default: $SOURCE_DATE_EPOCH or today).")
                    ] = None,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Identify the valve flow maps and the bulk modulus from rig logs.

    Example: pvtool identify data/logs/ident_1.csv.gz data/logs/ident_2.csv.gz
    --rig data/rig.toml --validate data/logs/validation.csv.gz --out model.toml
    --summary summary.json
    """
    from pvtool.identify.commands import run_identify

    run_identify(logs, rig, validate, out, summary, drop_bad_rows=drop_bad_rows, force=force,
                 quiet=_STATE["quiet"], date=date)


@app.command()
@_guarded
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out"),
    data: Annotated[Path, typer.Option(help="Folder with rig.toml and logs/ (the bundled "
                                            "data).")] = Path("data"),
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """The main job on the bundled data: identify, simulate the paper's matrix on the
    identified model, write report.html and report.pdf.

    Example: pvtool demo --out out/
    """
    from pvtool.identify.commands import run_identify
    from pvtool.model.rigfile import load_rig
    from pvtool.report.commands import run_report

    rig = data / "rig.toml"
    logs = sorted((data / "logs").glob("ident_*.csv*"))
    heldout = data / "logs" / "validation.csv.gz"
    if not rig.exists() or not logs or not heldout.exists():
        raise InputError(f"{data}: expected rig.toml, logs/ident_*.csv.gz and "
                         "logs/validation.csv.gz (run from the repository root or pass "
                         "--data)")
    out.mkdir(parents=True, exist_ok=True)
    model, summary = out / "model.toml", out / "summary.json"
    typer.echo(f"== identify ({len(logs)} logs, validated on {heldout.name})")
    run_identify(logs, rig, heldout, model, summary, force=force, quiet=_STATE["quiet"])
    typer.echo("== simulate the paper's matrix on the identified model")
    _matrix(load_rig(model), model, out / "runs", force)
    typer.echo("== report")
    rep = run_report(out / "runs", [out / "report.html", out / "report.pdf"], summary, None,
                     force)
    for line in rep.lines():
        typer.echo(line)
    typer.echo(f"open {out / 'report.html'} or {out / 'report.pdf'}")


def _matrix(model_rig, model: Path, out: Path, force: bool, plant_rig=None,
            plant: Path | None = None, config=None):
    """Run the paper's matrix into ``out`` with a progress bar; print a line per run;
    return the :class:`~pvtool.sim.matrix.MatrixResult`."""
    from pvtool.control.trajectory import get_trajectory
    from pvtool.progress import progress_bar, progress_enabled
    from pvtool.sim.matrix import MATRIX_CONTROLLERS, MATRIX_PAYLOADS, MatrixSpec, run_matrix

    check_outputs([out / "metrics.json"], [model, plant], force)
    trajs = [get_trajectory("slow"), get_trajectory("fast")]
    n = len(trajs) * len(MATRIX_PAYLOADS) * len(MATRIX_CONTROLLERS)
    with progress_bar(n, "simulating", enabled=progress_enabled(_STATE["quiet"])) as adv:
        spec = MatrixSpec(model=model_rig, trajectories=tuple(trajs), model_path=model,
                          plant=plant_rig, plant_path=plant, config=config)
        res = run_matrix(spec, out, progress=adv)
    for r in res.runs:
        m = r.metrics
        typer.echo(f"{r.label:<28} max|z1| {m.max_abs_z1 * 1e3:7.3f} mrad  "
                   f"final {m.final_abs_z1 * 1e3:7.4f} mrad  "
                   f"E_cp {m.E_cp / 1e3:7.3f} kJ  E_ls {m.E_ls / 1e3:7.3f} kJ")
    return res


def _sim_config(substeps: str):
    """Engine settings from the --substeps option."""
    from pvtool.sim.engine import SimConfig

    if substeps == "auto":
        return SimConfig()
    try:
        n = int(substeps)
    except ValueError:
        n = 0
    if n < 1 or n > 1000:
        raise InputError(f"--substeps {substeps}: use 'auto' or a whole number 1..1000")
    return SimConfig(adaptive=False, substeps=n)


if __name__ == "__main__":  # pragma: no cover
    app()
