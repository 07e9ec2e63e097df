"""Robustness of the ARC controllers (issue 10): the simulated plant differs from the
controller's model by beta x0.7 / x1.3, every flow gain x0.85 / x1.15, the boom's gravity
torque Gc0 and damping Df x0.8 / x1.2, and has a Coulomb friction of 30 N m (plant
only), with the payload unknown to the controller. Prints max |z1| and final |z1| for
every corner, trajectory, payload and controller, measured now (bound: the paper's
0.01 rad).

Usage: python benchmarks/robustness.py [--controllers offside,constp0,conventional]
(default: the controllers of the paper's matrix)
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time
from pathlib import Path

from pvtool.control.registry import get_spec, matrix_controllers
from pvtool.control.trajectory import PRESETS
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig
from pvtool.sim.scenario import Scenario, run_scenario

#: Coulomb friction of the perturbed plants, N m.
FRICTION = 30.0


def perturbed(rig: Rig, beta_factor: float, gain_factor: float, arm_factor: float = 1.0,
              friction: float = FRICTION) -> Rig:
    """``rig`` with beta, every flow table (cartridges and four-way valve), Gc0 and Df
    scaled, and a Coulomb friction torque (N m)."""
    def scale(v):
        return dataclasses.replace(v, K=tuple(k * gain_factor for k in v.K))

    arm = dataclasses.replace(rig.arm, Gc0=rig.arm.Gc0 * arm_factor,
                              Df=rig.arm.Df * arm_factor)
    return dataclasses.replace(
        rig, fluid=dataclasses.replace(rig.fluid, beta=rig.fluid.beta * beta_factor),
        valves=tuple(scale(v) for v in rig.valves), conventional=scale(rig.conventional),
        arm=arm, friction=dataclasses.replace(rig.friction, Tc=friction))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controllers", default=",".join(matrix_controllers()))
    args = ap.parse_args()
    names = args.controllers.split(",")
    for name in names:
        get_spec(name)  # InputError listing the names for an unknown one
    rig = load_rig(Path(__file__).resolve().parents[1] / "data" / "rig.toml")
    t0 = time.perf_counter()
    worst: dict[str, float] = {}
    print(f"{'trajectory':<6}{'kg':>4} {'beta':>5} {'gain':>5} {'Gc,Df':>5}  "
          f"{'controller':<13}{'max|z1| mrad':>13}{'final mrad':>12}")
    for traj, mL, bf, gf, af in itertools.product(("slow", "fast"), (0.0, 25.0), (0.7, 1.3),
                                                  (0.85, 1.15), (0.8, 1.2)):
        plant = perturbed(rig, bf, gf, af)
        for name in names:
            sc = Scenario(model=rig, trajectory=PRESETS[traj], payload=mL, controller=name,
                          plant=plant)
            f = run_scenario(sc).frame
            z = f["z1"].abs()
            worst[name] = max(worst.get(name, 0.0), float(z.max()))
            print(f"{traj:<6}{mL:>4.0f} {bf:>5.2f} {gf:>5.2f} {af:>5.2f}  {name:<13}"
                  f"{z.max() * 1e3:>13.3f}{z.iloc[-1] * 1e3:>12.4f}")
    for name, w in worst.items():
        print(f"worst max|z1| {name}: {w * 1e3:.3f} mrad (bound 10 mrad)")
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
