"""A sweep's size planned from the spec alone (pvtool.sweep.budget) is the size of the
design, the tasks and the results table it then makes, for every design kind."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from sweepcase import DATA, RIG, TINY_SPEC, write_spec

from pvtool.model.rigfile import load_rig
from pvtool.sweep import budget
from pvtool.sweep.design import make_design
from pvtool.sweep.results import results_table
from pvtool.sweep.run import METRICS, TEXT_METRICS, RunRow, make_tasks, plan_runs
from pvtool.sweep.spec import load_spec

SPECS = {"sobol": None, "lhs": DATA / "sweeps" / "robustness.toml",
         "corners": DATA / "sweeps" / "corners.toml"}


@pytest.mark.parametrize("kind", sorted(SPECS))
def test_the_planned_size_is_the_sweep_made(tmp_path: Path, kind: str) -> None:
    path = SPECS[kind] or write_spec(tmp_path, TINY_SPEC)
    spec = load_spec(path)
    size = budget.sweep_size(spec)
    design = make_design(spec)
    tasks = make_tasks(spec, design, load_rig(RIG))
    plans = plan_runs(spec, design)
    rows = {p.run: RunRow(p.run, "ok", "", (1.0,) * len(METRICS), 0.1,
                          ("",) * len(TEXT_METRICS)) for p in plans}
    frame = results_table(spec, design, plans, rows).frame
    assert (size.sets, size.runs, size.tasks) == (design.n_sets, len(plans), len(tasks))
    assert size.columns == frame.shape[1], list(frame.columns)
    assert size.memory >= size.runs * size.columns * budget.MEMORY_BYTES_PER_CELL
    assert size.disk == (size.runs * size.columns * budget.DISK_BYTES_PER_CELL
                         + size.tasks * budget.DISK_BYTES_PER_CHUNK)


def test_most_samples_is_the_largest_that_fits(tmp_path: Path) -> None:
    lhs = load_spec(SPECS["lhs"])
    limit = 10**8
    n = budget.most_samples(lhs, lambda s: s.memory <= limit)
    assert budget.sweep_size(lhs, n).memory <= limit < budget.sweep_size(lhs, n + 1).memory
    sobol = load_spec(write_spec(tmp_path, TINY_SPEC))
    m = budget.most_samples(sobol, lambda s: s.memory <= limit)
    assert m == 2 ** int(math.log2(m))  # Saltelli's design takes powers of 2
    assert budget.sweep_size(sobol, m).memory <= limit < budget.sweep_size(sobol, 2 * m).memory
    assert budget.most_samples(lhs, lambda s: False) == 0
