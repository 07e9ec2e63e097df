"""Cylinder mounting kinematics: L(q), x_L(q) and x'(q) = dx_L/dq."""

from __future__ import annotations

from typing import Any

from pvtool.model import ops
from pvtool.model.params import Geometry


def cylinder_length(q: Any, g: Geometry) -> Any:
    """Pin-to-pin cylinder length L(q) in m for boom angle ``q`` in rad."""
    return ops.sqrt(g.a**2 + g.b**2 - 2.0 * g.a * g.b * ops.cos_sum(q, g.phi0))


def cylinder_position(q: Any, g: Geometry) -> Any:
    """Cylinder displacement x_L(q) = L(q) - Lmin in m."""
    return cylinder_length(q, g) - g.Lmin


def lever_arm(q: Any, g: Geometry) -> Any:
    """x'(q) = dx_L/dq in m/rad (the paper's dx_L/dq2)."""
    return g.a * g.b * ops.sin_sum(q, g.phi0) / cylinder_length(q, g)
