"""The engine's default step choice is converged on the matrix's hardest runs: every run
metric within 1 % (2 kPa for the off-side pressures) of the same run at 4x finer steps
and of the run with 40 fixed substeps (docs/engine.md, "Accuracy").

"4x finer" is ``SimConfig(refine=4)``: the default's choice in every period, with four
times its substeps (a split period split at the same time). The runs, picked by
measurement on the CLI's 40-run matrix (``python benchmarks/convergence.py``):

* ``fast_25kg_offside``: the R2/R1 chatter ending the raise decides R3 at 1.448 s by
  0.1 % of the rest speed ``v_rest``; one period later it traps other pressures for the
  hold and the lowering's off-side peak changes from 326 to 215 kPa. A choice by
  stability alone (one RK4 step per period there) misses it: the deadband crossings
  alone leave 2 % of ``v_rest`` in the cylinder speed;
* ``fast_25kg_ls_offside``: the load-sensing pump's pressure rate jumps where a supply
  path crosses its deadband (23 split periods); a split that let either side's RK4
  stages see the other's rate moved the off-side peak (2.4 MPa) by 4 kPa.

Both use one controller, so the test compiles three engine structures. The matrix's
other runs are within the bound too (the stiffest, ``fast_0kg_ls_constp0``, with 5
substeps per period on average, among them), but for metrics that are ill-conditioned
(they move out of it between 4x and 16x finer steps, or with the payload 1e-9 kg
heavier: the conventional valve's switch counts and final errors and a few others) and
the off-side peak of ``slow_0kg_overrunning-load_offside``, which is sampled at a mode
switch: the last test keeps it as an expected failure.
"""

from __future__ import annotations

import pytest

from pvtool.control.trajectory import get_trajectory
from pvtool.model.params import Rig
from pvtool.sim.engine import SimConfig
from pvtool.sim.matrix import overrunning_case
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
         "fast_25kg_ls_offside": ("fast", 25.0, "offside", "load-sensing")}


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


def test_the_hard_run_of_the_issue_takes_the_accurate_branch(runs) -> None:
    """The off-side peak of the fast 25 kg raise is 326 kPa at every fine step (215 kPa
    when R3 is decided one period late)."""
    m = runs["fast_25kg_offside"]
    assert m["4x finer"].offside_dev_max > 3.0e5
    assert abs(m["default"].offside_dev_max - m["4x finer"].offside_dev_max) <= 2.0e3


@pytest.mark.xfail(strict=True, reason=(
    "the off-side peak is sampled at the T1 -> T2 switch of 3.61 s, where P1 moves 18 kPa "
    "per period: 982.9 against 980.1 kPa at 4x and 16x finer steps and at 40 fixed "
    "substeps, which agree within 10 Pa. It depends on pressure errors of 0.5-4 Pa per "
    "period (at one step) over 3.40-3.43 s, about the default's 1 Pa tolerance: at "
    "0.3 Pa it is 983.0, at 0.1 Pa 981.1 kPa, at 3 Pa the switch comes one period early "
    "(962.1 kPa)"))
def test_overrunning_offside_peak_within_2_kpa(rig: Rig) -> None:
    sc = overrunning_case(get_trajectory("slow"))
    m = _metrics(Scenario(model=rig, trajectory=sc.trajectory, disturbance=sc.disturbance,
                          name=sc.name, controller="offside", supply="constant"))
    assert within("offside_dev_max", m["default"].offside_dev_max,
                  m["4x finer"].offside_dev_max)
