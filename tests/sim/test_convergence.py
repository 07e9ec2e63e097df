"""The engine's default step choice is converged on the matrix's hardest runs: every run
metric within 1 % (2 kPa for the off-side pressures) of the same run at 4x finer steps
and of the run with 40 fixed substeps (docs/engine.md, "Accuracy").

"4x finer" is ``SimConfig(refine=4)``: the default's choice in every period, with four
times its substeps (a split period split at the same time). The runs, picked by
measurement on the CLI's 40-run matrix (``python benchmarks/convergence.py``):

* ``fast_25kg_offside``: the nominal fast move with 25 kg, whose off-side peak (73.5 kPa
  at every finer step) must stay under 250 kPa; the stability bound alone (one RK4 step
  per period where a valve crosses its deadband) leaves its final |z1| 1.1 % off;
* ``fast_25kg_ls_offside``: the load-sensing pump's pressure rate jumps where a supply
  path crosses its deadband; a split that let either side's RK4 stages see the other's
  rate moves its off-side peak (240 kPa) by several kPa;
* ``fast_0kg_constp0``: the other controller's structure, on the move whose final |z1|
  the stability bound alone leaves 1.1 % off too.

Each controller and supply compiles its own engine structures. The matrix's other runs
are within the bound too, but for metrics that are ill-conditioned (they move out of it
between 4x and 16x finer steps, or with the payload 1e-9 kg heavier): all of them the
conventional valve's switch counts, final errors and a few max |z1|.
"""

from __future__ import annotations

import pytest

from pvtool.control.trajectory import get_trajectory
from pvtool.model.params import Rig
from pvtool.sim.engine import SimConfig
from pvtool.sim.metrics import RunMetrics, run_metrics
from pvtool.sim.scenario import Scenario, run_scenario

#: The metrics the bound is on, and whether each is an off-side pressure (2 kPa).
METRICS = {"max_abs_z1": False, "final_abs_z1": False, "offside_dev_rms": True,
           "offside_dev_max": True, "E_supply": False, "n_switches": False}
#: The default step choice, the same at 4x finer steps, and 40 fixed substeps.
CONFIGS = {"default": SimConfig(), "4x finer": SimConfig(refine=4),
           "fixed 40": SimConfig(adaptive=False, substeps=40)}
#: The hardest runs (module docstring): trajectory, payload (kg), controller, supply.
CASES = {"fast_25kg_offside": ("fast", 25.0, "offside", "constant"),
         "fast_25kg_ls_offside": ("fast", 25.0, "offside", "load-sensing"),
         "fast_0kg_constp0": ("fast", 0.0, "constp0", "constant")}


def within(name: str, a: float | None, b: float | None) -> bool:
    """Whether ``a`` is within the bound of ``b`` (both None: no such figure)."""
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= (2.0e3 if METRICS[name] else 0.01 * abs(b))


def _metrics(sc: Scenario) -> dict[str, RunMetrics]:
    return {name: run_metrics(run_scenario(sc, cfg).frame) for name, cfg in CONFIGS.items()}


@pytest.fixture(scope="module")
def runs(rig: Rig) -> dict[str, dict[str, RunMetrics]]:
    """Each case's metrics under each of :data:`CONFIGS`."""
    return {label: _metrics(Scenario(model=rig, trajectory=get_trajectory(t), payload=m,
                                     controller=c, supply=s))
            for label, (t, m, c, s) in CASES.items()}


@pytest.mark.parametrize("reference", ["4x finer", "fixed 40"])
@pytest.mark.parametrize("case", list(CASES))
def test_default_is_within_the_bound_of_finer_steps(runs, case: str, reference: str) -> None:
    got, ref = runs[case]["default"], runs[case][reference]
    off = {m: (getattr(got, m), getattr(ref, m)) for m in METRICS
           if not within(m, getattr(got, m), getattr(ref, m))}
    assert not off, f"{case}: default vs {reference}: {off}"


def test_nominal_fast_move_offside_peak_under_its_bound(runs) -> None:
    """The fast move with 25 kg on the nominal plant: off-side peak under 250 kPa at every
    step choice (docs/control.md, "Robust coordination")."""
    for name, m in runs["fast_25kg_offside"].items():
        assert m.offside_dev_max < 2.5e5, name
