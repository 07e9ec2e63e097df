"""The unrolled chain of control periods: the chunk function as CasADi builds it
(``SimConfig(loop=False)``, and without a C compiler), the same nested chain as
``mapaccum`` without its copies (:func:`repeat_periods`)."""

from __future__ import annotations

import casadi as ca


def _chain(name: str, parts: list[tuple[ca.Function, int]]) -> ca.Function:
    """Calls of ``parts`` (functions of :func:`repeat_periods`'s signature, each covering
    ``width`` periods) one after the other, states passed on, logs side by side."""
    f0 = parts[0][0]
    width = sum(w for _, w in parts)
    mxp, mxc = ca.MX.sym("xp", f0.size1_in(0)), ca.MX.sym("xc", f0.size1_in(1))
    mW, mh = ca.MX.sym("W", f0.size1_in(2), width), ca.MX.sym("h")
    mpd, mpc = ca.MX.sym("pd", f0.size1_in(4)), ca.MX.sym("pcd", f0.size1_in(5))
    xp, xc, logs, col = mxp, mxc, [], 0
    for f, w in parts:
        xp, xc, lg = f(xp, xc, mW[:, col:col + w], mh, mpd, mpc)
        logs.append(lg)
        col += w
    return ca.Function(name, [mxp, mxc, mW, mh, mpd, mpc], [xp, xc, ca.horzcat(*logs)])


def repeat_periods(step_fn: ca.Function, n: int, base: int = 10) -> ca.Function:
    """``n`` periods of ``step_fn``: ``(xp, xc, W[:, n], h, pd, pcd) -> (xp after n,
    xc after n, log[:, n])``.

    The same nested, unrolled chain as CasADi's ``mapaccum`` (base 10), but the prepared
    parameters ``pd`` and ``pcd`` are passed to every call as they are: ``mapaccum``
    stacks every input it does not accumulate, so each chunk copied them 1000 times
    (0.8 M numbers, a sixth of the run time), and it kept every period's states, which
    the engine does not need (they are in the log).
    """
    chain: list[tuple[ca.Function, int]] = []
    c, w = step_fn, 1
    while n:
        r = n % base
        chain += [(c, w)] * r
        n //= base
        if n:
            c, w = _chain(f"{c.name()}_x{base}", [(c, w)] * base), w * base
    return chain[0][0] if len(chain) == 1 and chain[0][1] == 1 else _chain("pv_acc", chain)
