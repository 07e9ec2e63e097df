"""Rig parameters: the schema of a rig (or identified model) as frozen dataclasses.

Every quantity is SI (m, m^2, m^3, kg, N m, Pa, s, rad, V for valve commands); each
field's unit and meaning are in its ``metadata``. Reading, checking and writing rig TOML
files is :mod:`pvtool.model.rigfile`.

A flow table ``K`` is given over ``opening_grid``, the opening *above the deadband* in
volts (first point 0, where ``K`` is 0); see :func:`pvtool.model.valves.flow_gain`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

VALVE_NAMES = ("v1", "v2", "v3", "v4", "v5")


def _f(unit: str, doc: str = "") -> Any:
    return field(metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class Cylinder:
    """Single-rod cylinder: head area A1 and rod-side annulus A2 (m^2), stroke (m),
    dead volumes Vh1, Vh2 (m^3) at x_L = 0 including hoses."""

    A1: float = _f("m^2", "head-side piston area")
    A2: float = _f("m^2", "rod-side annulus area")
    stroke: float = _f("m", "cylinder stroke")
    Vh1: float = _f("m^3", "head chamber volume at x_L = 0, hoses included")
    Vh2: float = _f("m^3", "rod chamber volume at x_L = 0, hoses included")


@dataclass(frozen=True)
class Geometry:
    """Cylinder mounting: L(q) = sqrt(a^2 + b^2 - 2ab cos(q + phi0)), x_L = L - Lmin."""

    a: float = _f("m", "joint to cylinder base")
    b: float = _f("m", "joint to rod eye")
    Lmin: float = _f("m", "cylinder pin-to-pin length at x_L = 0")
    phi0: float = _f("rad", "angle offset between the two mounting arms at q = 0")
    q_min: float = _f("rad", "lowest boom angle of the working range")
    q_max: float = _f("rad", "highest boom angle of the working range")


@dataclass(frozen=True)
class Arm:
    """Boom dynamics: M = Jc + mL le^2, Gc(q) = Gc0 cos(q), lg(q) = le cos(q + psi)."""

    Jc: float = _f("kg m^2", "boom inertia without payload")
    Gc0: float = _f("N m", "boom gravity torque amplitude, Gc(q) = Gc0 cos q")
    le: float = _f("m", "payload lever arm")
    psi: float = _f("rad", "payload lever angle offset")
    Df: float = _f("N m s/rad", "viscous damping")
    g: float = _f("m/s^2", "gravity")


@dataclass(frozen=True)
class Fluid:
    """Hydraulic fluid: the oil's bulk modulus and the undissolved air in it
    (:func:`pvtool.model.fluid.bulk_modulus`; ``alpha0 = 0``: no air, the paper's
    constant modulus)."""

    beta: float = _f("Pa", "bulk modulus of the oil (the effective modulus without air)")
    alpha0: float = field(default=0.0, metadata={
        "unit": "-", "doc": "undissolved air by volume at atmospheric pressure"})
    n_air: float = field(default=1.4, metadata={
        "unit": "-", "doc": "polytropic exponent of the air (1 isothermal, 1.4 adiabatic)"})


#: Supply models of ``[supply] model``: a constant-pressure supply at Ps, or a
#: load-sensing pump (docs/energy.md, "Supply models").
SUPPLY_MODELS = ("constant", "load-sensing")
#: Load-sensing margin, Pa: the paper's 500 kPa above the highest fed chamber pressure.
LS_MARGIN_DEFAULT = 5.0e5
#: Time constant of the load-sensing pump's pressure response, s: an assumption for a
#: displacement-controlled axial piston pump (20-50 ms; docs/energy.md, "Supply models"),
#: not rig data.
LS_TAU_DEFAULT = 0.03
#: Standby pressure of the load-sensing pump with nothing fed, Pa: its margin setting
#: (the margin spring holds the pump at this pressure against closed valves).
LS_STANDBY_DEFAULT = 5.0e5
#: Volume of the pump line (pump outlet, filter, hose to the valve block), m^3, whose
#: compliance sets how fast the pump pressure falls when the valves draw more than the
#: pump's flow limit: 1 L, about 2 m of 3/4 in hose (0.57 L) with the pump's outlet and a
#: pressure filter; an assumption, not rig data.
LS_LINE_VOLUME_DEFAULT = 1.0e-3


@dataclass(frozen=True)
class Supply:
    """Supply and tank (gauge pressures).

    ``model = "constant"``: the pump holds Ps. ``"load-sensing"``: the pump pressure Pp
    follows the controller's pressure command or the highest load-sense pressure of the
    fed chambers plus ``margin``, whichever is higher, with a first-order lag ``tau_p``,
    at least ``P_standby`` and at most the relief setting ``P_max``, and delivers at most
    ``Q_max``: beyond it the pump pressure falls as the pump line's volume ``V_line``
    empties (:func:`pvtool.model.supply.pump_pressure_rate`). Either model is selected
    per run too (``pvtool simulate --supply``). Ps is also the ceiling of the paper's
    anticipated load-sensing figure (``E_ls_anticipated``).
    """

    Ps: float = _f("Pa", "constant supply pressure")
    Pt: float = _f("Pa", "tank pressure")
    model: str = field(default="constant", metadata={
        "unit": "", "doc": "supply model: constant or load-sensing"})
    margin: float = field(default=LS_MARGIN_DEFAULT, metadata={
        "unit": "Pa", "doc": "load-sensing margin above the highest fed chamber"})
    tau_p: float = field(default=LS_TAU_DEFAULT, metadata={
        "unit": "s", "doc": "load-sensing pump pressure time constant"})
    P_standby: float = field(default=LS_STANDBY_DEFAULT, metadata={
        "unit": "Pa", "doc": "load-sensing pump pressure with nothing fed"})
    P_max: float = field(default=float("inf"), metadata={
        "unit": "Pa", "doc": "relief setting of the load-sensing pump (absent: Ps)"})
    Q_max: float = field(default=float("inf"), metadata={
        "unit": "m^3/s", "doc": "flow limit of the load-sensing pump, displacement x "
                                "speed (absent: inf, no limit)"})
    V_line: float = field(default=LS_LINE_VOLUME_DEFAULT, metadata={
        "unit": "m^3", "doc": "volume of the load-sensing pump's line (its compliance "
                              "at the flow limit)"})

    @property
    def load_sensing(self) -> float:
        """1.0 for the load-sensing pump, 0.0 for the constant supply: a number, so that
        the compiled engine takes it as an input (strings are structure)."""
        return 1.0 if self.model == "load-sensing" else 0.0


@dataclass(frozen=True)
class ValveDynamics:
    """Second-order valve opening dynamics wv^2 / (s^2 + 2 zv wv s + wv^2)."""

    wv: float = _f("rad/s", "natural frequency")
    zv: float = _f("-", "damping ratio")


@dataclass(frozen=True)
class Valve:
    """One cartridge valve: flow table K over the opening above the deadband."""

    opening_grid: tuple[float, ...] = _f("V", "opening above the deadband, from 0")
    K: tuple[float, ...] = _f("m^3/s/sqrt(Pa)", "flow gain at each grid point, K[0] = 0")
    deadband: float = _f("V", "command below which the valve is closed")
    v_min: float = _f("V", "lowest command")
    v_max: float = _f("V", "highest command (full opening)")


@dataclass(frozen=True)
class ConventionalValve:
    """Four-way proportional valve with linked meter-in/meter-out orifices.

    One spool command u in [-v_max, v_max]: u > 0 opens P->A and B->T (extend), u < 0
    opens A->T and P->B. The A-port orifices (P->A, A->T) have the table K over
    |u| - deadband, the B-port ones (P->B, B->T) ``port_ratio`` times it: 1 for a
    symmetric spool, A2/A1 for one matched to a single-rod cylinder
    (:func:`pvtool.control.registry.matched_ports`).
    """

    opening_grid: tuple[float, ...] = _f("V", "spool opening above the deadband, from 0")
    K: tuple[float, ...] = _f("m^3/s/sqrt(Pa)", "flow gain of each orifice, K[0] = 0")
    deadband: float = _f("V", "spool overlap")
    v_max: float = _f("V", "largest spool command magnitude")
    port_ratio: float = field(default=1.0, metadata={
        "unit": "-", "doc": "B-port orifices' gain over the A-port ones' (1: symmetric)"})


#: Cracking pressure of the default anti-cavitation check valves, Pa: a 5 psi (0.34 bar)
#: spring, typical of anti-cavitation check valves (0.3-0.5 bar); an assumption, not
#: rig data.
CHECK_CRACK_DEFAULT = 0.35e5
#: Conductance of the default check valves, m^3/s/Pa: they pass the head chamber's
#: full-speed flow on the fast move, A1 x'max qd_max = 2.027e-3 m^2 * 0.25 m/rad * 1 rad/s
#: = 5.07e-4 m^3/s (30 L/min), 0.3 bar beyond cracking, so an expanding chamber at full
#: boom speed stays above -(0.35 + 0.3) bar gauge, well above vapour pressure (assumption).
CHECK_CONDUCTANCE_DEFAULT = 1.7e-8


@dataclass(frozen=True)
class CheckValves:
    """Anti-cavitation check valves from tank to each chamber (the same valve on both):
    flow into chamber i when its pressure falls below tank pressure minus the cracking
    pressure, Qc_i = G max(Pt - P_crack - P_i, 0) (:func:`pvtool.model.valves.check_valve_flow`).
    ``G = 0`` models a circuit without them."""

    P_crack: float = field(default=CHECK_CRACK_DEFAULT,
                           metadata={"unit": "Pa", "doc": "cracking pressure (tank minus "
                                                          "chamber pressure at which it opens)"})
    G: float = field(default=CHECK_CONDUCTANCE_DEFAULT,
                     metadata={"unit": "m^3/s/Pa", "doc": "conductance beyond cracking"})


@dataclass(frozen=True)
class Friction:
    """Coulomb friction of the boom joint and the cylinder seals as a joint torque
    ``Tc qd / sqrt(qd^2 + qd_eps^2)`` (a smooth sign, :func:`pvtool.model.arm.coulomb`)
    against the boom's velocity. ``Tc = 0``: none (the paper's model, Eq. (2), has viscous
    damping only)."""

    Tc: float = field(default=0.0, metadata={"unit": "N m", "doc": "Coulomb friction "
                                                                   "torque"})
    qd_eps: float = field(default=1.0e-3, metadata={"unit": "rad/s", "doc": "velocity "
                                                    "below which the friction fades to 0"})


#: Sensor tolerance below vacuum, Pa: a chamber at vacuum (-1 bar gauge) read by a
#: pressure transducer of 0.1-0.25 % accuracy on a 250-400 bar range (+-0.25-1 bar) with a
#: few kPa of noise reads a little below -1 bar; 0.5 bar accepts that and still refuses a
#: unit mistake (a kPa log read as bar reads -100 bar at vacuum). An assumption.
VACUUM_TOLERANCE_DEFAULT = 0.5e5


@dataclass(frozen=True)
class Sensors:
    """The rig's measurement chain as the log reader needs it: pressure readings down to
    -1 bar gauge minus ``vacuum_tolerance`` are taken as readings at vacuum (cavitation
    samples, excluded from fitting and reported); lower readings are refused."""

    vacuum_tolerance: float = field(
        default=VACUUM_TOLERANCE_DEFAULT,
        metadata={"unit": "Pa", "doc": "pressure readings accepted below -1 bar gauge "
                                       "(sensor tolerance at vacuum)"})


@dataclass(frozen=True)
class Rig:
    """The whole rig: mechanics, hydraulics, the five valves, the baseline valve, the
    anti-cavitation check valves and the sensors."""

    name: str
    dPt: float = field(metadata={"unit": "Pa", "doc": "laminar transition of reg_sqrt"})
    cylinder: Cylinder = None  # type: ignore[assignment]
    geometry: Geometry = None  # type: ignore[assignment]
    arm: Arm = None  # type: ignore[assignment]
    fluid: Fluid = None  # type: ignore[assignment]
    supply: Supply = None  # type: ignore[assignment]
    valve_dynamics: ValveDynamics = None  # type: ignore[assignment]
    valves: tuple[Valve, ...] = ()
    conventional: ConventionalValve = None  # type: ignore[assignment]
    check_valves: CheckValves = CheckValves()
    friction: Friction = Friction()
    sensors: Sensors = Sensors()


#: Plausible ranges of a rig's numbers: ``"table.key"`` (``valves.*``: each of v1..v5;
#: a list: each entry) -> ``(low, high, why)``, SI units. They are wide, a factor of ten
#: or more beyond any boom that pvtool models, so a value outside is a unit mistake or a
#: typo (a bulk modulus in bar, a stroke in mm): refused (exit 2) rather than simulated
#: into non-finite figures or a boom that does not move
#: (:func:`pvtool.model.rigfile.validate_rig`). The signs and the relations between keys
#: are checked there too.
PLAUSIBLE: dict[str, tuple[float, float, str]] = {
    "rig.dPt": (1.0, 1.0e7, "the orifice law's laminar transition, 1 Pa to 100 bar"),
    "cylinder.A1": (1.0e-6, 1.0, "a bore of 1.1 mm to 1.1 m"),
    "cylinder.A2": (1.0e-7, 1.0, "an annulus below the bore's 1 m^2"),
    "cylinder.stroke": (1.0e-3, 20.0, "1 mm to the 20 m of the longest cylinders"),
    "cylinder.Vh1": (1.0e-9, 10.0, "a dead volume of 1 mm^3 to 10 m^3"),
    "cylinder.Vh2": (1.0e-9, 10.0, "a dead volume of 1 mm^3 to 10 m^3"),
    "geometry.a": (1.0e-3, 100.0, "a mounting arm of 1 mm to 100 m"),
    "geometry.b": (1.0e-3, 100.0, "a mounting arm of 1 mm to 100 m"),
    "geometry.Lmin": (1.0e-3, 100.0, "a pin-to-pin length of 1 mm to 100 m"),
    "geometry.phi0": (-6.3, 6.3, "an angle within one turn"),
    "geometry.q_min": (-3.15, 3.15, "a boom angle within half a turn of level"),
    "geometry.q_max": (-3.15, 3.15, "a boom angle within half a turn of level"),
    "arm.Jc": (1.0e-3, 1.0e8, "a small arm to a large crane boom"),
    "arm.Gc0": (-1.0e8, 1.0e8, "a gravity torque below 100 MN m"),
    "arm.le": (1.0e-3, 100.0, "a payload lever of 1 mm to 100 m"),
    "arm.psi": (-6.3, 6.3, "an angle within one turn"),
    "arm.Df": (0.0, 1.0e8, "viscous damping below 100 MN m s/rad"),
    "arm.g": (0.1, 100.0, "gravity of 0.1 to 100 m/s^2 (Earth 9.81)"),
    "fluid.beta": (1.0e7, 1.0e11, "oil with air and soft hoses (1e8) to steel (2e11); "
                   "mineral oil is about 1.5e9 Pa"),
    "supply.Ps": (1.0e5, 7.0e7, "1 to 700 bar, the highest class of industrial "
                  "hydraulics; the divergence guard stops at 1000 bar"),
    "supply.Pt": (-1.0e5, 1.0e7, "vacuum to 100 bar of tank back pressure"),
    "supply.margin": (1.0e3, 1.0e7, "a load-sensing margin of 0.01 to 100 bar"),
    "supply.tau_p": (1.0e-4, 10.0, "a pump response of 0.1 ms to 10 s"),
    "supply.P_standby": (0.0, 7.0e7, "at most the 700 bar of supply.Ps"),
    "supply.P_max": (1.0e5, 1.0e8, "a relief setting of 1 to 1000 bar (or inf: none)"),
    "supply.Q_max": (1.0e-6, 1.0, "a pump flow of 0.06 to 60000 L/min (or inf: none)"),
    "supply.V_line": (1.0e-6, 1.0, "a pump line of 1 cm^3 to 1 m^3"),
    "valve_dynamics.wv": (1.0, 1.0e4, "0.16 Hz to 1.6 kHz (servo valves reach 300 Hz)"),
    "valve_dynamics.zv": (0.01, 100.0, "a damping ratio of 0.01 to 100"),
    "valves.*.K": (0.0, 1.0e-4, "up to 0.1 m^3/s (6000 L/min) at 10 bar"),
    "valves.*.opening_grid": (0.0, 200.0, "a command range below 200 V"),
    "valves.*.deadband": (-100.0, 100.0, "a valve driver's command range (10 V typical)"),
    "valves.*.v_min": (-100.0, 100.0, "a valve driver's command range (10 V typical)"),
    "valves.*.v_max": (-100.0, 100.0, "a valve driver's command range (10 V typical)"),
    "conventional.K": (0.0, 1.0e-4, "up to 0.1 m^3/s (6000 L/min) at 10 bar"),
    "conventional.opening_grid": (0.0, 200.0, "a command range below 200 V"),
    "conventional.deadband": (-100.0, 100.0, "a valve driver's command range"),
    "conventional.v_max": (-100.0, 100.0, "a valve driver's command range"),
    "check_valves.P_crack": (0.0, 1.0e7, "a cracking pressure below 100 bar"),
    "check_valves.G": (0.0, 1.0e-5, "a conductance below 600 L/min per bar"),
    "friction.Tc": (0.0, 1.0e8, "a Coulomb torque below 100 MN m"),
    "friction.qd_eps": (1.0e-6, 10.0, "a fading velocity of 1 urad/s to 10 rad/s"),
}
