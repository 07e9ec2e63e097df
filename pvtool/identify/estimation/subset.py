"""Excitation-chosen subset of long identification logs.

Both estimation stages cost time in proportion to the samples they fit, and a long
recording repeats the same manoeuvres: past ``budget_s`` seconds of identification data
(:class:`~pvtool.identify.settings.SubsetSettings`) the estimator fits a subset, chosen
by excitation, and the full logs stay for validation (the pipeline validates the model on
every sample of them).

The logs are cut into segments of ``segment_s`` s. The excitation of a segment is what
stage 1 counts to decide whether a knot is identified
(:func:`~pvtool.identify.estimation.continuity.knot_samples`): per valve and knot, the
usable samples where the knot's basis weight (nominal deadband) is at least
``knot_weight_min`` at a pressure drop above ``dp_min_factor dPt``; one more feature,
the usable samples, informs beta (every moving sample does). Segments are taken
greedily by the gain ``sum_f log((1 + n_f + c_f) / (1 + n_f))`` (``n_f`` the samples of
feature ``f`` chosen so far, ``c_f`` the segment's): diminishing returns, so the first
samples of a rarely excited knot weigh more than more of a common one, until the budget
is spent. The chosen segments of a log are joined in time order into one
:class:`~pvtool.identify.estimation.preprocess.Prepared` (the filtered signals are those
of the full log), with ``join_mask_s`` masked on each side of every join so that no
filter of stage 1 and no shooting interval of stage 2 crosses one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.settings import EquationErrorSettings, IdentifySettings
from pvtool.model.params import Rig
from pvtool.model.valves import table_basis, valve_pressure_drops

#: Samples processed at a time while counting the excitation (bounds the memory).
_BLOCK = 200_000


@dataclass(frozen=True)
class Subset:
    """The subset the estimator fits: per identification log, the seconds used of its
    total and the number of segments chosen (all of it when ``used`` is False)."""

    used: bool
    budget_s: float
    segment_s: float
    seconds_used: tuple[float, ...]
    seconds_total: tuple[float, ...]
    segments: tuple[int, ...]

    def text(self, names: Sequence[str]) -> str:
        """One line for the notices and the CLI."""
        per = ", ".join(f"{n} {u:.0f} of {t:.0f} s ({k} segments)" for n, u, t, k in zip(
            names, self.seconds_used, self.seconds_total, self.segments, strict=True))
        return (f"long logs: the estimator fits {sum(self.seconds_used):.0f} s of "
                f"{sum(self.seconds_total):.0f} s ({per}), segments of {self.segment_s:g} s "
                "chosen by excitation of the flow-table knots (budget "
                f"{self.budget_s:g} s); the full logs are used for validation")


def segment_excitation(prep: Prepared, rig: Rig, seg: int, s: EquationErrorSettings
                       ) -> np.ndarray:
    """Excitation features of the segments of ``seg`` samples of ``prep``: shape
    (n_segments, 1 + total knots), usable-sample counts (see the module docstring)."""
    n = (prep.n // seg) * seg
    step = max(seg, _BLOCK - _BLOCK % seg)
    rows = []
    for a in range(0, n, step):
        b = min(a + step, n)
        dp = valve_pressure_drops(prep.P1[a:b], prep.P2[a:b], prep.Ps[a:b], prep.Pt[a:b])
        feats = [prep.mask[a:b]]
        for i, v in enumerate(rig.valves):
            ok = prep.mask[a:b] & (np.abs(dp[i]) > s.dp_min_factor * rig.dPt)
            feats += [(w >= s.knot_weight_min) & ok for w in table_basis(
                prep.x[i, a:b] - v.deadband, tuple(v.opening_grid))]
        rows.append(np.array([f.reshape(-1, seg).sum(axis=1) for f in feats],
                             dtype=float).T)
    return np.vstack(rows)


def greedy(features: np.ndarray, n_pick: int) -> np.ndarray:
    """Indices (sorted) of ``n_pick`` rows of ``features`` chosen greedily by the
    diminishing-returns gain of the module docstring."""
    chosen = np.zeros(features.shape[0], dtype=bool)
    have = np.zeros(features.shape[1])
    for _ in range(min(n_pick, features.shape[0])):
        gain = np.log1p(features / (1.0 + have)).sum(axis=1)
        gain[chosen] = -np.inf
        k = int(np.argmax(gain))
        chosen[k] = True
        have += features[k]
    return np.flatnonzero(chosen)


def _join(prep: Prepared, starts: np.ndarray, seg: int, join_mask_s: float) -> Prepared:
    """The segments of ``seg`` samples from ``starts`` of ``prep`` joined in time order,
    with ``join_mask_s`` s masked on each side of every join."""
    idx = (starts[:, None] + np.arange(seg)[None, :]).ravel()
    mask = prep.mask[idx].copy()
    h = max(1, int(round(join_mask_s / prep.dt)), prep.window)
    for j in range(1, starts.size):
        if starts[j] != starts[j - 1] + seg:
            mask[max(0, j * seg - h):j * seg + h] = False
    arrays = {f.name: getattr(prep, f.name) for f in dataclasses.fields(prep)
              if isinstance(getattr(prep, f.name), np.ndarray)}
    sub = {k: (a[..., idx] if k != "mask" else mask) for k, a in arrays.items()}
    return dataclasses.replace(prep, **sub)


def select(preps: Sequence[Prepared], rig: Rig, settings: IdentifySettings
           ) -> tuple[list[Prepared], Subset]:
    """The identification data the estimator fits (see the module docstring).

    Parameters
    ----------
    preps : sequence of Prepared
        The identification logs (one sample time).
    rig : Rig
        The nominal rig (deadbands, grids, dPt).
    settings : IdentifySettings
        The subset's settings and stage 1's excitation rule.

    Returns
    -------
    list of Prepared
        The logs themselves when they fit the budget, else per log its chosen segments.
    Subset
        What was chosen.
    """
    sub = settings.subset
    budget_s, segment_s = sub.budget_s, sub.segment_s
    totals = tuple(p.n * p.dt for p in preps)
    if sum(totals) <= budget_s * (1.0 + 1e-9):  # n dt is not exact in floating point
        return list(preps), Subset(False, budget_s, segment_s, totals, totals,
                                   tuple(0 for _ in preps))
    seg = max(1, int(round(segment_s / preps[0].dt)))
    feats = [segment_excitation(p, rig, seg, settings.equation_error) for p in preps]
    owner = np.concatenate([np.full(f.shape[0], k) for k, f in enumerate(feats)])
    local = np.concatenate([np.arange(f.shape[0]) for f in feats])
    pick = greedy(np.vstack(feats), int(budget_s // segment_s))
    out, counts = [], []
    for k, p in enumerate(preps):
        mine = local[pick[owner[pick] == k]]
        counts.append(int(mine.size))
        if mine.size:
            out.append(_join(p, mine * seg, seg, sub.join_mask_s))
    return out, Subset(True, budget_s, segment_s,
                       tuple(c * seg * p.dt for c, p in zip(counts, preps, strict=True)),
                       totals, tuple(counts))
