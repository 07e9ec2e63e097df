"""Settings of the ARC controllers: gains, adaptation, regulators, modes, valve level.

:class:`ControllerSettings` groups everything a user may tune (``pvtool simulate --gains
gains.toml``): the motion controller's feedback gains, adaptation rates and bounds
(:class:`ArcGains`), the off-side pressure regulators (:class:`RegulatorSettings`), the
working-mode thresholds (:class:`~pvtool.control.modes.ModeThresholds`) and the valve
level (:class:`ValveLevelSettings`). Every field is a number (booleans are 0/1 switches),
so a new setting never recompiles the engine. Units and meaning are in each field's
metadata (``unit``, ``doc``), which the gains file writer prints.

Adaptation rates are *normalised*: each estimate is adapted as
``d_i = (theta_i - c_i) / s_i`` with ``c_i``, ``s_i`` the centre and half-width of its
projection box, so the rate ``gamma_i`` (1/s per unit of the normalised adaptation
function) means the same for a bulk modulus in Pa and a payload ratio; in the physical
parameter the rate is ``Gamma_i = gamma_i s_i^2`` (:func:`pvtool.control.arc.adaptation_rates`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pvtool.control.modes import ModeThresholds
from pvtool.model.params import Rig


def _f(default: Any, unit: str, doc: str) -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class ArcGains:
    """Motion controller (Steps 1 and 2, Eqs. (14)-(25)): feedback gains, adaptation
    rates, projection bounds and initial estimates (SI units)."""

    k1: float = _f(35.0, "1/s", "position error gain (paper: 35)")
    k2: float = _f(35.0, "1/s", "velocity error gain (paper: 35)")
    k3: float = _f(35.0, "1/s", "load-force error gain (paper: 35)")
    w2: float = _f(1.0, "-", "weight of phi2 z2 in the adaptation function, Eq. (24)")
    w3: float = _f(1.0, "-", "weight of the z2 coupling term of Step 2, Eq. (22)")
    gamma: tuple[float, ...] = _f((1e-11, 1e-10, 2e-8, 8e4, 1e-4, 1e-4), "see doc",
                                  "normalised adaptation rates of th1..th6")
    th1_bounds: tuple[float, float] = _f((0.4, 1.1), "-", "bounds of th1 = Jc/M "
                                         "(0.4: up to 30 kg)")
    th2_bounds: tuple[float, float] = _f((0.0, 3.0), "1/s", "bounds of th2 = Df/M")
    th3_bounds: tuple[float, float] = _f((-10.0, 10.0), "rad/s^2", "bounds of th3 = Tn/M")
    beta_bounds: tuple[float, float] = _f((0.65, 1.5), "-", "bounds of beta (th4, the "
                                          "regulators' thb) relative to the model's")
    Qn_max: float = _f(5.0e-5, "m^3/s", "bound of the flow-map error |Q~n|; th5, th6 and "
                       "the regulators' thQ are bounded by beta_max Qn_max")
    th1_init: float = _f(1.0, "-", "initial th1 (1: no payload)")
    th3_init: float = _f(0.0, "rad/s^2", "initial th3")
    load_init: bool = _f(True, "0/1", "start th1 from the payload held at rest")
    dPLd_dtheta: bool = _f(False, "0/1", "include dP_Ld/dtheta_hat theta_hat' in the "
                           "compensated part of Step 2")


@dataclass(frozen=True)
class RegulatorSettings:
    """Off-side pressure regulators, Eqs. (8)-(12)."""

    kp: float = _f(35.0, "1/s", "off-side pressure gain (paper: 35)")
    gamma_p: tuple[float, ...] = _f((2e4, 1e-6), "see doc", "normalised adaptation "
                                    "rates of the regulators' [thb, thQ]")
    P0: float = _f(2.0e5, "Pa", "off-side set pressure (paper: 200 kPa)")


@dataclass(frozen=True)
class ValveLevelSettings:
    """Valve level: pressure-compensated inverse mapping and its additions."""

    v_ready: float = _f(0.1, "V", "valves of the active configuration without a request "
                        "are held this far below their deadband (0: off)")
    lead: float = _f(1.0, "-", "lead on the requested flows, as a multiple of the valve "
                     "lag 2 zv / wv + dt / 2 (0: off)")
    predict_dP: float = _f(1.0, "0/1", "predict the cross-port pressure drop a lag ahead "
                           "for the T2/T3 split (Eq. (3) with the estimated openings)")
    boost_band: tuple[float, float] = _f((0.95, 0.75), "-", "T3 capacity boost: request / "
                                         "v3 full-open capacity ratios to turn v1 on, off")


@dataclass(frozen=True)
class ControllerSettings:
    """Everything tunable of the ARC controllers (one gains file)."""

    arc: ArcGains = field(default_factory=ArcGains)
    regulator: RegulatorSettings = field(default_factory=RegulatorSettings)
    modes: ModeThresholds = field(default_factory=ModeThresholds)
    valve_level: ValveLevelSettings = field(default_factory=ValveLevelSettings)


@dataclass(frozen=True)
class ArcParams:
    """Everything numeric the ARC controllers use: the controller's own model of the rig
    (may differ from the simulated plant), its settings and the control period ``dt``
    (s). All numbers: changing them does not recompile the engine."""

    model: Rig
    settings: ControllerSettings
    dt: float = 1.0e-3
