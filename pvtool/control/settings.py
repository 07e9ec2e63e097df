"""Settings of the ARC controllers: gains, adaptation, regulators, modes, valve level.

:class:`ControllerSettings` groups everything a user may tune (``pvtool simulate --gains
gains.toml``): the motion controller's feedback gains, adaptation rates and bounds
(:class:`ArcGains`), the off-side pressure regulators (:class:`RegulatorSettings`), the
working-mode thresholds (:class:`~pvtool.control.modes.ModeThresholds`), the valve
level (:class:`ValveLevelSettings`) and the pump pressure command
(:class:`PumpCommandSettings`). Every field is a number (booleans are 0/1 switches),
so a new setting never recompiles the engine. Units and meaning are in each field's
metadata (``unit``, ``doc``), which the gains file writer prints.

Adaptation rates are *normalised*: each estimate is adapted as
``d_i = (theta_i - c_i) / s_i`` with ``c_i``, ``s_i`` the centre and half-width of its
projection box, so the rate ``gamma_i`` (1/s per unit of the normalised adaptation
function) means the same for a bulk modulus in Pa and a payload ratio; in the physical
parameter the rate is ``Gamma_i = gamma_i s_i^2``
(:func:`pvtool.control.estimates.adaptation_rates`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pvtool.control.modes import ModeThresholds
from pvtool.model.params import Rig
from pvtool.settingsfile import setting as _f  # one per field below


@dataclass(frozen=True)
class ArcGains:
    """Motion controller (Steps 1 and 2, Eqs. (14)-(25)): feedback gains, adaptation
    rates, projection bounds and initial estimates (SI units).

    The paper's position gain k1 = 35 1/s is kept; k2 = 20 and k3 = 50 1/s (paper: 35)
    trade nominal accuracy for robustness to the valves a rig really has. With the
    paper's gains the slow lowering on valves 40 % slower than the model's with a soft oil
    (beta x0.7) and the cross port's flow gain 15 % high ran a 15.6 Hz limit cycle in T3
    (v3 between shut and 3 V, the rod chamber between vacuum and 0.36 MPa: off-side RMS
    127 kPa); a slower velocity loop with a stiffer force loop has the phase margin there
    (29 kPa), and every bound of the corners of data/sweeps/corners.toml but the fast
    lowering's off-side pressure holds (docs/control.md, "Robust coordination"). The cost
    on the nominal rig: max |z1| 3.6 instead of 2.2 mrad on the slow move with 25 kg,
    5.5 instead of 3.8 on the fast one. Its adaptation rates,
    copied into SI, left the estimates frozen; the rates here are normalised (module
    docstring) and come from the procedure of ``benchmarks/tune_adaptation.py``:

    Only th1 (the payload) adapts, at a quarter of the rate that would make an unknown
    25 kg payload cross the half-width of th1's box in 0.1 s at the initial adaptation
    speed: the faster rate tracks the nominal rig better but on off-model corners let
    the off-side pressure oscillate and th1 swing between its bounds (docs/control.md,
    "Adaptation"). The others are held
    (rate 0), each for a measured reason (docs/control.md, "Adaptation"):

    * th4 (beta) went from one projection bound to the other 56 times on the nominal
      fast move with 25 kg and hundreds of times on off-model plants: its regressor is
      dominated by the valve lag's force error, not by a bulk-modulus error;
    * th5 (the head side's flow-map error) is an integral action on the force error z3;
      with Coulomb friction and deadband errors it hunted (9-21 bound-to-bound swings,
      limit cycles in holds);
    * th3 (a constant torque) is collinear with the payload's gravity on the paper's
      moves and kept th1 from converging (40-80 % off with 25 kg); th2 and th6 raised
      the fast lowering's peak off-side error to 0.6-1.5 MPa.

    An unknown torque is taken up instead by the observer of the acceleration the model
    misses (``accel_observer``, :func:`pvtool.control.arc.acceleration_observer`).

    ``w2`` weighs the velocity error's channel phi2 z2 against the force error's phi3 z3
    in the adaptation function (Eq. (24)): with the paper's 1 in SI the force channel is
    about 1e9 times larger; 1e9 (of the order (M k2 / x')^2) makes both count.
    """

    k1: float = _f(35.0, "1/s", "position error gain (paper: 35)")
    k2: float = _f(20.0, "1/s", "velocity error gain (paper: 35)")
    k3: float = _f(50.0, "1/s", "load-force error gain (paper: 35)")
    w2: float = _f(1.0e9, "N^2 s^2/rad^2", "weight of phi2 z2 in the adaptation function, "
                   "Eq. (24)")
    w3: float = _f(1.0, "-", "weight of the z2 coupling term of Step 2, Eq. (22)")
    gamma: tuple[float, ...] = _f((1.3e-8, 0.0, 0.0, 0.0, 0.0, 0.0), "see doc",
                                  "normalised adaptation rates of th1..th6 "
                                  "(benchmarks/tune_adaptation.py)")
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
    load_init: bool = _f(False, "0/1", "start th1 from the payload held at rest (off: the "
                         "paper's adaptation alone)")
    dPLd_dtheta: bool = _f(True, "0/1", "include dP_Ld/dtheta_hat theta_hat' in the "
                           "compensated part of Step 2, Eq. (20)")
    accel_observer: float = _f(0.02, "s", "time constant of the observer of the "
                               "acceleration the model misses, added to qdd_hat in "
                               "Eq. (20) (0: off)")


@dataclass(frozen=True)
class RegulatorSettings:
    """Off-side pressure regulators, Eqs. (8)-(12).

    ``kp`` = 70 1/s keeps a 46 deg phase margin on valves 40 % slower than the model's
    with the oil at 0.7 of its beta (crossover kp beta / beta_min behind the valve lag
    2 zv / wv + dt / 2); 140 1/s, tuned on the nominal rig, had none there and the
    off-side pressure oscillated at 20 Hz. ``ki`` integrates the pressure error while the
    off-side's outlet can act on it and the error is within ``ki_band``, and restarts at
    each mode change, so a flow-gain error of that valve leaves no steady error
    (docs/control.md, "Off-side regulator"). 400 kPa: integrating the 1.8 MPa of a switch
    from T1 into T2 on a light boom (the head still at the raise's pressure) wound the
    P1 integral up and cost 10.9 mrad in one run of the acceptance sweep.
    thb and thQ are held: thb's regressor is zero while thQ is, and thQ (the same
    integral when adapted, but in every mode) wound up in holds.

    In the regenerative raise T6 the rod chamber's set pressure is the head pressure plus
    ``dP_regen`` (v3 its outlet, into the head): at 100 kPa v3 passes the slow raise's rod
    flow at about a third of its opening; on the fast raise it opens fully and the rod
    chamber follows the head at the open valve's drop (up to 0.3 MPa). Throttling there
    costs about 7 J on the paper's raise. The integral does not run in T6: the set
    pressure moves with the head pressure the motion controller sets."""

    kp: float = _f(70.0, "1/s", "off-side pressure gain (paper: 35)")
    gamma_p: tuple[float, ...] = _f((0.0, 0.0), "see doc", "normalised adaptation "
                                    "rates of the regulators' [thb, thQ]")
    P0: float = _f(2.0e5, "Pa", "off-side set pressure (paper: 200 kPa)")
    ki_band: float = _f(4.0e5, "Pa", "the integral runs only while |P_off - P0| is below "
                        "this: a larger error is a transient, not a flow error")
    ki: float = _f(2000.0, "1/s^2", "integral gain on the off-side pressure error while the "
                   "off-side valve meters (0: off)")
    dP_regen: float = _f(1.0e5, "Pa", "set drop of the cross port in the regenerative "
                         "raise T6: the rod chamber is held this far above the head")


@dataclass(frozen=True)
class ValveLevelSettings:
    """Valve level: pressure-compensated inverse mapping and its additions."""

    v_ready: float = _f(0.1, "V", "valves of the active configuration without a request "
                        "are held this far below their deadband (0: off)")
    lead: float = _f(1.0, "-", "lead on the requested flows, as a multiple of the valve "
                     "lag 2 zv / wv + dt / 2 (0: off)")
    predict_dP: float = _f(1.0, "0/1", "predict the cross-port pressure drop a lag ahead "
                           "for the T2/T3 split (Eq. (3) with the estimated openings)")


@dataclass(frozen=True)
class PumpCommandSettings:
    """Pump pressure command on a load-sensing supply (electronic load sensing,
    :mod:`pvtool.control.pump_command`; docs/energy.md, "Supply models"): the pressure
    the desired motion needs ``lead`` pump lags ahead, with the supply's margin plus
    ``margin``. The hydraulic load sense stays the pump's lower limit."""

    on: bool = _f(True, "0/1", "command the load-sensing pump's pressure (off: 0, the "
                  "purely hydraulic load sense)")
    lead: float = _f(1.0, "-", "how far ahead the command plans, as a multiple of the "
                     "model's pump lag tau_p")
    margin: float = _f(0.0, "Pa", "added to the supply's load-sensing margin above the "
                       "planned pressure")


@dataclass(frozen=True)
class ControllerSettings:
    """Everything tunable of the ARC controllers (one gains file)."""

    arc: ArcGains = field(default_factory=ArcGains)
    regulator: RegulatorSettings = field(default_factory=RegulatorSettings)
    modes: ModeThresholds = field(default_factory=ModeThresholds)
    valve_level: ValveLevelSettings = field(default_factory=ValveLevelSettings)
    pump: PumpCommandSettings = field(default_factory=PumpCommandSettings)


def _positive(**kw: float) -> str | None:
    return next((f"{k} must be > 0, got {v!r}" for k, v in kw.items() if not v > 0), None)


def _nonnegative(**kw: Any) -> str | None:
    for k, v in kw.items():
        for i, x in enumerate(v if isinstance(v, tuple) else (v,)):
            if not x >= 0:
                key = f"{k}[{i}]" if isinstance(v, tuple) else k
                return f"{key} must be >= 0, got {x!r}"
    return None


def _ordered(**kw: tuple[float, float]) -> str | None:
    return next((f"{k} must be [low, high] with low < high, got {list(v)!r}"
                 for k, v in kw.items() if not v[0] < v[1]), None)


def _within(name: str, value: float, bounds: tuple[float, float], bname: str) -> str | None:
    if not bounds[0] <= value <= bounds[1]:
        return f"{name} = {value!r} is outside {bname} {list(bounds)!r}"
    return None


def _arc_problem(a: ArcGains) -> str | None:
    checks = (
        _positive(k1=a.k1, k2=a.k2, k3=a.k3, w2=a.w2),
        None if len(a.gamma) == 6 else f"gamma must have 6 rates, got {len(a.gamma)}",
        _nonnegative(w3=a.w3, gamma=a.gamma, Qn_max=a.Qn_max,
                     accel_observer=a.accel_observer),
        _ordered(th1_bounds=a.th1_bounds, th2_bounds=a.th2_bounds,
                 th3_bounds=a.th3_bounds, beta_bounds=a.beta_bounds),
        _positive(**{"th1_bounds[0]": a.th1_bounds[0], "beta_bounds[0]": a.beta_bounds[0]}),
        _within("th1_init", a.th1_init, a.th1_bounds, "th1_bounds"),
        _within("th3_init", a.th3_init, a.th3_bounds, "th3_bounds"),
    )
    return next((c for c in checks if c), None)


def _modes_problem(m: ModeThresholds) -> str | None:
    checks = (
        _nonnegative(v_off=m.v_off, F_band=m.F_band, dP_band=m.dP_band, eps_lo=m.eps_lo,
                     v_rest=m.v_rest, dwell=m.dwell, settle=m.settle,
                     load_filter=m.load_filter, a_rest=m.a_rest, eps_stall=m.eps_stall,
                     stall_time=m.stall_time, regen_reserve=m.regen_reserve,
                     regen_band=m.regen_band, regen_lookahead=m.regen_lookahead),
        _ordered(**{"[v_off, v_on]": (m.v_off, m.v_on), "[eps_lo, eps_hi]": (m.eps_lo,
                                                                             m.eps_hi)}),
        _within("load_sign_robust", m.load_sign_robust, (0.0, 1.0), "[0, 1]"),
    )
    return next((c for c in checks if c), None)


def _valve_problem(v: ValveLevelSettings) -> str | None:
    checks = (
        _nonnegative(v_ready=v.v_ready, lead=v.lead),
        _within("predict_dP", v.predict_dP, (0.0, 1.0), "[0, 1]"),
    )
    return next((c for c in checks if c), None)


def settings_problem(s: ControllerSettings) -> str | None:
    """The first inconsistent setting of numeric ``s`` as ``"part.key ..."`` (None when
    all are sound). Not a ``__post_init__``: the engine builds settings of CasADi symbols
    (a changed setting never recompiles), which have no truth value."""
    r = s.regulator
    parts = (
        ("arc", _arc_problem(s.arc)),
        ("regulator", _positive(kp=r.kp, P0=r.P0, ki_band=r.ki_band, dP_regen=r.dP_regen)
         or _nonnegative(ki=r.ki)
         or (None if len(r.gamma_p) == 2 else f"gamma_p must have 2 rates, got "
                                              f"{len(r.gamma_p)}")
         or _nonnegative(gamma_p=r.gamma_p)),
        ("modes", _modes_problem(s.modes)),
        ("valve_level", _valve_problem(s.valve_level)),
        ("pump", _nonnegative(lead=s.pump.lead, margin=s.pump.margin)),
    )
    return next((f"{part}.{msg}" for part, msg in parts if msg), None)


@dataclass(frozen=True)
class ArcParams:
    """Everything numeric the ARC controllers use: the controller's own model of the rig
    (may differ from the simulated plant), its settings and the control period ``dt``
    (s). All numbers: changing them does not recompile the engine."""

    model: Rig
    settings: ControllerSettings
    dt: float = 1.0e-3
    #: The valve dynamics over one period and over the lag horizon (``ValveStep``s of
    #: :mod:`pvtool.control.valve_observer`), filled in by the controller's ``prepare``.
    valve_steps: tuple = ()
    #: 1 when the supply is a load-sensing pump, 0 for a constant supply (default: the
    #: model's ``[supply] model``); a number so that one compiled engine serves both.
    ls: Any = None

    def __post_init__(self) -> None:
        if self.ls is None:
            object.__setattr__(self, "ls", self.model.supply.load_sensing)
