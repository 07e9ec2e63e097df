"""Whole sweeps of the tiny spec through the real CLI and :func:`execute`: identical
reruns, resume after an interruption, failed runs recorded, folder rules."""

from __future__ import annotations

import csv
import json
import shlex
import shutil

import pandas as pd
import pytest
from sweepcase import RIG, TINY_SPEC, write_spec
from typer.testing import CliRunner

from pvtool.cli import app
from pvtool.errors import InputError
from pvtool.model.rigfile import load_rig
from pvtool.sim.metrics import ESTIMATES
from pvtool.sweep.driver import SweepJob, execute
from pvtool.sweep.results import CHUNK_DIR, read_table
from pvtool.sweep.run import inline_executor
from pvtool.sweep.spec import load_spec
from pvtool.sweep.worst import rerun_command, worst_runs

runner = CliRunner()


def _sweep(*args: str):
    return runner.invoke(app, ["--quiet", "sweep", "--model", str(RIG), *args])


def _swept(folder, text: str, out: str):
    """The spec ``text`` swept through the CLI into ``folder / out`` with one worker:
    the CLI's output and the results frame."""
    spec = write_spec(folder, text)
    res = _sweep("--spec", str(spec), "--out", str(folder / out), "--workers", "1")
    assert res.exit_code == 0, res.output
    return res.output, read_table(folder / out).frame


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """The tiny sweep run once through the CLI with one worker: (spec path, folder)."""
    folder = tmp_path_factory.mktemp("sweep")
    spec = write_spec(folder)
    res = _sweep("--spec", str(spec), "--out", str(folder / "a"), "--workers", "1")
    assert res.exit_code == 0, res.output
    return spec, folder / "a"


def test_outputs_and_identical_rerun(first, tmp_path):
    spec, a = first
    f = read_table(a).frame
    assert len(f) == 20 and list(f["run"]) == list(range(20))
    assert (f["status"] == "ok").all() and f["max_abs_z1"].gt(0).all()
    assert (f["Tc"] == 30.0).all() and f["payload"].between(0, 25).all()
    for k in ("offside_dev_rms", "offside_dev_max", "n_switches", "n_short_modes",
              "E_supply_final_hold", "estimate_swings"):
        assert f[k].notna().all() and f[k].ge(0).all(), k
    assert f["offside_dev_max"].ge(f["offside_dev_rms"]).all()
    assert set(f["estimate_swings_of"]) <= {"", *ESTIMATES}
    with (a / "results.csv").open(newline="") as fh:
        row = next(csv.DictReader(fh))
    assert all(row[k].isdigit() for k in ("n_switches", "n_short_modes", "estimate_swings"))
    doc = json.loads((a / "sweep.json").read_text())
    assert doc["runs"] == 20 and doc["seed"] == 3 and doc["design"] == "sobol"
    assert set(doc["versions"]) >= {"pvtool", "numpy", "scipy", "casadi"}
    assert doc["timings"]["run_s"] > 0
    sens = pd.read_csv(a / "sensitivity.csv")
    assert set(sens["parameter"]) == {"beta", "K", "payload"} and len(sens) == 9
    res = _sweep("--spec", str(spec), "--out", str(tmp_path / "b"), "--workers", "1")
    assert res.exit_code == 0, res.output
    for name in ("results.csv", "sensitivity.csv", "results.parquet"):
        assert (tmp_path / "b" / name).read_bytes() == (a / name).read_bytes(), name


def test_two_local_workers_give_the_same_results(first, tmp_path):
    # spawned worker processes, each loading the engine from the shared compile cache
    spec, a = first
    res = _sweep("--spec", str(spec), "--out", str(tmp_path / "w2"), "--workers", "2")
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "w2" / "sweep.json").read_text())
    assert doc["execution"] == "local, 2 workers", doc["execution"]
    for name in ("results.csv", "sensitivity.csv", "results.parquet"):
        assert (tmp_path / "w2" / name).read_bytes() == (a / name).read_bytes(), name


def test_existing_folder_needs_resume_or_force(first):
    spec, a = first
    res = _sweep("--spec", str(spec), "--out", str(a))
    assert res.exit_code == 2 and "--resume" in res.output and "--force" in res.output
    other = write_spec(spec.parent, TINY_SPEC.replace("seed = 3", "seed = 4"), "other.toml")
    res = _sweep("--spec", str(other), "--out", str(a), "--resume")
    assert res.exit_code == 2 and "another sweep" in res.output


class _Stop(Exception):
    pass


def test_resume_after_interruption(first, tmp_path):
    spec_path, a = first
    spec, model = load_spec(spec_path), load_rig(RIG)
    job = SweepJob(spec=spec, model=model, model_path=RIG, out=tmp_path / "c")

    def stop_after_two(index: int) -> None:
        if index == 1:
            raise _Stop

    with pytest.raises(_Stop):
        execute(job, inline_executor, on_chunk=stop_after_two)
    assert len(list((tmp_path / "c" / CHUNK_DIR).glob("chunk_*.json"))) == 2
    assert not (tmp_path / "c" / "results.csv").exists()
    ran = []

    def counting(tasks):
        ran.extend(t.index for t in tasks)
        return inline_executor(tasks)

    with pytest.raises(InputError, match="--resume"):
        execute(job, counting)
    out = execute(SweepJob(spec=spec, model=model, model_path=RIG, out=tmp_path / "c",
                           resume=True), counting)
    assert ran == [2, 3, 4] and (out.ran, out.resumed) == (12, 8)
    assert (tmp_path / "c" / "results.csv").read_bytes() == (a / "results.csv").read_bytes()


def test_resume_refuses_chunks_of_other_metrics(first, tmp_path):
    # a chunk of a pvtool that kept fewer metrics, under the same fingerprint
    spec_path, a = first
    shutil.copytree(a / CHUNK_DIR, tmp_path / "g" / CHUNK_DIR)
    path = sorted((tmp_path / "g" / CHUNK_DIR).glob("chunk_*.json"))[0]
    doc = json.loads(path.read_text())
    for r in doc["rows"]:
        r["metrics"] = r["metrics"][:10]
    path.write_text(json.dumps(doc))
    job = SweepJob(spec=load_spec(spec_path), model=load_rig(RIG), model_path=RIG,
                   out=tmp_path / "g", resume=True)
    with pytest.raises(InputError, match="other metrics") as err:
        execute(job, inline_executor)
    assert str(path) in str(err.value)


def test_failed_runs_recorded_sweep_goes_on(tmp_path):
    text = (TINY_SPEC.replace('"sobol"', '"random"').replace("samples = 4", "samples = 6")
            .replace("beta = {uniform = [0.7, 1.3]}", "beta = {loguniform = [1.0, 3000.0]}"))
    output, f = _swept(tmp_path, text, "d")
    bad, good = f[f["status"] == "failed"], f[f["status"] == "ok"]
    assert len(bad) and len(good) and len(f) == 6
    # the stiffest plant (beta x 2114, 1.5e12 Pa) once ran until it diverged; beyond the
    # plausible bulk modulus it is now refused before running, a failed run all the same
    assert bad["reason"].str.contains("fluid.beta").all(), bad["reason"]
    assert bad["reason"].str.contains("plausible range").all()
    assert bad["beta"].min() > good["beta"].max()  # the stiff plants fail, not others
    assert bad["max_abs_z1"].isna().all()
    assert f"{len(bad)} failed" in output


def test_worst_run_reruns_as_one_simulate(first, tmp_path, monkeypatch):
    spec_path, a = first
    spec = load_spec(spec_path)
    f = read_table(a).frame
    worst = worst_runs(f)
    assert len(worst) == 3 and worst["max_abs_z1"].iloc[0] == f["max_abs_z1"].max()
    row = worst.iloc[0]
    cmd = shlex.split(rerun_command(spec, row, str(RIG), a))
    assert cmd[:2] == ["pvtool", "simulate"]
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, cmd[1:])
    assert res.exit_code == 0, res.output
    run = pd.read_csv(tmp_path / cmd[-1], comment="#")
    assert run["z1"].abs().max() == pytest.approx(row["max_abs_z1"], rel=1e-9)


@pytest.mark.parametrize(("args", "needle"), [
    (["--workers", "0"], "--workers"),
    (["--scheduler", "host:8786"], "--scheduler"),
    (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers"),
    (["--resume", "--force"], "--resume"),
])
def test_bad_execution_options(first, tmp_path, args, needle):
    spec, _ = first
    res = _sweep("--spec", str(spec), "--out", str(tmp_path / "e"), *args)
    assert res.exit_code == 2, res.output
    assert needle in res.output and "Traceback" not in res.output


def test_corners_sweep_through_the_cli(tmp_path):
    # two plants (one parameter, beta at each end) on the short move: two short runs
    text = (TINY_SPEC.replace('"sobol"', '"corners"').replace("samples = 4\n", "")
            .replace("K = {uniform = [0.85, 1.15]}\npayload = {uniform = [0.0, 25.0]}\n", ""))
    _, f = _swept(tmp_path, text, "k")
    assert list(f["beta"]) == [1.3, 0.7] and (f["status"] == "ok").all()
    assert f["max_abs_z1"].iloc[0] != f["max_abs_z1"].iloc[1]
    doc = json.loads((tmp_path / "k" / "sweep.json").read_text())
    assert doc["design"] == "corners" and doc["spec"]["samples"] == 2 and doc["runs"] == 2
    assert not (tmp_path / "k" / "sensitivity.csv").exists()
