"""``pvtool synth``: write the synthetic rig logs of a truth rig."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pvtool.commands import Output
from pvtool.errors import InputError
from pvtool.fileio import check_folder, check_outputs
from pvtool.model.rigfile import load_rig
from pvtool.progress import ProgressFactory, silent
from pvtool.synth.acquisition import load_synth_effects
from pvtool.synth.logs import DEFAULT_LOGS, LogSpec, SynthSettings, synthesize_logs


@dataclass(frozen=True)
class SynthOptions:
    """Inputs of ``pvtool synth``: the nominal rig and the truth rig TOML (with its
    ``[synth.plant]`` and ``[synth.sensors]`` settings, see ``data/truth.toml``), the output
    folder, the seed (the same seed gives the same bytes), the logs to write and whether
    to replace existing files."""

    rig: Path
    truth: Path
    out_dir: Path
    seed: int = 0
    specs: tuple[LogSpec, ...] = DEFAULT_LOGS
    force: bool = False


@dataclass(frozen=True)
class SynthOutcome:
    """The paths written and the text to print."""

    paths: tuple[Path, ...]
    output: Output


def run_synth(opts: SynthOptions, progress: ProgressFactory = silent) -> SynthOutcome:
    """Write the logs of ``opts.specs`` into ``opts.out_dir``."""
    if opts.seed < 0:
        raise InputError(f"--seed must be a whole number >= 0, got {opts.seed}")
    rig = load_rig(opts.rig)
    truth = load_rig(opts.truth)
    extra, sensors = load_synth_effects(opts.truth)
    check_folder(opts.out_dir)
    outputs = [opts.out_dir / spec.name for spec in opts.specs]
    check_outputs(outputs, [opts.rig, opts.truth], opts.force)
    with progress(len(opts.specs), "synth") as advance:
        paths = synthesize_logs(rig, truth, opts.out_dir,
                                SynthSettings(seed=opts.seed, specs=opts.specs, force=True,
                                              sensors=sensors, extra=extra),
                                progress=advance)
    width = max(len(str(p)) for p in paths) + 2
    lines = [f"{'file':<{width}}{'duration':>9} {'payload':>8} {'rate':>8} {'size':>9}"]
    for spec, path in zip(opts.specs, paths, strict=True):
        lines.append(f"{str(path):<{width}}{spec.duration:>7.1f} s {spec.payload:>5.1f} kg "
                     f"{spec.rate:>5.0f} Hz {path.stat().st_size / 1e6:>6.2f} MB")
    lines.append(f"truth: {opts.truth} (seed {opts.seed})")
    return SynthOutcome(tuple(paths), Output(lines))
