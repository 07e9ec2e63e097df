"""The controller registry: names, order, the matrix subset, building by name, and the
report style and matrix reading it."""

from __future__ import annotations

from pathlib import Path

import pytest

from pvtool.control.base import ordered_log
from pvtool.control.registry import (
    REGISTRY,
    build_controller,
    controller_names,
    get_spec,
    matrix_controllers,
)
from pvtool.control.trajectory import PRESETS
from pvtool.errors import InputError
from pvtool.model.rigfile import load_rig

RIG = load_rig(Path(__file__).resolve().parents[2] / "data" / "rig.toml")


def test_names_and_order():
    assert controller_names() == ("offside", "offside-regen", "constp0", "conventional",
                                  "conventional-matched", "position",
                                  "position-conventional")
    assert tuple(REGISTRY) == controller_names()
    assert matrix_controllers() == ("offside", "offside-regen", "constp0", "conventional",
                                    "conventional-matched")


def test_matched_baseline_runs_on_matched_ports():
    """The matched baseline's controller (and, through the scenario, its plant) has the
    B-port gain A2/A1; the symmetric one keeps the rig's."""
    from pvtool.sim.scenario import Scenario

    c = RIG.cylinder
    m = build_controller("conventional-matched", RIG, PRESETS["slow"])
    assert m.params.model.conventional.port_ratio == pytest.approx(c.A2 / c.A1)
    s = build_controller("conventional", RIG, PRESETS["slow"])
    assert s.params.model.conventional.port_ratio == 1.0
    sc = Scenario(RIG, PRESETS["slow"], controller="conventional-matched")
    assert sc.plant_rig.conventional.port_ratio == pytest.approx(c.A2 / c.A1)


@pytest.mark.parametrize("name", controller_names())
def test_every_entry_builds_its_controller(name):
    spec = get_spec(name)
    assert spec.name == name and spec.label
    assert spec.color.startswith("#") and spec.tint.startswith("#")
    ctrl = build_controller(name, RIG, PRESETS["slow"])
    assert ctrl.plant_kind == spec.plant_kind
    if name not in ("position-conventional", "conventional-matched"):
        assert ctrl.name == name
    else:
        assert ctrl.name == name.split("-")[0]


def test_unknown_name_lists_the_names():
    with pytest.raises(InputError) as info:
        get_spec("bogus")
    msg = str(info.value)
    assert "'bogus'" in msg and "\n" not in msg
    assert all(n in msg for n in controller_names())
    with pytest.raises(InputError):
        build_controller("bogus", RIG, PRESETS["slow"])


def test_style_and_matrix_read_the_registry():
    from pvtool.report import style
    from pvtool.sim.matrix import MATRIX_CONTROLLERS, MatrixSpec

    assert style.CONTROLLERS == MATRIX_CONTROLLERS == matrix_controllers()
    assert MatrixSpec.__dataclass_fields__["controllers"].default == matrix_controllers()
    for c in style.CONTROLLERS:
        assert style.controller_label(c) == REGISTRY[c].label
        assert style.controller_color(c) == REGISTRY[c].color
        assert style.controller_tint(c) == REGISTRY[c].tint


def test_logs_are_ordered_by_log_names():
    ctrl = build_controller("position", RIG, PRESETS["slow"])
    assert ordered_log(ctrl, {"z1": 2.0, "q_d": 1.0}) == [1.0, 2.0]
    with pytest.raises(ValueError, match="missing"):
        ordered_log(ctrl, {"q_d": 1.0})
    with pytest.raises(ValueError, match="not declared"):
        ordered_log(ctrl, {"q_d": 1.0, "z1": 2.0, "extra": 3.0})
