"""Open-loop command schedules from CSV and TOML files, and their zero-order hold."""

from __future__ import annotations

import numpy as np
import pytest

from pvtool.control.openloop import CommandSchedule, OpenLoopController, load_schedule
from pvtool.errors import InputError


def test_csv_and_toml_give_the_same_schedule(tmp_path):
    csv = tmp_path / "s.csv"
    csv.write_text("# comment\nt,v1,v2,v3,v4,v5\n0,0,0,0,0,0\n0.5,0,3,0,0,2.5\n1.0,2.6,0,0,2.4,0\n")
    toml = tmp_path / "s.toml"
    toml.write_text("[[step]]\nt = 0.0\nv = [0, 0, 0, 0, 0]\n[[step]]\nt = 0.5\n"
                    "v = [0, 3, 0, 0, 2.5]\n[[step]]\nt = 1.0\nv = [2.6, 0, 0, 2.4, 0]\n")
    a, b = load_schedule(csv), load_schedule(toml)
    assert a == b
    t = np.array([-1.0, 0.0, 0.49, 0.5, 0.99, 1.0, 7.0])
    v = a.sample(t)
    assert v.shape == (5, 7)
    assert list(v[1]) == [0, 0, 0, 3, 3, 0, 0]  # held from each row's t until the next
    assert list(v[0]) == [0, 0, 0, 0, 0, 2.6, 2.6]


def test_conventional_schedule_has_one_command(tmp_path):
    csv = tmp_path / "u.csv"
    csv.write_text("t,u\n0,0\n0.2,3.5\n")
    s = load_schedule(csv, n_u=1)
    assert OpenLoopController(s, "conventional").exo_names == ("u",)
    with pytest.raises(InputError, match="needs 5"):
        OpenLoopController(s, "programmable")


@pytest.mark.parametrize("text,needle", [
    ("t,v1,v2,v3,v4\n0,0,0,0,0\n", "missing column v5"),
    ("t,v1,v2,v3,v4,v5\n0,0,0,x,0,0\n", "data row 1"),
    ("t,v1,v2,v3,v4,v5\n0,0,0,0,0,0\n0,1,1,1,1,1\n", "strictly increasing"),
])
def test_bad_csv_schedules(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=needle) as err:
        load_schedule(p)
    assert "bad.csv" in str(err.value) and "\n" not in str(err.value)


def test_schedule_needs_rows():
    with pytest.raises(InputError):
        CommandSchedule((), ())
