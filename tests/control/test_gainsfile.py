"""Gains files (pvtool.control.gainsfile): complete output, exact round trip, partial
files, one-line errors naming the key."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from pvtool.control.gainsfile import load_settings, settings_record, settings_toml
from pvtool.control.settings import ArcGains, ControllerSettings, RegulatorSettings
from pvtool.errors import InputError


def test_complete_file_lists_every_field_with_its_unit():
    text = settings_toml(ControllerSettings())
    doc = tomllib.loads(text)
    s = ControllerSettings()
    for part in ("arc", "regulator", "modes", "valve_level"):
        obj = getattr(s, part)
        for f in dataclasses.fields(obj):
            assert f.name in doc[part], f"{part}.{f.name}"
            line = next(ln for ln in text.splitlines() if ln.startswith(f"{f.name} = "))
            assert f"# {f.metadata['unit']}" in line
    assert doc["gains"]["format"] == 1


def test_round_trip_is_exact(tmp_path):
    s = ControllerSettings(arc=dataclasses.replace(ArcGains(), k1=20.0, load_init=True,
                                                   gamma=(1e-9, 0.0, 3.3e-10, 1e-3, 0.0, 0.1)),
                           regulator=dataclasses.replace(RegulatorSettings(), P0=1.5e5))
    p = tmp_path / "g.toml"
    p.write_text(settings_toml(s))
    assert load_settings(p) == s


def test_partial_file_keeps_defaults(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text("[regulator]\nkp = 70\n[arc]\nload_init = true\n")
    s = load_settings(p)
    assert s.regulator.kp == 70.0 and s.arc.load_init is True
    assert s.arc.k1 == ArcGains().k1 and s.modes == ControllerSettings().modes


@pytest.mark.parametrize("text,match", [
    ("[arc]\nk9 = 1\n", r"g.toml: unknown key arc.k9; arc has k1, "),
    ("[bogus]\nx = 1\n", r"unknown table \[bogus\]"),
    ("[arc]\nk1 = 'fast'\n", "arc.k1 must be a number"),
    ("[arc]\nk1 = true\n", "arc.k1 must be a number"),
    ("[arc]\nload_init = 1\n", "arc.load_init must be true or false"),
    ("[arc]\ngamma = [1, 2]\n", "arc.gamma must be a list of 6 numbers"),
    ("[arc]\ngamma = [1, 2, 3, 4, 5, 'x']\n", r"arc.gamma\[5\] must be a number"),
    ("[regulator]\nP0 = nan\n", "regulator.P0 must be finite"),
    ("[gains]\nformat = 2\n", "newer pvtool"),
    ("[arc\n", "invalid TOML"),
])
def test_bad_gains_files_name_the_key(tmp_path, text, match):
    p = tmp_path / "g.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        load_settings(p)
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_record_is_plain_json():
    import json
    doc = settings_record(ControllerSettings())
    assert json.loads(json.dumps(doc)) == doc
    assert doc["arc"]["gamma"] == list(ArcGains().gamma)
