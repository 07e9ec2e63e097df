"""Command-line conventions: ``-`` for standard input and output, ``-h``, the global flags
after the subcommand, shell completion, and help without type placeholders on flags or
command summaries cut mid-sentence; the stdin and stdout cases through the real command
line in its own process."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "data" / "rig.toml"
runner = CliRunner()
COMMANDS = ("simulate", "sweep", "floor", "report", "export", "synth", "identify", "demo",
            "columns", "cache")


def pvtool(*args: str, stdin: bytes = b"", cwd: Path | None = None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    res = subprocess.run([sys.executable, "-m", "pvtool.cli", *args], input=stdin,
                         capture_output=True, env=env, cwd=cwd, timeout=600)
    assert b"Traceback" not in res.stderr, res.stderr.decode()
    return res


@pytest.mark.parametrize("command", [(), *((c,) for c in COMMANDS)])
def test_dash_h_is_help_and_flags_have_no_placeholder(command):
    short = runner.invoke(app, [*command, "-h"])
    assert short.exit_code == 0 and short.output == runner.invoke(app, [*command,
                                                                        "--help"]).output
    assert "<bool>" not in short.output
    assert "-h, --help" in short.output


def test_command_summaries_are_whole_sentences():
    listing = runner.invoke(app, ["--help"]).output.split("Commands:")[1]
    lines = [ln.strip() for ln in listing.splitlines() if ln.strip()]
    assert len(lines) == len(COMMANDS)
    assert all(ln.endswith(".") and not ln.endswith("...") for ln in lines), lines


def test_shell_completion():
    top = runner.invoke(app, ["--help"]).output
    assert "--install-completion" in top and "--show-completion" in top
    res = runner.invoke(app, ["--show-completion", "bash"])
    assert res.exit_code == 0 and "_COMPLETE" in res.output and "complete" in res.output


def test_global_flags_after_the_subcommand(tmp_path):
    args = ["simulate", "--model", str(tmp_path / "none.toml"), "--out",
            str(tmp_path / "o.csv")]
    loud = runner.invoke(app, [*args, "--debug"])
    assert loud.exit_code == 2 and "Traceback" in loud.output and "InputError" in loud.output
    log = tmp_path / "log.csv"
    log.write_text("t,q2\n" + "".join(f"{i},0\n" for i in range(12)))
    noted = runner.invoke(app, ["columns", str(log)])
    quiet = runner.invoke(app, ["columns", str(log), "-q"])
    assert quiet.exit_code == 0 and quiet.stdout == noted.stdout
    assert "note:" not in quiet.stderr


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stdin")
    (path,) = synthesize_logs(load_rig(RIG), load_rig(ROOT / "data" / "truth.toml"), out,
                              SynthSettings(specs=(LogSpec("short.csv.gz", 5.0, 25.0,
                                                           q0=-0.2),)))
    return path


def test_identify_reads_a_log_from_standard_input(tmp_path, short_log):
    """``identify -``: the gzip log piped in, buffered in a private temporary folder that
    is gone afterwards; the model to standard output (``--out -``), the table on stderr;
    the same model as from the file, its input named ``<stdin>``."""
    before = set(Path(tempfile.gettempdir()).glob("pvtool-stdin-*"))
    piped = pvtool("identify", "-", "--rig", str(RIG), "--out", "-", "--date", "2026-01-01",
                   "--no-cross-validate", stdin=short_log.read_bytes())
    assert piped.returncode == 0, piped.stderr.decode()
    assert set(Path(tempfile.gettempdir()).glob("pvtool-stdin-*")) == before
    model = piped.stdout.decode()
    assert model.startswith("# pvtool rig parameters") and "beta  " in piped.stderr.decode()
    assert 'path = "<stdin>"' in model
    res = pvtool("identify", str(short_log), "--rig", str(RIG), "--out",
                 str(tmp_path / "m.toml"), "--date", "2026-01-01", "--no-cross-validate")
    assert res.returncode == 0
    from_file = (tmp_path / "m.toml").read_text()
    strip = [ln for ln in model.splitlines() if "path = " not in ln]
    assert strip == [ln for ln in from_file.splitlines() if "path = " not in ln]


def test_a_bad_log_on_standard_input_is_named_stdin():
    res = pvtool("identify", "-", "--rig", str(RIG), "--out", "-",
                 stdin=b"t,q2\n" + b"".join(b"%d,0\n" % i for i in range(12)))
    assert res.returncode == 2 and res.stdout == b""
    (line,) = res.stderr.decode().splitlines()
    assert line.startswith("error: <stdin>: ") and "missing required columns" in line


def test_simulate_one_run_to_standard_output(tmp_path):
    res = pvtool("simulate", "--model", str(RIG), "--out", "-", "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr.decode()
    frame = pd.read_csv(io.BytesIO(res.stdout), comment="#")
    assert {"t", "q", "v1"} <= set(frame.columns) and len(frame) > 1000
    assert b"max|z1|" in res.stderr and not list(tmp_path.iterdir())
    matrix = runner.invoke(app, ["simulate", "--model", str(RIG), "--matrix", "--out", "-"])
    assert matrix.exit_code == 2 and "--matrix writes a folder" in matrix.output


def test_floor_to_standard_output(tmp_path):
    """floor.json on standard output (`--out -`), the result line on standard error,
    nothing written to the folder (a few IPOPT iterations of a short move)."""
    import json

    traj = tmp_path / "short.toml"
    traj.write_text('[trajectory]\nname = "short"\nq0 = -0.2\ndq = 0.04\nvmax = 0.3\n'
                    'amax = 1.5\njmax = 20.0\nt_up = 0.1\nt_down = 0.6\nt_end = 1.2\n')
    res = pvtool("floor", "--model", str(RIG), "--trajectory", str(traj), "--payload", "25",
                 "--max-iter", "3", "--starts", "regeneration", "--out", "-", cwd=tmp_path)
    assert res.returncode == 0, res.stderr.decode()
    doc = json.loads(res.stdout)
    assert doc["scenario"] == "short_25kg" and doc["iterations"] == 3
    assert b"short_25kg:" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.toml"]
