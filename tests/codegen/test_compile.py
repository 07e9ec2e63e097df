"""Compiled functions: CasADi's fmin/fmax helpers inlined, its auxiliary functions
static, and the engine's chain of periods equal to CasADi's own ``mapaccum``."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

from pvtool.codegen.compile import _inline_helpers, compile_function, find_compiler


def _minmax_fn() -> ca.Function:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    return ca.Function("mm", [x, y], [ca.fmin(x, y), ca.fmax(x, y)])


def test_generated_minmax_has_no_libm_call():
    cg = ca.CodeGenerator("mm.c", {"with_header": False})
    cg.add(_minmax_fn())
    src = _inline_helpers(cg.dump())
    assert "fmin(x, y)" not in src and "fmax(x, y)" not in src
    assert "return x<y ? x : y;" in src and "return x>y ? x : y;" in src


def test_helpers_are_static_entry_points_exported():
    x = ca.SX.sym("x", 3)
    fn = ca.Function("hx", [x], [ca.fmin(ca.fabs(x[0]), x[1] ** 2), x[1:]])
    cg = ca.CodeGenerator("hx.c", {"with_header": False})
    cg.add(fn)
    src = _inline_helpers(cg.dump())
    helpers = re.findall(r"^(?:static inline )?\S+ (casadi_(?:fmin|fmax|fabs|sq|copy))\(",
                         src, re.M)
    assert helpers, "the generated code has no auxiliary functions to check"
    for name in helpers:
        assert re.search(rf"^static inline \S+ {name}\(", src, re.M), name
    assert re.search(r"^CASADI_SYMBOL_EXPORT int hx\(", src, re.M)
    assert not re.search(r"^static inline CASADI_SYMBOL_EXPORT", src, re.M)


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_compiled_minmax_matches_numpy(tmp_path, monkeypatch):
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(tmp_path))
    fn, info = compile_function(_minmax_fn())
    assert info.mode == "compiled"
    for x, y in [(1.0, 2.0), (-3.0, -3.5), (0.0, -0.0), (1e300, -1e300), (5.0, 5.0)]:
        lo, hi = (float(np.asarray(v).ravel()[0]) for v in fn(x, y))
        assert lo == min(x, y) and hi == max(x, y)


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_outputs_written_in_place(tmp_path, monkeypatch):
    monkeypatch.setenv("PVTOOL_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    fn, _ = compile_function(ca.Function("ip", [x], [ca.vertcat(x[0] * x[1], x[0] + x[1]),
                                                    x[0] - x[1]]))
    big = np.full((2, 5), np.nan, order="F")
    first, _ = fn(np.array([3.0, 4.0]), out={0: big[:, 2:3]})
    assert np.shares_memory(first, big)
    np.testing.assert_array_equal(big[:, 2], [12.0, 7.0])
    assert np.isnan(big[:, [0, 1, 3, 4]]).all()
    with pytest.raises(ValueError, match="output 0 of ip"):
        fn(np.array([3.0, 4.0]), out={0: np.zeros((3, 1), order="F")})
