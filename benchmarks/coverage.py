"""Benchmark: coverage of the 95 % intervals of identification (docs/identification.md,
"Coverage on synthetic logs").

Usage::

    python benchmarks/coverage.py [--seeds N] [--seconds S] [--hac-s B]
        [--truth RIG.toml] [--effects SYNTH.toml] [--tables-on-grid] [--air-floor-only]
        [--save OUT.npz] [--nominal-deadband-sd SD]

For each seed a synthetic identification log of S s (``pvtool synth``'s generator with the
truth rig ``--truth``, default data/truth.toml, and the truth-plant and sensor settings of
the ``[synth.plant]`` / ``[synth.sensors]`` tables of ``--effects``, default the truth file;
benchmarks/coverage/*.toml switch the effects the identification model does not have off, or
one on at a time) is identified by both stages. With ``--tables-on-grid`` the truth's flow
tables are first replaced by their piecewise-linear interpolation through the nominal rig's
knots, so that the model's 1 V grid represents them exactly; with ``--air-floor-only`` the
entrained air is replaced by a pressure floor below -0.35 bar gauge (:func:`floor_only_air`:
without any, the truth crosses absolute zero when a chamber cavitates; with alpha0 small
enough not to matter above -0.3 bar its RK4 integration diverges). Checked against the
truth: beta, alpha0 (the entrained air), the deadband of v3 and two knots of v3 (a linear
table in the truth, so the grid carries no interpolation error), and, pooled, every
estimated entry of p. Printed per target (alpha0 on the seeds where it has an SE, whatever
its status): the fraction of seeds whose interval ``estimate +- 1.96 SE`` contains the truth
(with the robust SE of identification, the HAC sandwich with a bandwidth of B s; for
comparison with the white-residual SE and with the window-cluster sandwich over 2 s blocks
it replaced), the mean error over the seeds in units of the median robust SE (bias / SE),
the standard deviation of the estimates over the seeds over the median robust SE (SD / SE)
and the mean and SD of the standardised errors (error / SE, SD about 1 if the SE is
calibrated: the SE differs up to 100-fold between seeds, so SD / median SE mixes seeds;
"frozen values exact": the same without the two-step term of
:mod:`pvtool.identify.uncertainty.twostep`; ``--nominal-deadband-sd`` sets the
identification setting ``nominal_deadband_sd``, 0 for the deadbands stage 1 left nominal
taken as exact; ``--hac-s`` sets ``hac_s``). ``--save`` keeps per seed the estimates, the
truth, the covariances and the windows' and intervals' profiled scores (to compare
covariance estimators without refitting).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from pvtool.identify.parameters import FROM_STAGE1, NOMINAL, ParameterSet

ROOT = Path(__file__).resolve().parents[1]
Z95 = 1.959964
#: Statuses of the values stage 2 keeps that carry an SE, whose intervals are counted
#: apart from the estimated entries.
KEPT = (FROM_STAGE1, NOMINAL)
#: Gauge pressure (Pa) below which ``--air-floor-only`` lowers the truth's modulus.
FLOOR_TOP = -0.35e5


def on_grid(truth, rig):
    """``truth`` with each flow table replaced by its piecewise-linear interpolation
    through the nominal rig's knots (same truth grid, representable by the model)."""
    valves = []
    for tv, rv in zip(truth.valves, rig.valves, strict=True):
        knots = np.interp(rv.opening_grid, tv.opening_grid, tv.K)
        K = np.interp(tv.opening_grid, rv.opening_grid, knots)
        valves.append(dataclasses.replace(tv, K=tuple(float(k) for k in K)))
    return dataclasses.replace(truth, valves=tuple(valves))


def true_p(rig, truth, layout, alpha0: float) -> np.ndarray:
    """The truth as the model's parameter vector (its tables at the nominal knots, the
    truth plant's entrained air ``alpha0``)."""
    K = [tuple(np.interp(rv.opening_grid, tv.opening_grid, tv.K))
         for tv, rv in zip(truth.valves, rig.valves, strict=True)]
    return layout.vector(ParameterSet(beta=truth.fluid.beta, alpha0=alpha0,
                                      deadbands=tuple(v.deadband for v in truth.valves),
                                      K=tuple(K)))


def _entry(layout, **where) -> int:
    """The position in the parameter vector of the one entry ``where`` names (as
    :meth:`~pvtool.identify.estimation.pressure_model.Layout.direction` takes it)."""
    (j,) = np.flatnonzero(layout.direction(**where))
    return int(j)


def targets(rig, layout) -> dict[str, int]:
    """Entries of the parameter vector checked one by one."""
    grid = list(rig.valves[2].opening_grid)
    out = {"beta": _entry(layout, beta=1.0), "alpha0": _entry(layout, alpha0=1.0),
           "v3 deadband": _entry(layout, deadbands={2: 1.0})}
    for g in (2.0, 4.0):
        out[f"v3 K({g:g} V)"] = _entry(layout, knots={2: np.eye(len(grid))[grid.index(g)]})
    return out


def floor_only_air() -> None:
    """Replace the truth plant's entrained air by a pressure floor only: ``beta_e = beta``
    above :data:`FLOOR_TOP` (Pa gauge), falling to 0 at vacuum as a smoothstep in the
    absolute pressure (so the truth stays above absolute zero, as the air keeps it, and
    the model is exact wherever identification fits: samples below -0.3 bar are
    cavitation and left out). The caller halves the truth's RK4 substep for the steeper
    floor."""
    from pvtool.model import ops
    from pvtool.synth import truth_plant

    def floor(P, beta, alpha0, n_air, P_atm):
        x = ops.clip((P + P_atm) / (P_atm + FLOOR_TOP), 0.0, 1.0)
        return beta * x * x * (3.0 - 2.0 * x)

    truth_plant.effective_bulk_modulus = floor


def _scores(s1, opt, settings) -> dict[str, np.ndarray]:
    """Stage 2's robust covariance's inputs at the optimum, as the uncertainty forms them
    (the free parameters' information): the windows' start times in the fitted data (s),
    their scores and their intervals', the condensed matrix and the directions in p."""
    from pvtool.identify.uncertainty.stage1 import nominal_deadbands

    nom = nominal_deadbands(s1, opt.layout)
    M = np.hstack([opt.full.M, nom])
    keep = np.concatenate([opt.keep, np.zeros(nom.shape[1], dtype=bool)])
    info = opt.information(M).restricted(keep)
    win_k = np.array([sc.shape[0] for sc in info.scores])
    starts = np.cumsum([0, *win_k])[:-1] * settings.output_error.interval_s
    return dict(starts=starts, scores=np.array([sc.sum(axis=0) for sc in info.scores]),
                H=info.H, M=M[:, keep], iscores=np.vstack(info.scores), win_k=win_k)


def cluster_covariance(r: dict[str, np.ndarray], block_s: float) -> np.ndarray:
    """Covariance of p by the previous estimator, for comparison: the cluster sandwich
    ``G/(G-1) H^-1 (sum_c s_c s_c^T) H^-1`` over blocks of consecutive windows of
    ``block_s`` s of fitted data (its rank is at most G - 1)."""
    cid = (r["starts"] // block_s).astype(int)
    S = np.zeros((int(cid.max()) + 1, r["H"].shape[0]))
    np.add.at(S, cid, r["scores"])
    G = S.shape[0]
    Hinv = np.linalg.pinv(r["H"])
    return r["M"] @ (Hinv @ (S.T @ S) @ Hinv * (G / max(1, G - 1))) @ r["M"].T


def one_seed(seed: int, seconds: float, rig, truth, effects, settings, substep: float
             ) -> dict[str, np.ndarray]:
    """Estimate, status, robust and white-residual covariance of p for one seed (the
    truth simulated with RK4 substeps of ``substep`` s)."""
    from pvtool.identify.estimation.continuity import stack
    from pvtool.identify.estimation.equation_error import equation_error
    from pvtool.identify.estimation.preprocess import prepare
    from pvtool.identify.estimation.pressure_model import PressureModel
    from pvtool.identify.estimation.starts import best_fit
    from pvtool.identify.readers import read_log
    from pvtool.identify.uncertainty.compose import uncertainty
    from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

    extra, sensors = effects
    with tempfile.TemporaryDirectory() as tmp:
        spec = LogSpec("ident.csv.gz", seconds, 0.0, pressure_unit="bar")
        opts = SynthSettings(seed=seed, specs=(spec,), sensors=sensors, extra=extra,
                             substep=substep)
        path = synthesize_logs(rig, truth, tmp, opts)[0]
        prep = prepare(read_log(path), rig, settings.preprocess)
    st = stack([prep], rig)
    s1 = equation_error(st, rig, settings.equation_error)
    model = PressureModel(rig, prep.dt, settings.output_error)
    best, refits = best_fit([prep], st, rig, s1, model, settings)
    for r in refits:
        print(f"seed {seed}: {r.text()}", flush=True)
    s1, opt = best.s1, best.s2
    unc = uncertainty(s1, opt, st, rig, settings)
    status = model.layout.vector(unc.status, dtype=object)
    est = np.array([x == "estimated" for x in status])
    kept = {k: np.array([x == k for x in status]) for k in KEPT}
    out = {"p": opt.p, "cov": unc.cov_p, "cov_white": unc.cov_p_white, "est": est,
           **{f"kept_{k}": v for k, v in kept.items()},
           "cov_stage2": unc.cov_p_stage2, "stage1_scale": np.array(unc.stage1_scale),
           "grid_var": unc.grid_var,
           "db_identified": np.array(s1.deadband_identified),
           **_scores(s1, opt, settings)}
    out["cov_cluster"] = cluster_covariance(out, 2.0)
    return out


def statistics(err, se, se_w) -> tuple[float, ...]:
    """Over the seeds where a target is estimated (arrays of its error, robust and
    comparison SE): coverage (robust, comparison), mean error / median SE, SD of the
    errors / median SE, and the mean and SD of the standardised errors error / SE (NaN
    where the SE is 0: a value the stage-2-only covariance holds exact)."""
    med = float(np.median(se)) or float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(se > 0, err / np.where(se > 0, se, 1.0), np.nan)
    sd = float(np.std(err, ddof=1)) if len(err) > 1 else float("nan")
    sd_z = float(np.std(z, ddof=1)) if len(z) > 1 else float("nan")
    return (float(np.mean(np.abs(z) <= Z95)), float(np.mean(np.abs(err) <= Z95 * se_w)),
            float(np.mean(err)) / med, sd / med, float(np.mean(z)), sd_z)


def counted(r: dict[str, np.ndarray], name: str, j: int) -> bool:
    """Whether target ``name`` (entry ``j`` of p) counts in seed ``r``: estimated with an
    SE; alpha0 with any status that has one (stage 2 keeps it from stage 1 on most)."""
    kept = name == "alpha0" and any(r[f"kept_{k}"][j] for k in KEPT)
    return bool((r["est"][j] or kept) and r["cov"][j, j] > 0.0)


def report(runs: list[dict[str, np.ndarray]], p_true: np.ndarray, names: dict[str, int]
           ) -> list[str]:
    """Lines of the summary over the seeds."""
    lines = []
    for name, j in names.items():
        ok = [r for r in runs if counted(r, name, j)]
        if not ok:
            lines.append(f"  {name}: not estimated on any seed")
            continue
        err = np.array([r["p"][j] - p_true[j] for r in ok])
        se = np.sqrt([r["cov"][j, j] for r in ok])
        se_w = np.sqrt([max(r["cov_white"][j, j], 0.0) for r in ok])
        se_c = np.sqrt([max(r["cov_cluster"][j, j], 0.0) for r in ok])
        cov, cov_w, bias, ratio, mz, sz = statistics(err, se, se_w)
        cov_c = statistics(err, se, se_c)[1]
        se_2 = np.sqrt([max(r["cov_stage2"][j, j], 0.0) for r in ok])
        cov_2, mz_2 = (lambda s: (s[0], s[4]))(statistics(err, se_2, se_2))
        lines.append(f"  {name}: coverage {100 * cov:.0f} % of {len(ok)} seeds "
                     f"(frozen values exact {100 * cov_2:.0f} %, mean error / SE "
                     f"{mz_2:+.2f}; white-residual SE {100 * cov_w:.0f} %, window-cluster "
                     f"sandwich {100 * cov_c:.0f} %); bias / median SE "
                     f"{bias:+.2f}, SD / median SE {ratio:.2f}; error / SE: mean {mz:+.2f}, "
                     f"SD {sz:.2f}")
    z = np.concatenate([(r["p"] - p_true)[r["est"]] / np.sqrt(np.diag(r["cov"])[r["est"]])
                        for r in runs])
    z2 = np.concatenate([(r["p"] - p_true)[r["est"]]
                         / np.sqrt(np.diag(r["cov_stage2"])[r["est"]]) for r in runs])
    zg = np.concatenate([(r["p"] - p_true)[r["est"]] / np.sqrt(
        (np.diag(r["cov"]) - r["grid_var"])[r["est"]]) for r in runs])
    lines.append(f"  all estimated entries of p ({z.size}): coverage "
                 f"{100 * np.mean(np.abs(z) <= Z95):.0f} %, median |error| / SE "
                 f"{np.median(np.abs(z)):.2f} (0.67 if calibrated); frozen values exact: "
                 f"{100 * np.mean(np.abs(z2) <= Z95):.0f} %, {np.median(np.abs(z2)):.2f}; "
                 f"without the grid term: {100 * np.mean(np.abs(zg) <= Z95):.0f} %")
    for k in KEPT:  # the values stage 2 keeps, with the SE identification reports
        m = [(r["p"] - p_true)[r[f"kept_{k}"]] / np.sqrt(np.diag(r["cov"])[r[f"kept_{k}"]])
             for r in runs]
        mg = [(r["p"] - p_true)[r[f"kept_{k}"]] / np.sqrt(
            (np.diag(r["cov"]) - r["grid_var"])[r[f"kept_{k}"]]) for r in runs]
        zk, zkg = (np.concatenate(a) if a else np.zeros(0) for a in (m, mg))
        zk, zkg = zk[np.isfinite(zk)], zkg[np.isfinite(zkg)]
        lines.append(f"  entries with status {k!r} ({zk.size}): " + (
            f"coverage {100 * np.mean(np.abs(zk) <= Z95):.0f} %, median |error| / SE "
            f"{np.median(np.abs(zk)):.2f}; without the grid term "
            f"{100 * np.mean(np.abs(zkg) <= Z95):.0f} %" if zk.size else "none"))
    return lines


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--hac-s", type=float, default=None)
    ap.add_argument("--truth", type=Path, default=ROOT / "data/truth.toml")
    ap.add_argument("--effects", type=Path, default=None)
    ap.add_argument("--tables-on-grid", action="store_true")
    ap.add_argument("--air-floor-only", action="store_true")
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--nominal-deadband-sd", type=float, default=None)
    args = ap.parse_args(argv)
    from pvtool.identify.estimation.pressure_model import Layout
    from pvtool.identify.settings import IdentifySettings
    from pvtool.model.rigfile import load_rig
    from pvtool.synth.acquisition import load_synth_effects

    settings = IdentifySettings()
    unc = settings.uncertainty
    if args.hac_s is not None:
        unc = dataclasses.replace(unc, hac_s=args.hac_s)
    if args.nominal_deadband_sd is not None:
        unc = dataclasses.replace(unc, nominal_deadband_sd=args.nominal_deadband_sd)
    settings = dataclasses.replace(settings, uncertainty=unc)
    substep = 1.0e-4
    if args.air_floor_only:
        floor_only_air()
        substep = 5.0e-5
    rig, truth = load_rig(ROOT / "data/rig.toml"), load_rig(args.truth)
    if args.tables_on_grid:
        truth = on_grid(truth, rig)
    effects = load_synth_effects(args.effects or args.truth)
    layout = Layout(tuple(tuple(v.opening_grid) for v in rig.valves))
    # with --air-floor-only the truth's modulus is beta wherever identification fits
    alpha0 = 0.0 if args.air_floor_only else effects[0].alpha0
    p_true, names = true_p(rig, truth, layout, alpha0), targets(rig, layout)
    runs = []
    for seed in range(1000, 1000 + args.seeds):
        runs.append(one_seed(seed, args.seconds, rig, truth, effects, settings, substep))
        r = runs[-1]
        z = [f"{n} {(r['p'][j] - p_true[j]) / np.sqrt(r['cov'][j, j]):+.2f} SE"
             if counted(r, n, j) else f"{n} not estimated"
             for n, j in names.items()]
        print(f"seed {seed}: " + ", ".join(z)
              + f"; stage-1 covariance x {float(r['stage1_scale']):.3g}", flush=True)
    print(f"{args.seeds} seeds, {args.seconds:g} s logs, HAC bandwidth "
          f"{settings.uncertainty.hac_s:g} s, "
          f"truth {args.truth.name}{' (tables on the grid)' if args.tables_on_grid else ''}"
          f", effects {(args.effects or args.truth).name}"
          f"{' (air: floor only)' if args.air_floor_only else ''}:")
    print("\n".join(report(runs, p_true, names)))
    if args.save is not None:
        np.savez(args.save, p_true=p_true, **{f"{k}_{i}": v for i, r in enumerate(runs)
                                              for k, v in r.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
