"""What both ARC controllers do first in a control period, and the off-side policy.

:func:`arc_period` unpacks the measurements and the desired motion, computes the
geometry, the estimates' bounds, Step 1 and the gradient of P_Ld (Eqs. (14)-(20));
:class:`OffsidePolicy` says how the programmable valve's motion controller takes the
off-side chamber (this paper's measured pressure, or the earlier design's constant P0);
:func:`adapt_estimates` and :func:`estimate_rate` are the adaptation law, Eq. (24), and
the estimates' rate that enters the compensated part of Step 2 (Eq. (20)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pvtool.control.arc import (
    Desired,
    LoadModel,
    Measured,
    Step1,
    desired_load_force_gradient,
    desired_load_force_theta_gradient,
    pressure_terms,
    step1,
)
from pvtool.control.estimates import adaptation_rates, estimate_bounds
from pvtool.control.projection import project_step
from pvtool.control.settings import ArcParams
from pvtool.model.arm import load_force
from pvtool.model.chambers import chamber_volumes
from pvtool.model.kinematics import cylinder_position, lever_arm
from pvtool.model.params import Rig

_TH = ("th1", "th2", "th3", "th4", "th5", "th6")


def chamber_load(P1: Any, P2: Any, V1: Any, V2: Any, model: Rig, head: bool = True,
                 rod: bool = True) -> LoadModel:
    """The :class:`~pvtool.control.arc.LoadModel` of Step 2 from the pressures the
    controller takes for the chambers.

    Parameters
    ----------
    P1, P2 : head and rod chamber pressures (Pa), measured or the set pressure P0
    V1, V2 : chamber volumes (m^3)
    model : the controller's rig (areas)
    head, rod : which chambers' terms Eq. (19) keeps (:func:`pressure_terms`)

    Returns
    -------
    LoadModel
        PL = P1 A1 - P2 A2 (N) and the Eq. (19) coefficients.
    """
    A1, A2 = model.cylinder.A1, model.cylinder.A2
    return LoadModel(load_force(P1, P2, A1, A2),
                     pressure_terms(V1, V2, model, head=head, rod=rod))


@dataclass(frozen=True)
class OffsidePolicy:
    """How the motion controller of the programmable valve treats the off-side chamber.

    Parameters
    ----------
    name : str
        Name of the controller built with this policy (``offside``, ``constp0``).
    measured : bool
        True: the load force is built with the measured off-side pressure and Eq. (19)
        keeps both chambers' terms (this paper's design). False: the off-side pressure
        is taken as the constant P0 and the off-side chamber's terms are dropped from
        Eq. (19) (the authors' earlier design).
    regen : bool
        True: the mode selection may raise in regeneration (T6,
        :mod:`pvtool.control.regen`); False: the paper's Table 1.
    """

    name: str
    measured: bool
    regen: bool = False

    def load_model(self, working: int, m: Measured, V1: Any, V2: Any, P0: Any,
                   model: Rig) -> LoadModel:
        """Load force and Eq. (19) coefficients for Step 2 with one working chamber.

        Parameters
        ----------
        working : 1 (head chamber works, off-side P2) or 2 (rod chamber, off-side P1)
        m : measurements (pressures in Pa)
        V1, V2 : chamber volumes (m^3)
        P0 : off-side set pressure (Pa)
        model : the controller's rig

        Returns
        -------
        LoadModel
            PL (N) and the coefficients of Eq. (19).
        """
        if working == 1:
            P2 = m.P2 if self.measured else P0
            return chamber_load(m.P1, P2, V1, V2, model, head=True, rod=self.measured)
        P1 = m.P1 if self.measured else P0
        return chamber_load(P1, m.P2, V1, V2, model, head=self.measured, rod=True)


#: This paper's design: the measured off-side pressure in Eqs. (19) and (22).
MEASURED_OFFSIDE = OffsidePolicy("offside", measured=True)
#: The authors' earlier design: the off-side pressure taken as the constant P0.
CONSTANT_P0 = OffsidePolicy("constp0", measured=False)
#: This paper's design with the regenerative raise T6 added to its mode table.
REGEN_OFFSIDE = OffsidePolicy("offside-regen", measured=True, regen=True)


@dataclass(frozen=True)
class ArcPeriod:
    """What both ARC controllers compute first in a control period.

    Attributes
    ----------
    m, d : measurements and desired motion
    xp : x'(q) (m/rad); V1, V2 : chamber volumes (m^3)
    x_err : cylinder position error x_L(q) - x_L(q_d) (m)
    xd_vel : desired cylinder velocity x'(q_d) qd_d (m/s)
    th : estimates th1..th6
    lo, hi : bounds of th1..th6; plo, phi : bounds of the regulators' [thb, thQ]
    s1 : Step 1; grad : the P_Ld gradient (:func:`desired_load_force_gradient`)
    """

    m: Measured
    d: Desired
    xp: Any
    V1: Any
    V2: Any
    x_err: Any
    xd_vel: Any
    th: list[Any]
    lo: list[Any]
    hi: list[Any]
    plo: list[Any]
    phi: list[Any]
    s1: Step1
    grad: list[Any]

    def log(self) -> dict[str, Any]:
        """The log entries every ARC controller shares."""
        return {"q_d": self.d.q_d, "qd_d": self.d.qd_d, "z1": self.s1.z1, "z2": self.s1.z2,
                "P_Ld": self.s1.P_Ld, "P_Lda": self.s1.P_Lda,
                **dict(zip(_TH, self.th, strict=True)), "x_err": self.x_err}


def arc_period(y: Any, w: Any, th: list[Any], P: ArcParams) -> ArcPeriod:
    """Shared start of an ARC control period (both ARC controllers).

    Parameters
    ----------
    y : measurements ``[q, qd, P1, P2]`` (rad, rad/s, Pa, Pa)
    w : desired motion ``[q_d, qd_d, qdd_d, qddd_d]`` (rad, rad/s, rad/s^2, rad/s^3)
    th : estimates th1..th6 (from the controller state)
    P : the controller's (prepared) parameters

    Returns
    -------
    ArcPeriod
        Geometry, bounds, Step 1 and the P_Ld gradient of this period.
    """
    M, g = P.model, P.settings.arc
    m, d = Measured.from_vector(y), Desired.from_vector(w)
    x_L = cylinder_position(m.q, M.geometry)
    V1, V2 = chamber_volumes(x_L, M.cylinder)
    x_err = x_L - cylinder_position(d.q_d, M.geometry)
    xd_vel = lever_arm(d.q_d, M.geometry) * d.qd_d
    lo, hi, plo, phi_ = estimate_bounds(M, g)
    s1 = step1(m, d, th, M, g)
    grad = desired_load_force_gradient(m, d, th, M, g)
    return ArcPeriod(m, d, lever_arm(m.q, M.geometry), V1, V2, x_err, xd_vel, th, lo, hi,
                     plo, phi_, s1, grad)


def adapt_estimates(k: ArcPeriod, tau: list[Any], dt: Any, P: ArcParams) -> list[Any]:
    """th1..th6 after one period of the projected adaptation law, Eq. (24), with the
    normalised rates of the settings (:func:`~pvtool.control.estimates.adaptation_rates`);
    ``dt`` is 0 where the adaptation is off."""
    G = adaptation_rates(P.settings.arc.gamma, k.lo, k.hi)
    return project_step(k.th, G, tau, dt, k.lo, k.hi)


def estimate_rate(k: ArcPeriod, th_next: list[Any], P: ArcParams
                  ) -> tuple[list[Any], list[Any]]:
    """dP_Ld/dth_hat (th1..th3, by AD) and th_hat' = (th_next - th) / dt of this period,
    the latter zero when the settings switch the term off (``dPLd_dtheta``)."""
    g = P.settings.arc
    grad = desired_load_force_theta_gradient(k.m, k.d, k.th, P.model, g)
    rate = [g.dPLd_dtheta * (n - o) / P.dt for n, o in zip(th_next[:3], k.th[:3],
                                                            strict=True)]
    return grad, rate
