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
    rig: Annotated[Path, typer.Option("--rig", "--model",
                                      help="Rig or identified model TOML (the controller's "
                                           "model; also the plant unless --plant).")],
    out: Annotated[Path, typer.Option("--out", help="Output CSV of the time series.")],
    trajectory: Annotated[str, typer.Option(help="Preset (slow, fast) or a TOML file.")
                          ] = "slow",
    payload: Annotated[float, typer.Option(help="Payload mass in kg (unknown to the "
                                                "controller).")] = 0.0,
    controller: Annotated[str, typer.Option(help="Controller: position, "
                                                 "position-conventional.")] = "position",
    plant: Annotated[Path | None, typer.Option(help="Rig TOML of the simulated plant, if it "
                                                    "differs from the model.")] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output.")] = False,
) -> None:
    """Simulate one closed-loop run and write its time series.

    Example: pvtool simulate --rig data/rig.toml --trajectory slow --payload 0 --out run.csv
    """
    from pvtool.control.trajectory import get_trajectory
    from pvtool.fileio import atomic_path
    from pvtool.model.params import load_rig
    from pvtool.sim.metrics import run_metrics, summary_line
    from pvtool.sim.scenario import Scenario, run_scenario

    if payload < 0:
        raise InputError(f"--payload {payload}: must be >= 0 kg")
    _check_output(out, [rig, plant], force)
    model = load_rig(rig)
    plant_rig = load_rig(plant) if plant else None
    sc = Scenario(model=model, trajectory=get_trajectory(trajectory), payload=payload,
                  controller=controller, plant=plant_rig)
    run = run_scenario(sc)
    with atomic_path(out) as tmp:
        run.frame.to_csv(tmp, index=False, float_format="%.10g")
    typer.echo(summary_line(sc.label, run_metrics(run.frame), run.wall_time))


def _check_output(out: Path, inputs: list[Path | None], force: bool) -> None:
    """Refuse to overwrite an input, or an existing output without --force."""
    for p in inputs:
        if p is not None and p.exists() and out.exists() and out.resolve() == p.resolve():
            raise InputError(f"{out}: output would overwrite an input")
    if out.exists() and not force:
        raise InputError(f"{out}: output exists; pass --force to replace it")


if __name__ == "__main__":  # pragma: no cover
    app()
