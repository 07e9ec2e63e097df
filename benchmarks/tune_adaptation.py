"""The procedure behind the default adaptation rates (pvtool.control.settings).

    python benchmarks/tune_adaptation.py [--tc 0.1]

Each estimate is adapted in normalised form d_i = (theta_i - c_i) / s_i (the centre and
half-width of its projection box), with d_i' = gamma_i s_i tau_i. The rate gamma_i is
chosen so that, under a typical error of *its* parameter, the estimate would cross its
box's half-width in ``tc`` seconds at the initial adaptation speed:

1. a reference experiment per parameter on the paper's slow move: the plant differs from
   the controller's model by a typical error of that parameter (th1: an unknown 25 kg
   payload; th2: damping x1.2; th3: boom gravity x1.2; th4 and the regulators' thb: beta
   x0.7; th5, th6 and the regulators' thQ: every flow gain x0.85);
2. the run with only that rate switched on, at a probe value small enough that the
   estimate moves less than 5 % of its half-width (the linear regime);
3. R_i = |d_i(t1) - d_i(t0)| / (active time) / gamma_probe over the first move, the
   normalised adaptation function's mean magnitude; gamma_i = 1 / (tc R_i).

th5 (the head side's flow-map error) acts as an integral action on the force error z3,
so its rate has a second rule, printed below the table: the PI loop z3' = -k z3 + c1 th5~,
th5~' = -Gamma5 c1 z3 critically damped, Gamma5 = k^2 / (4 c1^2), with k = k3 / 0.65 (the
effective gain k3 th4 / th4_min at th4 = beta) and c1 = A1 / V1 at mid-stroke.

The last column is the default of pvtool/control/settings.py. The defaults were set from
this procedure at an earlier state of the controller; rerun, it prints what it gives
now (docs/control.md, "Adaptation", says how far apart they are and what that changes).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from pvtool.control.registry import build_controller
from pvtool.control.settings import ArcGains, ControllerSettings, RegulatorSettings
from pvtool.control.trajectory import get_trajectory, moving_intervals
from pvtool.errors import NumericalError
from pvtool.model.plant import PlantParams, make_plant
from pvtool.model.rigfile import load_rig
from pvtool.sim.engine import Engine, SimConfig

RIG = load_rig(Path(__file__).resolve().parent.parent / "data" / "rig.toml")


def _scaled_valves(rig, factor):
    return tuple(dataclasses.replace(v, K=tuple(k * factor for k in v.K)) for v in rig.valves)


def experiment(name: str):
    """(plant rig, payload kg) of the reference experiment of parameter ``name``."""
    arm, fluid = RIG.arm, RIG.fluid
    if name == "th1":
        return RIG, 25.0
    if name == "th2":
        return dataclasses.replace(RIG, arm=dataclasses.replace(arm, Df=1.2 * arm.Df)), 0.0
    if name == "th3":
        return dataclasses.replace(RIG, arm=dataclasses.replace(arm, Gc0=1.2 * arm.Gc0)), 0.0
    if name in ("th4", "thb"):
        return dataclasses.replace(RIG, fluid=dataclasses.replace(fluid, beta=0.7 * fluid.beta)
                                   ), 0.0
    return dataclasses.replace(RIG, valves=_scaled_valves(RIG, 0.85)), 0.0


def probe(name: str, gamma: float):
    """Normalised movement of the estimate over the first move and the active time."""
    plant, mL = experiment(name)
    arc = ArcGains(gamma=(0.0,) * 6, load_init=False)
    reg = RegulatorSettings(gamma_p=(0.0, 0.0), kp=140.0)
    if name in ("th1", "th2", "th3", "th4", "th5", "th6"):
        i = int(name[2]) - 1
        arc = dataclasses.replace(arc, gamma=tuple(gamma if j == i else 0.0 for j in range(6)))
        col = name
    else:
        reg = dataclasses.replace(reg, gamma_p=(gamma, 0.0) if name == "thb" else (0.0, gamma))
        col = "thp1" if name == "thb" else "thp2"
    st = ControllerSettings(arc=arc, regulator=reg)
    tr = get_trajectory("slow")
    ctrl = build_controller("offside", RIG, tr, st)
    pl = make_plant(ctrl.plant_kind)
    pp = PlantParams(plant, mL=mL)
    try:
        frame = Engine(pl, ctrl, pp, SimConfig()).run(pl.initial_state(tr.q0, pp), tr.t_end,
                                                      pp).frame
    except NumericalError:  # far beyond the linear regime
        return float("inf"), 1.0
    t0, t1 = moving_intervals(tr)[0]
    sel = (frame["t"] >= t0) & (frame["t"] <= t1)
    est = frame.loc[sel, col].to_numpy()
    active = float(np.sum(frame.loc[sel, "mode"].to_numpy() != 8) * 1e-3)
    lo, hi = _box(name)
    return abs(est[-1] - est[0]) / (0.5 * (hi - lo)), active


def _box(name: str):
    g = ArcGains()
    beta = RIG.fluid.beta
    b_lo, b_hi = g.beta_bounds[0] * beta, g.beta_bounds[1] * beta
    q_hi = b_hi * g.Qn_max
    return {"th1": g.th1_bounds, "th2": g.th2_bounds, "th3": g.th3_bounds,
            "th4": (b_lo, b_hi), "th5": (-q_hi, q_hi), "th6": (-q_hi, q_hi),
            "thb": (b_lo, b_hi), "thQ": (-q_hi, q_hi)}[name]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tc", type=float, default=0.1, help="crossing time of the half-width "
                    "at the initial adaptation speed, s")
    a = ap.parse_args()
    g, r = ArcGains(), RegulatorSettings()
    defaults = dict(zip(("th1", "th2", "th3", "th4", "th5", "th6"), g.gamma, strict=True))
    defaults.update(thb=r.gamma_p[0], thQ=r.gamma_p[1])
    print(f"{'estimate':9s}{'probe':>10s}{'moved':>9s}{'R':>11s}{'gamma':>11s}{'default':>11s}")
    for name in ("th1", "th2", "th3", "th4", "th5", "th6", "thb", "thQ"):
        gamma = 1e-12
        for _ in range(12):  # the largest probe in the linear regime (moves < 5 %)
            moved, active = probe(name, gamma)
            if moved > 0.05 or gamma > 1e3:
                gamma /= 10.0
                moved, active = probe(name, gamma)
                break
            gamma *= 10.0
        R = moved / active / gamma
        rate = f"{1.0 / (a.tc * R):11.2e}" if moved > 1e-6 else f"{'(no move)':>11s}"
        print(f"{name:9s}{gamma:10.1e}{moved:9.4f}{R:11.3e}{rate}{defaults[name]:11.2e}")
    cyl = RIG.cylinder
    k = g.k3 / g.beta_bounds[0]
    c1 = cyl.A1 / (cyl.Vh1 + cyl.A1 * cyl.stroke / 2)
    s5 = 0.5 * (_box("th5")[1] - _box("th5")[0])
    print(f"th5, PI rule: k = {k:.1f} 1/s, c1 = {c1:.3f} 1/m, Gamma5 = k^2/(4 c1^2) = "
          f"{k**2 / (4 * c1**2):.3g}, gamma5 = Gamma5 / s5^2 = {k**2 / (4 * c1**2) / s5**2:.2e}"
          f" (default {defaults['th5']:.2e})")
    print("thb: the default is th4's rate (the same quantity, beta); th2, th3, th6 and thQ "
          "are 0 by default (pvtool/control/settings.py says why)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
