"""Tests of pvtool.model.params: the nominal rig file, exact TOML round trips and the
one-line errors that name the offending key."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pvtool.errors import InputError
from pvtool.model.params import VALVE_NAMES, Rig
from pvtool.model.rigfile import MAX_KNOTS, load_rig, rig_from_dict, rig_to_toml, save_rig

RIG_TOML = Path(__file__).resolve().parents[2] / "data" / "rig.toml"
INCH = 0.0254  # m


def _doc() -> dict[str, Any]:
    """A fresh parsed copy of data/rig.toml."""
    with RIG_TOML.open("rb") as fh:
        return tomllib.load(fh)


def _error(doc: dict[str, Any]) -> str:
    """The message of the InputError that ``doc`` raises; fails if none or multi-line."""
    with pytest.raises(InputError) as info:
        rig_from_dict(doc, "rig.toml")
    msg = str(info.value)
    assert "\n" not in msg, f"error message is not one line: {msg!r}"
    assert msg.startswith("rig.toml"), f"error message does not name the file: {msg!r}"
    return msg


# --------------------------------------------------------------------------------------
# The nominal rig
# --------------------------------------------------------------------------------------


def test_nominal_rig_loads_with_the_documented_values(rig: Rig) -> None:
    """The nominal rig data of docs/EQUATIONS.md, "Nominal rig"."""
    c = rig.cylinder
    # 2 in bore, 1 3/8 in rod: the areas follow from the diameters.
    assert c.A1 == pytest.approx(math.pi / 4 * (2 * INCH) ** 2, rel=1e-3)
    assert c.A2 == pytest.approx(math.pi / 4 * ((2 * INCH) ** 2 - (1.375 * INCH) ** 2), rel=1e-3)
    assert c.stroke == pytest.approx(10 * INCH)
    assert c.Vh2 == pytest.approx(4.0e-4 + c.A2 * c.stroke, rel=1e-12)
    assert rig.supply.Ps == pytest.approx(1000 * 6894.757, rel=1e-3)  # 1000 psi
    assert rig.supply.Pt == 0.0
    assert (rig.valve_dynamics.wv, rig.valve_dynamics.zv) == (353.6, 1.03)
    assert rig.geometry.phi0 == pytest.approx(math.radians(95.0))
    assert rig.arm.Gc0 == pytest.approx(40 * 9.81 * 0.6 + 25 * 9.81 * 1.5, rel=5e-3)
    assert len(rig.valves) == 5
    for v in rig.valves:
        assert 1.5 <= v.deadband <= 2.5
        # full open "about 40 L/min at 1 MPa" (6e-7 m^3/s/sqrt(Pa) is 36 L/min)
        assert v.K[-1] * math.sqrt(1e6) * 60e3 == pytest.approx(40.0, rel=0.15)


def test_load_rig_from_path_and_str(rig: Rig) -> None:
    assert load_rig(str(RIG_TOML)) == rig


def test_every_value_in_rig_toml_has_a_comment() -> None:
    for n, line in enumerate(RIG_TOML.read_text().splitlines(), 1):
        code = line.split("#", 1)[0].strip()
        if "=" in code and not code.startswith("name"):
            assert "#" in line, f"data/rig.toml line {n} has no unit/source comment: {line}"


# --------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------


def test_save_load_round_trip_is_exact(rig: Rig, tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    save_rig(rig, path)
    again = load_rig(path)
    assert again == rig
    # and a second generation is byte-identical
    save_rig(again, tmp_path / "rig2.toml")
    assert (tmp_path / "rig2.toml").read_text() == path.read_text()


def test_round_trip_of_awkward_floats(rig: Rig, tmp_path: Path) -> None:
    c = dataclasses.replace(rig.cylinder, A1=0.1 + 0.2 - 0.298, Vh1=1.0 / 3.0 * 1e-3)
    fluid = dataclasses.replace(rig.fluid, beta=7.000000000000001e8)
    arm = dataclasses.replace(rig.arm, psi=-1e-300, Df=5e-324)
    odd = dataclasses.replace(rig, cylinder=c, fluid=fluid, arm=arm, dPt=12345.678901234567)
    save_rig(odd, tmp_path / "odd.toml")
    assert load_rig(tmp_path / "odd.toml") == odd


def test_round_trip_of_names_with_toml_special_characters(rig: Rig, tmp_path: Path) -> None:
    for name in ('Purdue "boom" \\ C:\\rig', "tab\there, ünïcode", "two\nlines"):
        named = dataclasses.replace(rig, name=name)
        save_rig(named, tmp_path / "named.toml")
        try:
            again = load_rig(tmp_path / "named.toml")
        except InputError as err:
            pytest.fail(f"rig_to_toml wrote a name that does not read back ({name!r}): {err}")
        assert again.name == name


@settings(max_examples=30, deadline=None)
@given(
    steps=st.lists(st.floats(1e-12, 1e-6), min_size=MAX_KNOTS - 1, max_size=MAX_KNOTS - 1),
    beta=st.floats(1e7, 1e10),
    deadband=st.floats(0.0, 9.0),
)
def test_round_trip_of_random_tables(rig: Rig, steps: list[float], beta: float,
                                     deadband: float) -> None:
    K = [0.0]
    for s in steps[:len(rig.valves[1].opening_grid) - 1]:  # one increment per knot
        K.append(K[-1] + s)
    v2 = dataclasses.replace(rig.valves[1], K=tuple(K), deadband=deadband)
    r = dataclasses.replace(rig, valves=(rig.valves[0], v2, *rig.valves[2:]),
                            fluid=dataclasses.replace(rig.fluid, beta=beta))
    assert rig_from_dict(tomllib.loads(rig_to_toml(r))) == r


# --------------------------------------------------------------------------------------
# Errors: one line, naming the key
# --------------------------------------------------------------------------------------


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        *head, last = path.split(".")
        node = doc
        for k in head:
            node = node[k]
        node[last] = value
    return edit


def _del(path: str) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        *head, last = path.split(".")
        node = doc
        for k in head:
            node = node[k]
        del node[last]
    return edit


def _set_knot(valve: str, i: int, value: float) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        doc["valves"][valve]["K"][i] = value
    return edit


def _drop_knot(valve: str) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        doc["valves"][valve]["K"].pop()
    return edit


NOMINAL = _doc()
A1 = NOMINAL["cylinder"]["A1"]
A2 = NOMINAL["cylinder"]["A2"]
STROKE = NOMINAL["cylinder"]["stroke"]
K3 = NOMINAL["valves"]["v3"]["K"]

CASES = {
    # unknown keys and tables
    "unknown key": (_set("cylinder.A3", 1.0), ["unknown key", "cylinder.A3"]),
    "unknown valve key": (_set("valves.v4.gain", 1.0), ["unknown key", "valves.v4.gain"]),
    "unknown rig key": (_set("rig.colour", "red"), ["unknown key", "rig.colour"]),
    "unknown table": (_set("pump", {"Q": 1.0}), ["unknown table", "pump"]),
    "unknown valve": (_set("valves.v6", dict(NOMINAL["valves"]["v1"])), ["valves.v6"]),
    # missing keys and tables
    "missing key": (_del("arm.Df"), ["missing key", "arm.Df"]),
    "missing valve key": (_del("valves.v2.deadband"), ["missing key", "valves.v2.deadband"]),
    "missing rig key": (_del("rig.dPt"), ["missing key", "rig.dPt"]),
    "missing table": (_del("supply"), ["missing table", "supply"]),
    "missing valve table": (_del("valves.v5"), ["missing table", "valves.v5"]),
    "missing conventional": (_del("conventional"), ["missing table", "conventional"]),
    # wrong types
    "string for number": (_set("fluid.beta", "7e8"), ["fluid.beta", "number"]),
    "bool for number": (_set("arm.Jc", True), ["arm.Jc", "number"]),
    "list for number": (_set("cylinder.A1", [A1]), ["cylinder.A1", "number"]),
    "number for list": (_set("valves.v1.K", 1e-7), ["valves.v1.K", "list"]),
    "string in list": (_set_knot("v2", 3, "big"), ["valves.v2.K[3]", "number"]),
    "name not a string": (_set("rig.name", 5), ["rig.name", "string"]),
    "section not a table": (_set("cylinder", 5), ["cylinder", "table"]),
    "nan": (_set("supply.Ps", math.nan), ["supply.Ps", "finite"]),
    # unphysical values
    "A2 == A1": (_set("cylinder.A2", A1), ["cylinder.A2", "cylinder.A1"]),
    "A2 > A1": (_set("cylinder.A2", 1.5 * A1), ["cylinder.A2", "cylinder.A1"]),
    "Vh1 = 0": (_set("cylinder.Vh1", 0.0), ["cylinder.Vh1"]),
    "Vh1 < 0": (_set("cylinder.Vh1", -1e-5), ["cylinder.Vh1"]),
    "rod chamber empty at full stroke": (_set("cylinder.Vh2", A2 * STROKE), ["cylinder.Vh2"]),
    "rod chamber negative at full stroke": (_set("cylinder.Vh2", 0.9 * A2 * STROKE),
                                            ["cylinder.Vh2"]),
    "non-monotone table": (_set_knot("v3", 5, 0.5 * K3[4]), ["valves.v3.K", "monotone"]),
    "negative table value": (_set_knot("v4", 2, -1e-9), ["valves.v4.K[2]", "negative"]),
    "table length mismatch": (_drop_knot("v1"), ["valves.v1.K", "opening_grid"]),
    "non-monotone grid": (_set("valves.v5.opening_grid", [0.0, 0.25, 1.0, 0.5, 1.5, 2.0,
                                                          3.0, 4.0, 5.0, 6.0, 7.0, 8.0]),
                          ["valves.v5.opening_grid", "increasing"]),
    "conventional non-monotone": (_set("conventional.K", [0.0, 2e-7, 1e-7, 3e-7, 4e-7, 5e-7,
                                                          6e-7, 6e-7, 6e-7, 6e-7, 6e-7]),
                                  ["conventional.K", "monotone"]),
    "negative beta": (_set("fluid.beta", -7e8), ["fluid.beta"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_rig_is_a_one_line_error_naming_the_key(case: str) -> None:
    edit, needles = CASES[case]
    doc = copy.deepcopy(NOMINAL)
    edit(doc)
    msg = _error(doc)
    for needle in needles:
        assert needle in msg, f"{case}: message {msg!r} does not mention {needle!r}"


def test_a_valid_edit_is_accepted() -> None:
    # the validation is not over-eager: a slightly smaller rod chamber still loads
    doc = copy.deepcopy(NOMINAL)
    doc["cylinder"]["Vh2"] = 1.01 * A2 * STROKE
    assert rig_from_dict(doc).cylinder.Vh2 == 1.01 * A2 * STROKE


def test_invalid_toml_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(RIG_TOML.read_text().replace("A1 = 2.027e-3", "A1 = = 2.027e-3"))
    with pytest.raises(InputError) as info:
        load_rig(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "invalid TOML" in msg, msg


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "rig.toml"
    with pytest.raises(InputError) as info:
        load_rig(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "no such file" in msg, msg


def test_directory_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        load_rig(tmp_path)
    assert "\n" not in str(info.value) and str(tmp_path) in str(info.value)


def test_file_errors_name_the_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(RIG_TOML.read_text().replace("Vh1 = 4.0e-4", "Vh1 = -4.0e-4"))
    with pytest.raises(InputError) as info:
        load_rig(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "cylinder.Vh1" in msg, msg


def test_all_five_valves_are_checked() -> None:
    for name in VALVE_NAMES:
        doc = copy.deepcopy(NOMINAL)
        doc["valves"][name]["K"][-1] = -1.0
        last = len(doc["valves"][name]["K"]) - 1
        assert f"valves.{name}.K[{last}]" in _error(doc)
