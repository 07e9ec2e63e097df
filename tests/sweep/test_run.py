"""Tests of pvtool.sweep.run: a task's runs share one engine per controller side and
give what a run of its own gives."""

from __future__ import annotations

import numpy as np
from sweepcase import RIG, write_spec

from pvtool.model.rigfile import load_rig
from pvtool.sim.metrics import FRAME_COLUMNS, run_metrics
from pvtool.sim.scenario import run_scenario
from pvtool.sweep.design import make_design
from pvtool.sweep.run import _metric_values, make_tasks, run_chunk, run_scenario_of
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
        assert np.array_equal(row.metrics, _metric_values(run_metrics(alone.columns)),
                              equal_nan=True), plan
    assert len({r.metrics[0] for r in rows}) == len(rows)  # max |z1| differs run to run
