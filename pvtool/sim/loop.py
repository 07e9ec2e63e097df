"""The engine's chunk as a C loop over the generated period function.

The chunk function (:func:`~pvtool.sim.chain.repeat_periods`, CasADi's ``mapaccum``
chain) is unrolled into nested calls of ten, and every level of the nesting copies what it
passes on: the periods' columns of ``W`` into its work vector, the callee's logs out of
it, the states from call to call. Those copies were about a third of a run's time in the
compiled code (``perf``; BENCHMARKS.md). Here the same generated C code of the
period function (``pv_step``) and of the parameter preparations (``pv_prep``,
``pv_prepc``) is called from a loop of a few lines that hands each period its column of
``W`` and of the log by pointer and swaps two state buffers. The library has the chunk
function's name, signature and calling convention, so :class:`NativeFunction` calls it as
it called the unrolled chain, and the results are the same bit for bit (the same
functions are evaluated in the same order; tests/sim/test_loop.py compares them).
"""

from __future__ import annotations

import casadi as ca

from pvtool.codegen.compile import CompileInfo, NativeFunction, compile_function

#: The loop's optimisation level. -O3 gives the same logs bit for bit as -O2 (no
#: reassociation without -ffast-math) and ran the slow move 1.08-1.12x faster,
#: alternating in one process (BENCHMARKS.md), at about the same
#: compile time; the other libraries (identification, floors, CSV) keep -O2.
LOOP_OPT = "-O3"

#: The driver: ``pv_chunk(arg, res, iw, w, mem)`` with the chunk function's inputs
#: (xp, xc, W, h, pp, pc) and outputs (xp_end, xc_end, log); its work vector holds the
#: prepared parameters, two state buffers of each kind, then the callees' work. (The
#: generated code, in a file of the chunk's name, has ``{name}_casadi_int_size``.)
_DRIVER = """
CASADI_SYMBOL_EXPORT int {name}(const casadi_real** arg, casadi_real** res,
                               casadi_int* iw, casadi_real* w, int mem) {{
  const casadi_real* a[{sz_arg}];
  casadi_real* r[{sz_res}];
  casadi_real *pd = w, *pcd = pd + {n_pd}, *xa = pcd + {n_pcd}, *xb = xa + {n_x};
  casadi_real *ca = xb + {n_x}, *cb = ca + {n_xc1}, *ws = cb + {n_xc1}, *t;
  casadi_int i, k;
  int flag;
  a[0] = arg[4]; r[0] = pd;
  if ((flag = {prep}(a, r, iw, ws, 0))) return flag;
  a[0] = arg[5]; r[0] = pcd;
  if ((flag = {prepc}(a, r, iw, ws, 0))) return flag;
  for (i = 0; i < {n_x}; ++i) xa[i] = arg[0][i];
  for (i = 0; i < {n_xc}; ++i) ca[i] = arg[1][i];
  for (k = 0; k < {n}; ++k) {{
    a[0] = xa; a[1] = ca; a[2] = arg[2] + k * {n_w}; a[3] = arg[3]; a[4] = pd; a[5] = pcd;
    r[0] = xb; r[1] = cb; r[2] = res[2] ? res[2] + k * {n_log} : 0;
    if ((flag = {step}(a, r, iw, ws, 0))) return flag;
    t = xa; xa = xb; xb = t;
    t = ca; ca = cb; cb = t;
  }}
  if (res[0]) for (i = 0; i < {n_x}; ++i) res[0][i] = xa[i];
  if (res[1]) for (i = 0; i < {n_xc}; ++i) res[1][i] = ca[i];
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_work(casadi_int *sz_arg, casadi_int* sz_res,
                                    casadi_int *sz_iw, casadi_int *sz_w) {{
  if (sz_arg) *sz_arg = 6;
  if (sz_res) *sz_res = 3;
  if (sz_iw) *sz_iw = {sz_iw};
  if (sz_w) *sz_w = {sz_w};
  return 0;
}}
"""


def loop_source(chunk_fn: ca.Function, step_fn: ca.Function, prep_fn: ca.Function,
                prepc_fn: ca.Function, n: int) -> str:
    """C source of the chunk ``chunk_fn`` (``n`` periods of ``step_fn`` after
    ``prep_fn`` and ``prepc_fn``; signatures in :class:`~pvtool.sim.engine.EngineFunctions`)
    as a loop: CasADi's generated code of the three functions and :data:`_DRIVER`."""
    fns = (prep_fn, prepc_fn, step_fn)
    if chunk_fn.name() in {f.name() for f in fns}:
        raise ValueError(f"the chunk's name {chunk_fn.name()!r} is taken by a callee")
    cg = ca.CodeGenerator(f"{chunk_fn.name()}.c", {"with_header": False})
    for f in fns:
        cg.add(f)
    n_x, n_xc = step_fn.size1_in(0), step_fn.size1_in(1)
    n_pd, n_pcd = step_fn.size1_in(4), step_fn.size1_in(5)
    own = n_pd + n_pcd + 2 * n_x + 2 * max(n_xc, 1)
    driver = _DRIVER.format(
        name=chunk_fn.name(), prep=prep_fn.name(), prepc=prepc_fn.name(), step=step_fn.name(),
        n=n, n_x=n_x, n_xc=n_xc, n_xc1=max(n_xc, 1), n_pd=n_pd, n_pcd=n_pcd,
        n_w=step_fn.size1_in(2), n_log=step_fn.size1_out(2),
        sz_arg=max(f.sz_arg() for f in fns), sz_res=max(f.sz_res() for f in fns),
        sz_iw=max(max(f.sz_iw() for f in fns), 1), sz_w=own + max(f.sz_w() for f in fns))
    return cg.dump() + driver


def compile_loop(chunk_fn: ca.Function, step_fn: ca.Function, prep_fn: ca.Function,
                 prepc_fn: ca.Function, n: int, *, use_compiler: bool = True
                 ) -> tuple[NativeFunction | ca.Function, CompileInfo]:
    """The chunk ``chunk_fn`` compiled as a loop (:func:`loop_source`), cached like
    :func:`~pvtool.codegen.compile.compile_function` and called the same way; without a C
    compiler (or a usable cache) ``chunk_fn`` itself in CasADi's virtual machine, with
    the same notice."""
    return compile_function(
        chunk_fn, use_compiler=use_compiler, key_parts=("loop",), opt=LOOP_OPT,
        source=lambda: loop_source(chunk_fn, step_fn, prep_fn, prepc_fn, n))
