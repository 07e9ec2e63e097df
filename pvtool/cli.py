"""pvtool's command line: it parses arguments, calls :mod:`pvtool.commands`, prints
their text and maps errors to exit codes (0 ok, 1 numerical or internal failure, 2 bad
input, 130 interrupted by SIGINT or SIGTERM; ``--debug`` shows tracebacks)."""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Annotated

import typer

from pvtool.cliflags import CliState, GlobalFlagsGroup
from pvtool.cliflags import guarded as _guarded
from pvtool.cliflags import print_defaults as _print_defaults
from pvtool.cliflags import print_output as _print
from pvtool.cliflags import printer as _printer
from pvtool.cliflags import show_version as _version
from pvtool.cliflags import state as _state
from pvtool.control.registry import controller_names, matrix_controllers
from pvtool.fileio import output_file
from pvtool.interrupt import sigterm_as_interrupt

app = typer.Typer(
    name="pvtool",
    help="Identify, simulate and report on programmable-valve hydraulic booms.",
    no_args_is_help=True,
    add_completion=True,  # --install-completion, --show-completion (typer's)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # click's help: paragraphs reflowed, no <bool> on flags
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    cls=GlobalFlagsGroup,  # -q and --debug after the subcommand too
)


@app.callback()
def main(
    ctx: typer.Context,
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Show the version and exit.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
) -> None:
    """pvtool: programmable-valve identification, ARC simulation and energy reports."""
    ctx.obj = CliState(debug=debug, quiet=quiet)
    ctx.call_on_close(sigterm_as_interrupt())  # SIGTERM ends a command as Ctrl-C does
    logging.basicConfig(level=logging.WARNING, format="pvtool: %(message)s", stream=sys.stderr)


@app.command(short_help="Simulate the closed loop to a CSV (or the paper's matrix).")
@_guarded
def simulate(
    ctx: typer.Context,
    model: Annotated[Path, typer.Option("--model", "--rig",
                                        help="Identified model or rig TOML: the controller's "
                                             "model, and the plant unless --plant is given.")],
    out: Annotated[str, typer.Option("--out", help="Output CSV (one run; - for standard "
                                                    "output) or folder (--matrix).")],
    trajectory: Annotated[str, typer.Option(help="Preset (slow, fast) or a trajectory TOML.")
                          ] = "slow",
    payload: Annotated[str, typer.Option(help="Payload in kg (unknown to the controller), "
                                              "or a schedule kg@s, piecewise constant: "
                                              "0@0,25@4.8 picks up 25 kg at 4.8 s.")
                       ] = "0",
    disturbance: Annotated[str, typer.Option(
        help="Disturbance torque on the boom in N m, positive raising it (unknown to the "
             "controller), or a schedule N m@s, linear between the points, the last value "
             "held: 0@0,0@1,1000@2 ramps from 0 to 1000 N m over 1-2 s.")] = "0",
    controller: Annotated[str, typer.Option(help=f"{', '.join(controller_names())}."
                                            )] = "offside",
    plant: Annotated[Path | None, typer.Option(help="Rig TOML of the simulated plant, when it "
                                                    "differs from the model.")] = None,
    matrix: Annotated[bool, typer.Option("--matrix", help="Run the paper's matrix: slow and "
                                         "fast x 0 and 25 kg, and the slow move with an "
                                         "overrunning load, x "
                                         f"{', '.join(matrix_controllers())}.")] = False,
    substeps: Annotated[str, typer.Option(help="RK4 substeps per 1 ms period: 'auto' (from "
                                               "the plant's stiffness bound) or a number.")
                        ] = "auto",
    gains: Annotated[Path | None, typer.Option(
        help="Gains file (TOML) of the ARC settings; see --print-gains.")] = None,
    print_gains: Annotated[bool, typer.Option(
        "--print-gains", callback=_print_defaults("pvtool.control.gainsfile"), is_eager=True,
        help="Print the default gains file and exit.")] = False,
    supply: Annotated[str, typer.Option(
        help="Supply model: constant or load-sensing (default: the model file's [supply] "
             "model for one run, both for --matrix).")] = "",
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Simulate the closed loop and write time series (and metrics for --matrix).

    Examples:

      pvtool simulate --model data/rig.toml --trajectory slow --payload 25 --out run.csv

      pvtool simulate --model data/rig.toml --payload 0@0,25@4.8 --out pickup.csv

      pvtool simulate --model data/rig.toml --disturbance 0@0,0@1,1000@2 --out push.csv

      pvtool simulate --model data/rig.toml --supply load-sensing --out ls.csv

      pvtool simulate --model model.toml --matrix --out runs/
    """
    from pvtool.commands.simulate import SimulateOptions, run_simulate
    from pvtool.progress import terminal

    opts = SimulateOptions(model=model, out=Path(out) if matrix else output_file(out),
                           trajectory=trajectory, payload=payload, controller=controller,
                           plant=plant, matrix=matrix, substeps=substeps, force=force,
                           disturbance=disturbance, gains=gains, supply=supply)
    _print(ctx, run_simulate(opts, terminal(_state(ctx).quiet, lines=False)))


@app.command(short_help="Monte Carlo or Sobol sweep over uncertain plant parameters.")
@_guarded
def sweep(
    ctx: typer.Context,
    model: Annotated[Path, typer.Option("--model", "--rig", help="Identified model or rig "
                                        "TOML: the controller's model; the plant is it "
                                        "with each sample's parameters.")],
    spec: Annotated[Path, typer.Option(
        help='Sweep spec TOML (docs/sweeps.md, "Spec"; data/sweeps/).')],
    out: Annotated[Path, typer.Option(help="Output folder.")],
    workers: Annotated[int | None, typer.Option(help="Local worker processes (default: "
                                                     "the number of cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Dask scheduler: 'local' (a LocalCluster of --workers processes) or "
             "tcp://host:8786 (needs pvtool[dask]).")] = None,
    samples: Annotated[int | None, typer.Option(help="Override the spec's samples.")] = None,
    seed: Annotated[int | None, typer.Option(help="Override the spec's seed.")] = None,
    resume: Annotated[bool, typer.Option(help="Go on from the chunks already written.")
                      ] = False,
    force: Annotated[bool, typer.Option(help="Start again, replacing an earlier sweep.")
                     ] = False,
) -> None:
    """Run a Monte Carlo or Sobol sensitivity sweep over uncertain plant parameters.

    Example: pvtool sweep --model data/rig.toml --spec data/sweeps/robustness.toml
    --out sweep/
    """
    from pvtool.commands.sweep import SweepOptions, run_sweep, sweep_output
    from pvtool.progress import terminal

    opts = SweepOptions(model=model, spec=spec, out=out, workers=workers,
                        scheduler=scheduler, samples=samples, seed=seed, resume=resume,
                        force=force)
    _print(ctx, sweep_output(run_sweep(opts, terminal(_state(ctx).quiet)), out))


@app.command(short_help="The energy floor of a move (CasADi + IPOPT).")
@_guarded
def floor(
    ctx: typer.Context,
    model: Annotated[Path, typer.Option("--model", "--rig", help="Rig or model TOML.")],
    out: Annotated[str, typer.Option("--out", help="Output JSON (floor.json; - for "
                                               "standard output).")],
    trajectory: Annotated[str, typer.Option(help="Preset (slow, fast) or a trajectory TOML.")
                          ] = "slow",
    payload: Annotated[str, typer.Option(help="Payload in kg (constant).")] = "0",
    max_iter: Annotated[int, typer.Option(help="IPOPT iteration limit per warm start.")
                        ] = 300,
    starts: Annotated[str, typer.Option(help="Warm starts, comma separated: warm (the "
                                             "offside run), regeneration (its raises in "
                                             "regeneration).")] = "warm,regeneration",
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """The energy floor of a move on the constant supply: least supply energy of a
    programmable-valve schedule tracking within 1 mrad (CasADi + IPOPT), re-simulated.

    Example: pvtool floor --model data/rig.toml --trajectory fast --payload 25 --out floor.json
    """
    from pvtool.commands.floor import FloorOptions, run_floor

    _print(ctx, run_floor(FloorOptions(model=model, out=output_file(out), force=force,
                                       trajectory=trajectory, payload=payload,
                                       max_iter=max_iter, starts=starts)))


@app.command(short_help="HTML and/or PDF report of a run matrix.")
@_guarded
def report(
    ctx: typer.Context,
    runs_dir: Annotated[Path, typer.Argument(help="Folder written by simulate --matrix "
                                                  "or by sweep.")],
    out: Annotated[list[str], typer.Option("--out", help="report.html and/or report.pdf "
                                                          "(the suffix picks the format).")],
    identify: Annotated[Path | None, typer.Option(help="summary.json of pvtool identify.")
                        ] = None,
    generated: Annotated[str | None, typer.Option(help="Text of the report's 'generated' "
                                                       "field (default: today's date).")
                         ] = None,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
    floor: Annotated[list[Path] | None, typer.Option(
        "--floor", help="floor.json of pvtool floor, or a folder of them (repeatable): "
                        "each controller's energy above its scenario's floor.")] = None,
) -> None:
    """Write the HTML and/or PDF report of a run matrix (and an identification).

    Example: pvtool report runs/ --identify summary.json --out report.html --out report.pdf
    """
    from pvtool.commands.report import ReportOptions, run_report

    _print(ctx, run_report(ReportOptions(runs_dir, tuple(map(output_file, out)), identify,
                                         generated, force, tuple(floor or ()))).output)


@app.command(short_help="Export an identified model for MATLAB/Simulink.")
@_guarded
def export(
    ctx: typer.Context,
    model: Annotated[Path, typer.Argument(help="Model TOML written by pvtool identify.")],
    format: Annotated[str, typer.Option("--format", help="mat (MATLAB struct), csv (the "
                                        "tables) or flowmap (CSV of Q(dP, command)).")],
    out: Annotated[str | None, typer.Option(help="Output file (default: the model path "
                                                  "with .mat / .csv; - for standard "
                                                  "output, csv and flowmap).")] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output.")] = False,
) -> None:
    """Export an identified model's flow tables, deadbands, bulk modulus and their
    standard errors (SI units) for MATLAB/Simulink.

    Example: pvtool export model.toml --format mat --out model.mat
    """
    from pvtool.commands.export import ExportOptions, run_export

    opts = ExportOptions(model=model, format=format, out=output_file(out), force=force)
    _print(ctx, run_export(opts).output)


@app.command(short_help="Write synthetic rig logs from a truth rig.")
@_guarded
def synth(
    ctx: typer.Context,
    rig: Annotated[Path, typer.Option(help="Nominal rig TOML.")],
    truth: Annotated[Path, typer.Option(help="Truth rig TOML the logs are made from.")],
    out: Annotated[Path, typer.Option(help="Output folder of the rig logs.")],
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same bytes).")] = 0,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Write synthetic rig logs (docs/rig-logs.md) from a truth rig.

    Example: pvtool synth --rig data/rig.toml --truth data/truth.toml --out logs/ --seed 1
    """
    from pvtool.commands.synth import SynthOptions, run_synth
    from pvtool.progress import terminal

    opts = SynthOptions(rig=rig, truth=truth, out_dir=out, seed=seed, force=force)
    _print(ctx, run_synth(opts, terminal(_state(ctx).quiet)).output)


@app.command(short_help="Identify the valve flow maps and the bulk modulus from rig logs.")
@_guarded
def identify(
    ctx: typer.Context,
    logs: Annotated[list[Path], typer.Argument(
        help="Rig logs: text (.csv, .csv.gz, TSV; separator and decimal mark detected), "
             'MATLAB .mat, TDMS, MDF4 or Parquet (docs/rig-logs.md, "Formats"); - reads '
             "one from standard input.")],
    rig: Annotated[Path, typer.Option(help="Nominal rig TOML (start values, fixed data).")],
    out: Annotated[str, typer.Option(help="Output model TOML (- for standard output).")],
    validate: Annotated[Path | None, typer.Option(help="Held-out log for validation.")
                        ] = None,
    summary: Annotated[str | None, typer.Option(help="Output JSON with every figure (for "
                                                      "pvtool report --identify; - for "
                                                      "standard output).")] = None,
    drop_bad_rows: Annotated[bool, typer.Option(help="Drop rows with missing values "
                                                     "instead of refusing the log.")] = False,
    date: Annotated[str | None, typer.Option(help="Date recorded in the model's provenance "
                                                  "(default: $SOURCE_DATE_EPOCH or today).")
                    ] = None,
    columns: Annotated[Path | None, typer.Option(
        help="Channel map TOML: which channel of the logs is which signal, with units "
             "(default: columns.toml beside each log, if any).")] = None,
    separator: Annotated[str | None, typer.Option(
        help="Field separator of text logs: ',', ';' or tab (default: detected).")] = None,
    decimal: Annotated[str | None, typer.Option(
        help="Decimal mark of text logs: '.' or ',' (default: detected).")] = None,
    cross_validate: Annotated[bool, typer.Option(
        help="With two or more logs, refit without each log in turn and validate on it "
             "(leave-one-log-out; one more fit per log).")] = True,
    settings: Annotated[Path | None, typer.Option(
        help="Settings file (TOML) of the identification method; see --print-settings.")
                        ] = None,
    print_settings: Annotated[bool, typer.Option(
        "--print-settings", callback=_print_defaults("pvtool.identify.settings"),
        is_eager=True,
        help="Print every identification setting with its default and unit (TOML) and "
             "exit.")] = False,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
) -> None:
    """Identify the valve flow maps and the bulk modulus from rig logs.

    Example: pvtool identify data/logs/ident_1.csv.gz data/logs/ident_2.csv.gz
    --rig data/rig.toml --validate data/logs/validation.csv.gz --out model.toml
    --summary summary.json
    """
    from pvtool.commands.identify import IdentifyOptions, run_identify
    from pvtool.progress import terminal

    opts = IdentifyOptions(logs=tuple(logs), rig=rig, out=output_file(out),
                           validate=validate, summary=output_file(summary, "--summary"),
                           drop_bad_rows=drop_bad_rows, force=force, date=date,
                           columns=columns, separator=separator, decimal=decimal,
                           cross_validate=cross_validate, settings=settings)
    _print(ctx, run_identify(opts, terminal(_state(ctx).quiet)).output)


@app.command(short_help="Identify, simulate and report on the bundled data.")
@_guarded
def demo(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out"),
    data: Annotated[Path | None, typer.Option(
        help="Folder with rig.toml and logs/ (default: the data shipped with pvtool, "
             "the repository's data/).")] = None,
    gains: Annotated[Path | None, typer.Option(
        help="Gains file (TOML) of the ARC settings; see simulate --print-gains.")] = None,
    force: Annotated[bool, typer.Option(help="Replace existing outputs.")] = False,
    cross_validate: Annotated[bool, typer.Option(
        help="Leave-one-log-out cross-validation of the identification (one more fit "
             "per log).")] = True,
) -> None:
    """The main job on the bundled data: identify, simulate the paper's matrix on the
    identified model, write report.html and report.pdf.

    Example: pvtool demo --out out/
    """
    from pvtool.commands.demo import DemoOptions, run_demo
    from pvtool.progress import terminal

    quiet = _state(ctx).quiet
    run_demo(DemoOptions(out=out, data=data, force=force, gains=gains,
                         cross_validate=cross_validate), terminal(quiet),
             terminal(quiet, lines=False), emit=_printer(ctx))


@app.command(short_help="Print the skeleton of a channel map for a log.")
@_guarded
def columns(ctx: typer.Context, log: Annotated[Path, typer.Argument(
        help="Rig log of any format that identify reads.")]) -> None:
    """Print the skeleton of a channel map (TOML) that lists the log's channels with
    their units, to fill in and give to identify --columns.

    Example: pvtool columns daq.tdms > map.toml
    """
    from pvtool.commands.columns import run_columns

    _print(ctx, run_columns(log))


cache_app = typer.Typer(name="cache", no_args_is_help=True,
                        help="The compiled-engine cache: show or clear it.")
app.add_typer(cache_app)


@cache_app.command("info")
@_guarded
def cache_info(ctx: typer.Context) -> None:
    """Show the cache folder, its libraries (size, integrity) and build folders.

    Example: pvtool cache info
    """
    from pvtool.commands.cache import run_cache_info

    _print(ctx, run_cache_info())


@cache_app.command("clear")
@_guarded
def cache_clear(ctx: typer.Context) -> None:
    """Remove the compiled libraries and the build folders of killed runs.

    Example: pvtool cache clear
    """
    from pvtool.commands.cache import run_cache_clear

    _print(ctx, run_cache_clear())


if __name__ == "__main__":  # pragma: no cover
    app()
