"""The rig as a state-space model: arm, chambers, valve stage, energy quadratures.

Two valve arrangements share everything but the valve stage:

* :class:`ProgrammableValvePlant` -- five cartridge valves, five commands v1..v5 (V),
  each with its own second-order opening dynamics;
* :class:`ConventionalValvePlant` -- a four-way proportional valve, one spool command
  u (V), linked meter-in/meter-out orifices.

Both have an anti-cavitation check valve from tank to each chamber
(:class:`~pvtool.model.params.CheckValves`): its make-up flows ``Qc1``, ``Qc2`` join the
valve flows of Eq. (4) where the plant forms the net chamber flows Q1, Q2; they draw
nothing from the supply and their throttling loss is part of ``P_thr``.

The supply is the pump pressure state ``Pp``: constant at Ps (``[supply] model =
"constant"``), or a load-sensing pump following the controller's pressure command or the
highest load-sense pressure of the fed chambers plus a margin, whichever is higher, with a
first-order lag and a flow limit (:func:`pump_pressure_rate`). With the load-sensing pump
the supply valves take flow from the pump only (the pump line's check valve).

Commands ``u``: the valve commands (v1..v5, or the spool's u; V), then the pump pressure
command ``P_cmd`` (Pa; :attr:`Plant.command_names`), which the load-sensing pump follows
and the constant supply ignores; a controller that does not command the pump sends 0
(the purely hydraulic load sense).

State vector: ``q, qd, P1, P2`` (rad, rad/s, Pa, Pa), then the valve states (V, V/s),
the pump pressure ``Pp`` (Pa), then the energy quadratures (J) of :data:`QUADRATURES`:
supply energy, the paper's anticipated load-sensing energy, mechanical work, the
throttling loss of each valve and of the check valves, the compression work, and the
integrated net chamber flows ``Vin1 = int Q1 dt``, ``Vin2 = int Q2 dt`` (m^3). The
equations are written once and accept floats, numpy arrays (one column per time) or
CasADi symbols.

The payload ``mL`` and the disturbance torque ``T0`` of :class:`PlantParams` are what
the equations see at the current instant; the simulation engine makes them per-period
plant inputs (:data:`PLANT_INPUTS`, :func:`with_inputs`), so that a payload picked up or a
torque building up during a run changes the plant without new code.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pvtool.model import ops
from pvtool.model.arm import (
    boom_acceleration,
    coulomb,
    holding_load_force,
    load_force,
    potential_energy,
)
from pvtool.model.chambers import chamber_flows, chamber_volumes, pressure_rates
from pvtool.model.fluid import chamber_moduli
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.openings import Opening, cartridge_openings, fed_path, spool_valve_openings
from pvtool.model.params import Rig
from pvtool.model.stiffness import stiffness_bound
from pvtool.model.supply import pump_pressure_rate, pump_reference
from pvtool.model.valves import (
    SUPPLY_VALVES,
    check_valve_flow,
    conventional_valve_flows,
    flow_gain_bound,
    port_scaled,
    prepare_valve,
    programmable_valve_flows,
    spool_map,
    spool_openings,
    valve_acceleration,
    valve_pressure_drops,
)

#: Energy quadratures (J) and integrated chamber flows (m^3), the last states, in order:
#: supply energy int (Pp - Pt) Qs dt; the paper's anticipated load-sensing energy (fed
#: chamber + margin, at most Ps, over a run); mechanical work int PL x' qd dt; the
#: throttling loss of v1..v5 and of the check valves; the compression work
#: int (P1 V1 dP1 + P2 V2 dP2) / beta dt; int Q1 dt, int Q2 dt. They close the balance
#: E_supply = W_mech + sum of E_thr* + E_compw - Pt (Vin1 - Vin2) exactly (see
#: :func:`energy_powers`).
QUADRATURES = ("E_supply", "E_ls_anticipated", "W_mech", "E_thr1", "E_thr2", "E_thr3",
               "E_thr4", "E_thr5", "E_thr_check", "E_compw", "Vin1", "Vin2")
#: The power (W) or flow (m^3/s) signal integrated by each of :data:`QUADRATURES`.
QUADRATURE_RATES = ("P_supply", "P_ls_anticipated", "P_mech", "P_thr1", "P_thr2",
                    "P_thr3", "P_thr4", "P_thr5", "P_thr_check", "P_comp", "Q1", "Q2")

#: Exogenous plant inputs per control period, in order: payload mL (kg) and disturbance
#: torque T (N m, positive in the direction of increasing q, the T of Eq. (2)).
PLANT_INPUTS = ("mL", "T_dist")


@dataclass(frozen=True)
class PlantParams:
    """Numeric inputs of a plant: the rig, the payload mass mL (kg), the disturbance
    torque T0 (N m) and the supply selector ``ls`` (1: load-sensing pump, 0: constant
    supply; default: the rig's ``[supply] model``).

    ``mL`` and ``T0`` are the values at the current instant (constant for a direct call of
    the equations); the engine replaces them each period by its plant inputs
    (:func:`with_inputs`), and uses these fields only as the constant schedule of a run
    that is given none. ``ls`` is a number, not the model's name, so that one compiled
    engine runs either supply.
    """

    rig: Rig
    mL: float = 0.0
    T0: float = 0.0
    ls: Any = None

    def __post_init__(self) -> None:
        if self.ls is None:
            object.__setattr__(self, "ls", self.rig.supply.load_sensing)


def with_inputs(p: PlantParams, e: Any) -> PlantParams:
    """``p`` with the payload and disturbance torque of the plant input vector ``e``
    (:data:`PLANT_INPUTS`: ``e[0]`` kg, ``e[1]`` N m; numbers or symbols)."""
    return replace(p, mL=e[0], T0=e[1])


def energy_powers(P1: Any, P2: Any, Pp: Any, x_vel: Any, Qv: tuple[Any, ...], rig: Rig,
                  Qc: tuple[Any, Any] = (0.0, 0.0), compression: Any = 0.0) -> dict[str, Any]:
    """Power terms in W (docs/energy.md, "Energy terms"), for the pump pressure ``Pp`` (Pa) and the
    piston velocity ``x_vel`` = x' qd (m/s).

    Returns ``Qs`` = Qv2 + Qv4 (m^3/s), ``P_supply`` = (Pp - Pt) Qs, the paper's
    anticipated load-sensing figure ``P_ls_anticipated`` = (P_LS - Pt) Qs with ``P_LS``
    the highest pressure of a chamber fed from the supply (flow into it) plus the margin,
    at most Ps (a figure over a constant-supply run, Figs. 4-7), ``P_mech`` = PL x_vel, the
    throttling loss ``P_thr1..5`` = dP_i Qv_i of each valve and ``P_thr_check`` = sum of
    (Pt - P_i) Qc_i over the check valves' make-up flows ``Qc`` (from tank: no supply
    power), their sum ``P_thr``, and ``P_comp`` = ``compression`` (P1 V1 dP1 + P2 V2 dP2)
    / beta, the power stored in the fluid.

    They balance exactly: P_supply = P_mech + P_thr + P_comp - Pt (Q1 - Q2), with Q1 the
    flow into the head and Q2 the flow out of the rod chamber of Eq. (4) (the chamber
    flows carry the supply power to the valves and the chambers, Eq. (3) splits the
    chambers' share into piston work and compression; the last term is there because the
    supply power counts from Pt and the chambers' from 0 Pa gauge: 0 with Pt = 0).
    """
    Ps, Pt, margin = rig.supply.Ps, rig.supply.Pt, rig.supply.margin
    Qs = Qv[1] + Qv[3]
    fed1 = ops.if_else(Qv[1] > 0, P1, Pt)
    fed2 = ops.if_else(Qv[3] > 0, P2, Pt)
    P_LS = ops.fmin(ops.fmax(fed1, fed2) + margin, Ps)
    dps = valve_pressure_drops(P1, P2, Pp, Pt)
    out = {"Qs": Qs, "P_LS": P_LS, "P_supply": (Pp - Pt) * Qs,
           "P_ls_anticipated": (P_LS - Pt) * Qs}
    for i, (dp, q) in enumerate(zip(dps, Qv, strict=True)):
        out[f"P_thr{i + 1}"] = dp * q
    out["P_thr_check"] = (Pt - P1) * Qc[0] + (Pt - P2) * Qc[1]
    out["P_thr"] = sum(out[f"P_thr{i}"] for i in range(1, 6)) + out["P_thr_check"]
    PL = load_force(P1, P2, rig.cylinder.A1, rig.cylinder.A2)
    out["P_mech"] = PL * x_vel
    out["P_comp"] = compression
    return out


def prepare_rig(rig: Rig) -> Rig:
    """``rig`` with every valve (and the conventional one) as a
    :class:`~pvtool.model.valves.PreparedValve`: table and inverse segments and the
    full-open gain, and the angle offsets phi0 and psi as :class:`~pvtool.model.ops.Offset`
    (their cosine and sine), computed once (numbers or symbols) instead of at every use."""
    return replace(rig, valves=tuple(prepare_valve(v) for v in rig.valves),
                   conventional=prepare_valve(rig.conventional),
                   geometry=replace(rig.geometry, phi0=ops.offset(rig.geometry.phi0)),
                   arm=replace(rig.arm, psi=ops.offset(rig.arm.psi)))


def compression_energy(P1: Any, P2: Any, V1: Any, V2: Any, beta: Any) -> Any:
    """Stored compression energy (V1 P1^2 + V2 P2^2) / (2 beta) in J."""
    return (V1 * P1**2 + V2 * P2**2) / (2.0 * beta)


class Plant:
    """A plant: the chamber, arm and energy equations shared by every valve arrangement;
    subclasses supply the valve stage (:class:`ProgrammableValvePlant`,
    :class:`ConventionalValvePlant`)."""

    kind: str
    #: Number of commands: the valve commands and the pump pressure command.
    n_u: int
    valve_states: tuple[str, ...]
    #: Names of the commands, in order: the valve commands, then ``P_cmd``.
    command_names: tuple[str, ...]

    @property
    def n_v(self) -> int:
        """Number of valve commands (V), the first entries of ``u``."""
        return self.command_names.index("P_cmd")

    @property
    def i_Pcmd(self) -> int:
        """Index of the pump pressure command ``P_cmd`` (Pa) in ``u``."""
        return self.command_names.index("P_cmd")

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state vector entries, in order."""
        return ("q", "qd", "P1", "P2", *self.valve_states, "Pp", *QUADRATURES)

    @property
    def i_Pp(self) -> int:
        """Index of the pump pressure ``Pp`` in the state vector."""
        return 4 + len(self.valve_states)

    @property
    def n_x(self) -> int:
        """Number of states."""
        return len(self.state_names)

    # valve stage interface -------------------------------------------------------
    def _valve_flows(self, x: Any, p: PlantParams, Pp: Any
                     ) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
        """Equivalent cartridge openings (V) and flows Qv1..Qv5 (m^3/s) from a pump at
        ``Pp`` (Pa), before the pump line's check valve (:meth:`signals`)."""
        raise NotImplementedError

    def _load_sense(self, x: Any, p: PlantParams, fed: Any = None) -> Any:
        """Load-sense pressure (Pa): the highest pressure of the chambers whose supply
        path is open now (Pt when none is); a load-sensing pump follows it. ``fed``
        overrides which paths count as open (:func:`~pvtool.model.openings.fed_path`)."""
        raise NotImplementedError

    def _valve_derivative(self, x: Any, u: Any, p: PlantParams) -> list[Any]:
        raise NotImplementedError

    def clip_commands(self, u: Any, p: PlantParams) -> list[Any]:
        """Commands clipped to the valve range (V), one entry per command; the pump
        pressure command (Pa) as given (the pump reference bounds it)."""
        raise NotImplementedError

    def _gain_bounds(self, x: Any, u: Any, p: PlantParams) -> tuple[Any, ...]:
        """Upper bounds of K_1..K_5 (m^3/s/sqrt(Pa)) while the openings move from the
        state ``x`` towards the commands ``u`` (the valve dynamics do not overshoot)."""
        raise NotImplementedError

    def stiffness_bound(self, x: Any, u: Any, p: PlantParams, dx: Any = None,
                        h: Any = None) -> Any:
        """Bound (1/s) on the fastest eigenvalue of the plant over the next period
        (:func:`pvtool.model.stiffness.stiffness_bound` with the gain bounds of the
        openings moving towards the commands ``u``; ``dx``, ``h`` as there)."""
        return stiffness_bound(x, x[self.i_Pp], self._gain_bounds(x, u, p), p, dx, h)

    def openings(self, x: Any, u: Any, p: PlantParams) -> tuple[Opening, ...]:
        """The valve openings of the state ``x`` with their clipped commands ``u`` and
        the edges they drive, for the engine's step choice
        (:mod:`pvtool.model.openings`)."""
        raise NotImplementedError

    def prepare(self, p: PlantParams) -> PlantParams:
        """``p`` with the valve tables as precomputed segments (numbers or symbols).

        The engine evaluates this once per chunk, outside the time loop.
        """
        return replace(p, rig=prepare_rig(p.rig))

    # shared physics ----------------------------------------------------------------
    def signals(self, x: Any, u: Any, p: PlantParams, fed: Any = None) -> dict[str, Any]:
        """Named algebraic signals at state ``x`` and command ``u`` (``fed``: which supply
        paths the load sense counts as open, :func:`~pvtool.model.openings.fed_path`;
        None: those the openings open).

        Keys: x_L (m), xp = dx_L/dq (m/rad), V1, V2 (m^3), x1..x5 (equivalent cartridge
        openings, V), Qv1..Qv5, Qc1, Qc2 (check-valve make-up flows from tank into the
        head / rod chamber), Q1, Q2, Qs (m^3/s), P_LS (Pa, the anticipated figure's), the
        load-sense pressure P_fed and the pump's reference P_ref (Pa, with the pump
        pressure command ``u[i_Pcmd]``), dPp (Pa/s), the
        powers of :func:`energy_powers` (W), qdd (rad/s^2), dP1, dP2 (Pa/s), mL (kg) and
        T_dist (N m), the plant inputs, and E_pot (J), the potential energy of boom and
        payload (:func:`~pvtool.model.arm.potential_energy`).

        Q1 and Q2 are Eq. (4) with the make-up flows: Q1 = Qv2 - Qv1 - Qv3 + Qc1 into the
        head chamber, Q2 = -Qv3 - Qv4 + Qv5 - Qc2 out of the rod chamber. With the
        load-sensing pump the supply valves (v2, v4; the spool's P edges) pass no flow
        back into the pump: its line has a check valve, which matters when the pump at
        standby meets a chamber at a higher pressure. The constant supply (the paper's
        rig, and the model identification fits) keeps the orifice law in both directions.
        """
        rig = p.rig
        c = rig.cylinder
        q, qd, P1, P2, Pp = x[0], x[1], x[2], x[3], x[self.i_Pp]
        x_L = cylinder_position(q, rig.geometry)
        xp = lever_arm(q, rig.geometry)
        V1, V2 = chamber_volumes(x_L, c)
        openings, Qv = self._valve_flows(x, p, Pp)
        # the load-sensing pump's line check valve (ls = 1); a constant supply (ls = 0)
        # keeps the orifice law both ways, as identification assumes
        Qv = tuple(ops.fmax(Q, (1.0 - p.ls) * Q) if i in SUPPLY_VALVES else Q
                   for i, Q in enumerate(Qv))
        Qc = (check_valve_flow(P1, rig.supply.Pt, rig.check_valves),
              check_valve_flow(P2, rig.supply.Pt, rig.check_valves))
        Q1, Q2 = chamber_flows(Qv)
        Q1, Q2 = Q1 + Qc[0], Q2 - Qc[1]
        PL = load_force(P1, P2, c.A1, c.A2)
        out: dict[str, Any] = {"x_L": x_L, "xp": xp, "V1": V1, "V2": V2}
        for i in range(5):
            out[f"x{i + 1}"] = openings[i]
            out[f"Qv{i + 1}"] = Qv[i]
        out["Qc1"], out["Qc2"] = Qc
        out["Q1"], out["Q2"] = Q1, Q2
        out["mL"], out["T_dist"] = p.mL, p.T0
        out["E_pot"] = potential_energy(q, rig.arm, p.mL)
        fr = rig.friction
        out["qdd"] = boom_acceleration(q, qd, PL, xp, rig.arm, p.mL,
                                       p.T0 - coulomb(qd, fr.Tc, fr.qd_eps))
        beta1, beta2 = chamber_moduli(P1, P2, rig.fluid)
        dP1, dP2 = pressure_rates(Q1, Q2, V1, V2, c, (beta1, beta2), xp, qd)
        out["dP1"], out["dP2"] = dP1, dP2
        out.update(energy_powers(P1, P2, Pp, xp * qd, Qv, rig, Qc,
                                 P1 * V1 * dP1 / beta1 + P2 * V2 * dP2 / beta2))
        P_fed = self._load_sense(x, p, fed)
        P_cmd = u[self.i_Pcmd]
        out["P_fed"] = P_fed
        out["P_ref"] = pump_reference(P_fed, rig.supply, P_cmd)
        out["dPp"] = pump_pressure_rate(Pp, P_fed, rig.supply, p.ls, P_cmd, out["Qs"],
                                        rig.fluid.beta)
        return out

    def derivative(self, x: Any, u: Any, p: PlantParams, fed: Any = None) -> list[Any]:
        """Time derivative of the state, as a list (one entry per state); ``fed`` as in
        :meth:`signals`."""
        s = self.signals(x, u, p, fed)
        dx = [x[1], s["qdd"], s["dP1"], s["dP2"], *self._valve_derivative(x, u, p), s["dPp"]]
        dx += [s[k] for k in QUADRATURE_RATES]
        return dx

    def initial_state(self, q0: float, p: PlantParams, P2: float = 2.0e5) -> np.ndarray:
        """State at rest at ``q0`` (rad): valves closed, P2 given, P1 holding the load.

        P1 A1 - P2 A2 = (Gc + mL g lg - T0) / x' (static equilibrium of Eq. (2)). When
        that P1 would be below the given P2 (a disturbance torque T0 that overruns the
        gravity load), the rod chamber holds instead: P1 is the given pressure and P2
        follows from the same equilibrium. The pump is at Ps (constant supply) or at its
        standby pressure (load-sensing pump, nothing fed).
        """
        rig = p.rig
        c = rig.cylinder
        xp = lever_arm(q0, rig.geometry)
        PL = holding_load_force(q0, xp, rig.arm, p.mL) - p.T0 / xp
        P_low = P2
        P1 = (PL + P_low * c.A2) / c.A1
        if P1 < P_low:
            P1, P2 = P_low, (P_low * c.A1 - PL) / c.A2
        x0 = np.zeros(self.n_x)
        x0[0], x0[2], x0[3] = q0, P1, P2
        sp = rig.supply
        x0[self.i_Pp] = (float(p.ls) * float(pump_reference(sp.Pt, sp))
                         + (1.0 - float(p.ls)) * sp.Ps)
        return x0


class ProgrammableValvePlant(Plant):
    """Boom driven by the five-cartridge programmable valve (commands v1..v5, V)."""

    kind = "programmable"
    n_u = 6
    valve_states = ("x1", "x2", "x3", "x4", "x5", "xd1", "xd2", "xd3", "xd4", "xd5")
    command_names = ("v1", "v2", "v3", "v4", "v5", "P_cmd")

    def _valve_flows(self, x, p, Pp):
        rig = p.rig
        openings = tuple(x[4 + i] for i in range(5))
        Qv = programmable_valve_flows(x[2], x[3], Pp, rig.supply.Pt, openings,
                                      rig.valves, rig.dPt)
        return openings, Qv

    def _load_sense(self, x, p, fed=None):
        Pt, V = p.rig.supply.Pt, p.rig.valves
        open1 = fed_path(x[5] > V[1].deadband, fed, 0)  # v2 open: head chamber fed
        open2 = fed_path(x[7] > V[3].deadband, fed, 1)  # v4 open: rod chamber fed
        return ops.fmax(ops.if_else(open1, x[2], Pt), ops.if_else(open2, x[3], Pt))

    def clip_commands(self, u, p):
        return [*(ops.clip(u[i], v.v_min, v.v_max) for i, v in enumerate(p.rig.valves)),
                u[self.i_Pcmd]]

    def _gain_bounds(self, x, u, p):
        v = self.clip_commands(u, p)
        return tuple(flow_gain_bound(ops.fmax(x[4 + i], v[i]), valve)
                     for i, valve in enumerate(p.rig.valves))

    def openings(self, x, u, p):
        return cartridge_openings(x, x[self.i_Pp], self.clip_commands(u, p), p)

    def _valve_derivative(self, x, u, p):
        dyn = p.rig.valve_dynamics
        v = self.clip_commands(u, p)
        xs = [x[4 + i] for i in range(5)]
        xds = [x[9 + i] for i in range(5)]
        return xds + [valve_acceleration(xs[i], xds[i], v[i], dyn) for i in range(5)]


class ConventionalValvePlant(Plant):
    """Boom driven by a four-way proportional valve (one spool command u, V)."""

    kind = "conventional"
    n_u = 2
    valve_states = ("xs", "xsd")
    command_names = ("u", "P_cmd")

    def _valve_flows(self, x, p, Pp):
        rig = p.rig
        xs = x[4]
        Qv = conventional_valve_flows(x[2], x[3], Pp, rig.supply.Pt, xs,
                                      rig.conventional, rig.dPt)
        return spool_openings(xs), Qv

    def _load_sense(self, x, p, fed=None):
        Pt, db = p.rig.supply.Pt, p.rig.conventional.deadband
        xs = x[4]  # P->A open extending, P->B retracting
        return ops.if_else(fed_path(xs > db, fed, 0), x[2],
                           ops.if_else(fed_path(xs < -db, fed, 1), x[3], Pt + 0.0 * xs))

    def clip_commands(self, u, p):
        vmax = p.rig.conventional.v_max
        return [ops.clip(u[0], -vmax, vmax), u[self.i_Pcmd]]

    def _gain_bounds(self, x, u, p):
        v = self.clip_commands(u, p)[0]
        kp = flow_gain_bound(ops.fmax(ops.fmax(x[4], v), 0.0), p.rig.conventional)
        kn = flow_gain_bound(ops.fmax(ops.fmax(-x[4], -v), 0.0), p.rig.conventional)
        return port_scaled(spool_map(kp, kn, 0.0 * kp), p.rig.conventional)

    def openings(self, x, u, p):
        return spool_valve_openings(x, x[self.i_Pp], self.clip_commands(u, p)[0], p)

    def _valve_derivative(self, x, u, p):
        v = self.clip_commands(u, p)[0]
        return [x[5], valve_acceleration(x[4], x[5], v, p.rig.valve_dynamics)]


def make_plant(kind: str) -> Plant:
    """Plant by valve arrangement name: ``programmable`` or ``conventional``."""
    if kind == "programmable":
        return ProgrammableValvePlant()
    if kind == "conventional":
        return ConventionalValvePlant()
    raise ValueError(f"unknown plant kind {kind!r}")
