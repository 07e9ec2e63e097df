"""The closed-loop engine's settings (:class:`SimConfig`), in a module of their own beside
:mod:`pvtool.sim.engine`, which imports them (``pvtool.sim.engine.SimConfig`` is the same
class)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimConfig:
    """Engine settings.

    ``dt`` control period (s); ``substeps`` RK4 steps per period; ``chunk`` periods per
    compiled call; ``compile`` with the C compiler. With ``adaptive``, each period picks
    the smallest count in ``substep_options`` that keeps |lambda h| below ``stability``
    for the plant's stiffness bound lambda
    (:meth:`~pvtool.model.plant.Plant.stiffness_bound`; RK4 is stable up to 2.78) and
    keeps the period's estimated pressure error below ``pressure_tol`` (Pa): that of the
    valve openings' transients and of the kinks and load-sense jumps where an opening
    crosses its deadband, where the period is split (:mod:`pvtool.sim.stepchoice`). So
    quiet periods cost one RK4 step and stiff or eventful ones get as many as they need.
    ``refine`` multiplies every period's chosen count (``refine=4``: the same choice with
    a quarter of the step, what the engine's accuracy is measured against). With
    ``loop`` (and ``compile``) a chunk is a C loop over the compiled period function
    (:mod:`pvtool.sim.loop`, the same results bit for bit); without it the unrolled chain
    of :func:`repeat_periods` is compiled.
    """

    dt: float = 1.0e-3
    substeps: int = 10
    adaptive: bool = True
    stability: float = 1.0
    substep_options: tuple[int, ...] = (1, 2, 3, 4, 6, 10, 16, 25, 40)
    chunk: int = 1000
    compile: bool = True
    loop: bool = True
    pressure_tol: float = 1.0
    refine: int = 1

    def __post_init__(self) -> None:
        if int(self.refine) != self.refine or self.refine < 1:
            raise ValueError(f"refine must be a whole number >= 1, not {self.refine!r}")
        if not self.pressure_tol > 0:
            raise ValueError(f"pressure_tol must be positive (Pa), not {self.pressure_tol!r}")
