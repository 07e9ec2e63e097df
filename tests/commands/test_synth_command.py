"""``pvtool synth`` as a command (pvtool.commands.synth): files, text, --force."""

from __future__ import annotations

from pathlib import Path

import pytest

from pvtool.commands.synth import SynthOptions, run_synth
from pvtool.errors import InputError
from pvtool.identify.readers import read_log
from pvtool.synth.logs import LogSpec

DATA = Path(__file__).resolve().parents[2] / "data"


def test_run_synth(tmp_path: Path) -> None:
    short = (LogSpec("a.csv.gz", 3.0, 0.0), LogSpec("b.csv.gz", 3.0, 25.0))
    opts = SynthOptions(rig=DATA / "rig.toml", truth=DATA / "truth.toml", out_dir=tmp_path,
                        seed=2, specs=short)
    res = run_synth(opts)
    paths = res.paths
    assert [p.name for p in paths] == ["a.csv.gz", "b.csv.gz"]
    assert read_log(paths[1]).payload_kg == 25.0
    assert any("a.csv.gz" in line for line in res.output.lines)
    with pytest.raises(InputError, match="--force"):
        run_synth(opts)
    before = paths[0].read_bytes()
    run_synth(SynthOptions(rig=opts.rig, truth=opts.truth, out_dir=tmp_path, seed=2,
                           specs=short, force=True))
    assert paths[0].read_bytes() == before
