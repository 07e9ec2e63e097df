"""The C++ CSV formatter (pvtool.sim.csvformat) writes Python's ``%.10g`` digits, and
run CSVs come out byte for byte as the Python formatter writes them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import pvtool.sim.results as results
from pvtool.sim.csvformat import BLOCK_ROWS, find_cxx, format_rows

pytestmark = pytest.mark.skipif(find_cxx() is None, reason="needs a C++ compiler")

SPECIAL = [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 1e16, 1e15, 123456789012.0, 0.1,
           1e-5, 1e-4, 9.9999999995, 99999999995.0, 5e-324, 1.7976931348623157e308, 2.5,
           0.5, 1234567890.5, 1234567891.5, 6.9e6, -2e5, 1e-300,
           # whole numbers, written by the integer conversion below 1e10
           9999999999.0, -9999999999.0, 1e10, -1e10, 1e10 - 0.5, 2.0**53, 4294967296.0,
           -1.0, 1.0, 12.0, -0.5]


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def test_digits_are_pythons():
    rng = np.random.default_rng(5)
    wide = rng.normal(size=30000) * 10.0 ** rng.integers(-40, 40, 30000)
    ints = np.concatenate([rng.integers(-10**7, 10**7, 3000),
                           rng.integers(-10**11, 10**11, 3000)]).astype(float)
    v = np.concatenate([SPECIAL, wide, ints, np.nextafter(ints, np.inf)])
    cols = 3
    v = v[: len(v) // cols * cols].reshape(-1, cols)
    blocks = format_rows(v)
    assert blocks is not None and len(blocks) == -(-len(v) // BLOCK_ROWS)
    want = "".join(",".join(format(x, ".10g") for x in row) + "\n" for row in v.tolist())
    assert b"".join(blocks).decode() == want


def test_digits_at_ties_and_decade_edges():
    """Where the scaled fast path must hand over: powers of ten and their neighbours,
    exact ties of the tenth digit (round half to even) and the doubles next to them."""
    rng = np.random.default_rng(8)
    v = []
    for X in range(-15, 12):
        p = 10.0 ** X
        v += [p, *np.nextafter(p, [0.0, np.inf]), np.nextafter(np.nextafter(p, 0.0), 0.0)]
        digits = rng.integers(10**9, 10**10, 40).astype(float)
        ties = (digits + 0.5) * 10.0 ** (X - 9)
        v += [*ties, *np.nextafter(ties, 0.0), *np.nextafter(ties, np.inf),
              *(digits * 10.0 ** (X - 9))]
    v += [1234567890.5, 2.5e-5, 9.9999999995e-5, 0.00012345678905, 999999999.95]
    v = np.array(v + [-x for x in v])
    blocks = format_rows(v[:, None])
    assert blocks is not None
    assert b"".join(blocks).decode() == "".join(format(x, ".10g") + "\n" for x in v.tolist())


def test_a_single_number():
    for x in (-1.234567891e-308, 0.5, np.nan):
        blocks = format_rows(np.array([[x]]))
        assert blocks is not None and b"".join(blocks).decode() == format(x, ".10g") + "\n"


def _frame(n: int) -> pd.DataFrame:
    rng = np.random.default_rng(n)
    return pd.DataFrame({"t": np.arange(n) * 1e-3, "P1": rng.normal(2e6, 1e5, n),
                         "mode_name": rng.choice(["T1", "R3"], n),
                         "n": rng.integers(0, 9, n), "q": rng.normal(size=n) * 1e-7,
                         "E": np.where(rng.random(n) < 0.1, np.nan, rng.random(n))})


@pytest.mark.parametrize("n", [0, 1, BLOCK_ROWS + 7])
@pytest.mark.parametrize("columns", [None, ["t", "P1", "q", "E"], ["t", "P1", "E", "mode_name"],
                                     ["t", "q", "n", "mode_name"]])
def test_csv_bytes_as_python_writes_them(tmp_path, monkeypatch, n, columns):
    frame = _frame(n) if columns is None else _frame(n)[columns]
    results.write_frame_csv(frame, tmp_path / "c.csv", ("one", "two"))
    monkeypatch.setattr(results, "format_rows", lambda values, suffixes=None: None)
    results.write_frame_csv(frame, tmp_path / "py.csv", ("one", "two"))
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "py.csv").read_bytes()
    back = pd.read_csv(tmp_path / "c.csv", comment="#")
    assert len(back) == n and list(back.columns) == list(frame.columns)
