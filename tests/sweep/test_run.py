"""Tests of pvtool.sweep.run: a task's runs share one engine per controller side and
give what a run of its own gives."""

from __future__ import annotations

import numpy as np
from sweepcase import RIG, write_spec

from pvtool.model.rigfile import load_rig
from pvtool.sim.metrics import FRAME_COLUMNS, run_metrics
from pvtool.sim.scenario import estimate_bounds_of, run_scenario
from pvtool.sweep.design import make_design
from pvtool.sweep.run import (
    METRICS,
    ProcessExecutor,
    _metric_values,
    make_tasks,
    run_chunk,
    run_scenario_of,
    started,
)
from pvtool.sweep.spec import load_spec


def test_a_task_on_one_engine_gives_each_run_s_own_metrics(tmp_path) -> None:
    """Each run of a task on the engine the task made for its first run: the same
    metrics, bit for bit, as the run on an engine of its own (its own plant as the
    template); the runs' plants differ, so a reused plant would show."""
    spec = load_spec(write_spec(tmp_path))
    model = load_rig(RIG)
    task = make_tasks(spec, make_design(spec), model)[0]
    rows = run_chunk(task).rows
    assert [r.status for r in rows] == ["ok"] * len(task.runs) and len(rows) >= 3
    for plan, values, row in zip(task.runs, task.values, rows, strict=True):
        sc = run_scenario_of(model, spec.scenarios[plan.scenario], plan.controller, values)
        alone = run_scenario(sc, task.config, columns=FRAME_COLUMNS)
        m = run_metrics(alone.columns, bounds=estimate_bounds_of(sc))
        assert np.array_equal(row.metrics, _metric_values(m), equal_nan=True), plan
        assert row.text == (m.estimate_swings_of or "",)
        assert not np.isnan(row.metrics[METRICS.index("estimate_swings")])
    assert len({r.metrics[0] for r in rows}) == len(rows)  # max |z1| differs run to run


def test_workers_started_ahead_serve_the_call(tmp_path) -> None:
    """ProcessExecutor.started spawns its workers before any task (while the main
    process warms the engines) and the call runs every task on those same processes,
    with the rows run_chunk gives here; the worker does not import pandas (it starts
    0.4 s sooner). Without started() a call starts and stops processes of its own."""
    spec = load_spec(write_spec(tmp_path))
    tasks = make_tasks(spec, make_design(spec), load_rig(RIG))[:3]
    here = {t.index: run_chunk(t).rows for t in tasks}
    ex = ProcessExecutor(2)
    with started(ex):
        pool = ex._pool
        assert pool is not None and len(pool._processes) == 2  # spawned, no task given
        pids = set(pool._processes)
        got = {r.index: r.rows for r in ex(tasks)}
        assert set(pool._processes) == pids
        assert not pool.submit(eval, "'pandas' in __import__('sys').modules").result()
    assert ex._pool is None
    assert {i: [(r.run, r.status, r.metrics) for r in rows] for i, rows in got.items()} == \
        {i: [(r.run, r.status, r.metrics) for r in rows] for i, rows in here.items()}
    again = {r.index for r in ex(tasks)}
    assert again == set(here) and ex._pool is None


def test_valve_bandwidth_changes_the_plant_only(tmp_path) -> None:
    spec = load_spec(write_spec(tmp_path))
    model = load_rig(RIG)
    sc = run_scenario_of(model, spec.scenarios[0], "offside", {"wv": 0.6, "beta": 1.1})
    assert sc.model == model
    assert sc.plant.valve_dynamics.wv == 0.6 * model.valve_dynamics.wv
    assert sc.plant_rig.valve_dynamics.wv == sc.plant.valve_dynamics.wv
