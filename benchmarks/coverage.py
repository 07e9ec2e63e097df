"""Benchmark: coverage of the 95 % intervals of identification (issue 12, part 5).

Usage::

    python benchmarks/coverage.py [--seeds N] [--seconds S] [--cluster-s C]

For each seed a synthetic identification log of S s (``pvtool synth``'s generator with
its truth plant, data/truth.toml: friction, a pressure floor and a tank ripple the
identification model does not have) is identified by both stages; the 95 % interval
``estimate +- 1.96 SE`` of beta, the deadband of v3 and two knots of v3 (a linear table
in the truth, so the 1 V grid carries no interpolation error) is checked against the
truth, with the robust (cluster sandwich, blocks of C s) and the white-residual
standard errors. Prints the fraction of seeds whose interval contains the truth.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
Z95 = 1.959964


def targets(rig, truth, layout) -> dict[str, tuple[int, float]]:
    """Entries of the parameter vector checked, with their true values."""
    v3 = truth.valves[2]
    grid = list(rig.valves[2].opening_grid)
    sl = layout.knot_slice(2)
    out = {"beta": (0, float(truth.fluid.beta)), "v3 deadband": (3, float(v3.deadband))}
    for g in (2.0, 4.0):
        out[f"v3 K({g:g} V)"] = (sl.start + grid.index(g) - 1,
                                 float(np.interp(g, v3.opening_grid, v3.K)))
    return out


def one_seed(seed: int, seconds: float, rig, truth) -> dict[str, tuple[float, ...]]:
    """Estimate, robust and white standard errors and status of each target."""
    from pvtool.identify.continuity import stack
    from pvtool.identify.equation_error import equation_error
    from pvtool.identify.output_error import output_error
    from pvtool.identify.preprocess import prepare
    from pvtool.identify.pressure_model import Layout
    from pvtool.identify.readers import read_log
    from pvtool.identify.synth import LogSpec, SynthSettings, synthesize_logs

    with tempfile.TemporaryDirectory() as tmp:
        spec = LogSpec("ident.csv.gz", seconds, 0.0, pressure_unit="bar")
        path = synthesize_logs(rig, truth, tmp, SynthSettings(seed=seed, specs=(spec,)))[0]
        prep = prepare(read_log(path), rig)
    s1 = equation_error(stack([prep], rig), rig)
    s2, _ = output_error([prep], rig, s1)
    layout = Layout(tuple(tuple(v.opening_grid) for v in rig.valves))
    out = {}
    for name, (j, true) in targets(rig, truth, layout).items():
        se = float(np.sqrt(max(s2.cov_p[j, j], 0.0)))
        se_w = float(np.sqrt(max(s2.cov_p_white[j, j], 0.0)))
        est = s2.status_p[j] == "estimated" and se > 0.0
        out[name] = (float(s2.p[j]), se, se_w, true, est)
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--cluster-s", type=float, default=None)
    args = ap.parse_args(argv)
    from pvtool.identify import output_error as oe
    from pvtool.model.rigfile import load_rig

    if args.cluster_s is not None:
        oe.CLUSTER_S = args.cluster_s
    rig, truth = load_rig(ROOT / "data/rig.toml"), load_rig(ROOT / "data/truth.toml")
    hits: dict[str, list[tuple[bool, bool, float]]] = {}
    for seed in range(args.seeds):
        res = one_seed(1000 + seed, args.seconds, rig, truth)
        line = []
        for name, (p, se, se_w, true, est) in res.items():
            if not est:
                line.append(f"{name} not estimated")
                continue
            hits.setdefault(name, []).append((abs(p - true) <= Z95 * se,
                                              abs(p - true) <= Z95 * se_w, se / se_w))
            line.append(f"{name} {(p - true) / se:+.2f} SE")
        print(f"seed {1000 + seed}: " + ", ".join(line), flush=True)
    print(f"{args.seeds} seeds, {args.seconds:g} s logs, clusters of {oe.CLUSTER_S:g} s:")
    for name, h in hits.items():
        rob = np.mean([a for a, _, _ in h])
        white = np.mean([b for _, b, _ in h])
        ratio = np.median([r for _, _, r in h])
        print(f"  {name}: 95 % interval contains the truth in {100 * rob:.0f} % of "
              f"{len(h)} seeds (white-residual SE: {100 * white:.0f} %; robust SE / white "
              f"SE median {ratio:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
