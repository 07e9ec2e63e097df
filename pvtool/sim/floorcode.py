"""The floor's interval function and its Jacobian as compiled C, cached across processes.

Almost all of an IPOPT iteration of the floor (:mod:`pvtool.sim.floor`) is the constraint
Jacobian, i.e. the Jacobian of the interval function ``F(x, u)`` (20 engine periods of
RK4) at every interval. Here CasADi generates the C code of ``F`` and of
``F.jacobian()`` (named ``jac_<name>``, the name :func:`casadi.external` looks for when
a derivative is asked), :func:`~pvtool.codegen.compile.compile_library` compiles it once
(keyed by the source's hash, so a second process with the same plant, payload and
settings loads it at once) and :func:`casadi.external` loads it. In the NLP the external
is mapped over the intervals; CasADi forms the directional derivatives it needs from the
compiled Jacobian. Without a C compiler (or a usable cache) ``F`` itself runs in
CasADi's virtual machine, with a notice.
"""

from __future__ import annotations

import casadi as ca

from pvtool.codegen.compile import CompileInfo, compile_function


def interval_source(F: ca.Function) -> str:
    """C source of ``F`` and of its Jacobian ``jac_<name>`` (CasADi's code generator)."""
    cg = ca.CodeGenerator(f"{F.name()}.c", {"with_header": False})
    cg.add(F)
    cg.add(F.jacobian())
    return cg.dump()


def compiled_interval(F: ca.Function, *, use_compiler: bool = True
                      ) -> tuple[ca.Function, CompileInfo]:
    """``F`` (an interval function, :func:`~pvtool.sim.floor.interval_function`) as a
    compiled external with its Jacobian, cached (module docstring); without a compiler
    or a usable cache ``F`` itself, with a notice."""
    return compile_function(F, use_compiler=use_compiler, key_parts=("floor-interval",),
                            source=lambda: interval_source(F),
                            load=lambda path: ca.external(F.name(), str(path)),
                            fallback="running the floor's problem uncompiled")
