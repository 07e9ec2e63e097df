"""Validation of an identified model on a held-out rig log.

* Free-run simulation of P1 and P2
  (:class:`~pvtool.identify.estimation.pressure_model.PressureModel`) with the measured
  motion and commands as inputs. The model has no cavitation and the rig has, so the log
  is cut at every sample where a chamber pressure nears the vapour pressure (the
  preprocessing mask, ``cavitation_limit``): each cavitation-free stretch of at least
  ``min_stretch_s`` s (:class:`~pvtool.identify.settings.ValidationSettings`) is simulated freely
  over its whole length, from the measured pressures of its first sample (valve states
  from the commands since the start of the log). The horizon is the stretch length; the
  summary gives the longest, the count and the time excluded.
* NRMSE fit % per pressure, ``100 (1 - ||y - yhat|| / ||y - mean y||)``, over all the
  simulated samples.
* Equation-error fit: the chamber pressure rates predicted by the model from the
  measured pressures, motion and openings against the Savitzky-Golay rates.
* Normalised autocorrelation of the free-run residuals (pooled over the stretches), and
  their cross-correlation with the input that drives both chamber equations, the
  cylinder velocity ``xLd`` (Eq. (3)), at negative and positive lags, with the 95 % band
  ``+-1.96/sqrt(N)`` of independent signals: a model that has caught the input's effect
  leaves residuals uncorrelated with the past input (positive lags).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvtool.errors import InputError
from pvtool.identify.estimation.preprocess import Prepared
from pvtool.identify.estimation.pressure_model import PressureModel, model_inputs
from pvtool.identify.estimation.shooting import stretches
from pvtool.identify.evaluation.nrmse import nrmse_fit
from pvtool.identify.parameters import Z95, ParameterSet
from pvtool.identify.results.summary import ValidationSummary
from pvtool.identify.settings import IdentifySettings
from pvtool.jsondoc import finite_or_none
from pvtool.model.chambers import chamber_flows, pressure_rates
from pvtool.model.fluid import chamber_moduli
from pvtool.model.params import Rig
from pvtool.model.valves import programmable_valve_flows


@dataclass(frozen=True)
class Validation:
    """Validation figures and series (SI units; NaN outside the simulated stretches)."""

    fit_P1: float
    fit_P2: float
    eq_fit_P1: float
    eq_fit_P2: float
    horizon_s: float
    n_stretches: int
    simulated_s: float
    excluded_s: float
    t: np.ndarray
    P1_meas: np.ndarray
    P1_sim: np.ndarray
    P2_meas: np.ndarray
    P2_sim: np.ndarray
    lags_s: np.ndarray
    acf_P1: np.ndarray
    acf_P2: np.ndarray
    ccf_lags_s: np.ndarray
    ccf_P1: np.ndarray
    ccf_P2: np.ndarray
    ccf_band: float

    def summary(self, file: str, max_points: int) -> ValidationSummary:
        """The ``validation`` entry of summary.json (series downsampled to at most
        ``max_points``, NaN -> None)."""
        step = max(1, -(-self.t.size // max_points))

        def series(a: np.ndarray) -> tuple[float | None, ...]:
            return tuple(finite_or_none(float(v)) for v in a[::step])

        return ValidationSummary(
            file=file,
            horizon_s=self.horizon_s,
            initial_state=(
                "free run over each cavitation-free stretch of the log (the model has no "
                f"cavitation; {self.n_stretches} stretches, {self.simulated_s:.3g} s "
                f"simulated, {self.excluded_s:.3g} s excluded), each from the measured "
                "P1, P2 at its first sample, valve states from the commands since the "
                "start of the log"),
            n_stretches=self.n_stretches,
            simulated_s=self.simulated_s,
            excluded_s=self.excluded_s,
            fit_P1=finite_or_none(self.fit_P1),
            fit_P2=finite_or_none(self.fit_P2),
            t=series(self.t),
            P1_meas=series(self.P1_meas),
            P1_sim=series(self.P1_sim),
            P2_meas=series(self.P2_meas),
            P2_sim=series(self.P2_sim),
        )


def equation_error_rates(prep: Prepared, rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """Pressure rates (Pa/s) the model predicts from the measured signals, filtered like
    the measured rates (Savitzky-Golay smoothing of the flows)."""
    Qv = programmable_valve_flows(prep.P1, prep.P2, prep.Ps, prep.Pt, list(prep.x),
                                  rig.valves, rig.dPt)
    Q1, Q2 = chamber_flows(Qv)
    Q1, Q2 = prep.sg.smooth(np.asarray(Q1)), prep.sg.smooth(np.asarray(Q2))
    betas = chamber_moduli(prep.P1, prep.P2, rig.fluid)
    return pressure_rates(Q1, Q2, prep.V1, prep.V2, rig.cylinder, betas, prep.xLd)


def _acf(res: list[np.ndarray], n_lags: int) -> np.ndarray:
    num = np.zeros(n_lags)
    for r in res:
        r = r - r.mean()
        n = r.size
        f = np.fft.rfft(r, 2 * n)
        c = np.fft.irfft(f * np.conj(f))[:n_lags] if n >= n_lags else np.zeros(n_lags)
        num += c
    return num / num[0] if num[0] > 0 else num


def _ccf(res: list[np.ndarray], inp: list[np.ndarray], n_lags: int) -> np.ndarray:
    """Normalised cross-correlation ``sum_t r[t + k] u[t] / sqrt(sum r^2 sum u^2)`` of
    residual and input, pooled over the stretches, at lags k = -(n_lags-1)..n_lags-1."""
    num = np.zeros(2 * n_lags - 1)
    rr = uu = 0.0
    for r, u in zip(res, inp, strict=True):
        r, u = r - r.mean(), u - u.mean()
        n = r.size
        if n < n_lags:
            continue
        c = np.fft.irfft(np.fft.rfft(r, 2 * n) * np.conj(np.fft.rfft(u, 2 * n)))
        num += np.concatenate([c[-(n_lags - 1):], c[:n_lags]])
        rr += float(r @ r)
        uu += float(u @ u)
    return num / np.sqrt(rr * uu) if rr > 0 and uu > 0 else num


def validate(prep: Prepared, rig: Rig, model: PressureModel, settings: IdentifySettings
             ) -> Validation:
    """Free-run validation of the model ``rig`` on the log ``prep`` (module docstring),
    with the pressure model ``model`` where the sample times agree (else one of its
    own)."""
    if abs(prep.dt - model.dt) > 1e-9 * model.dt:
        model = PressureModel(rig, prep.dt, settings.output_error)
    p = model.layout.vector(ParameterSet.of_rig(rig))
    vs = settings.validation
    n = prep.n
    sim = np.full((2, n), np.nan)
    meas = np.vstack([prep.P1, prep.P2])
    min_len = max(2, int(round(vs.min_stretch_s / prep.dt)))
    runs = stretches(prep.mask, min_len)
    for a, b in runs:
        # inputs stretch by stretch: memory of one stretch, not of the log
        sim[:, a:b] = model.run(meas[:, a], model_inputs(prep, a, b), p)
    ok = np.isfinite(sim[0])
    if not ok.any():
        raise InputError(f"{prep.path}: no cavitation-free stretch of at least "
                         f"{vs.min_stretch_s:g} s to validate on")
    fit1 = nrmse_fit(meas[0, ok], sim[0, ok])
    fit2 = nrmse_fit(meas[1, ok], sim[1, ok])
    d1, d2 = equation_error_rates(prep, rig)
    m = prep.mask
    eq1 = nrmse_fit(prep.dP1[m], d1[m])
    eq2 = nrmse_fit(prep.dP2[m], d2[m])
    N = vs.n_lags
    step = max(1, int(round(vs.max_lag_s / prep.dt / (N - 1))))
    n_lags = (N - 1) * step + 1
    acfs = [_acf([meas[i, a:b] - sim[i, a:b] for a, b in runs], n_lags)[::step]
            for i in range(2)]
    ccfs = [_ccf([meas[i, a:b] - sim[i, a:b] for a, b in runs],
                 [prep.xLd[a:b] for a, b in runs], n_lags)[::step] for i in range(2)]
    lengths = [(b - a) * prep.dt for a, b in runs]
    t = prep.t
    return Validation(
        fit_P1=fit1, fit_P2=fit2, eq_fit_P1=eq1, eq_fit_P2=eq2,
        horizon_s=float(max(lengths)), n_stretches=len(runs),
        simulated_s=float(sum(lengths)), excluded_s=float((n - ok.sum()) * prep.dt),
        t=t, P1_meas=np.where(ok, meas[0], np.nan), P1_sim=sim[0],
        P2_meas=np.where(ok, meas[1], np.nan), P2_sim=sim[1],
        lags_s=np.arange(N) * step * prep.dt, acf_P1=acfs[0], acf_P2=acfs[1],
        ccf_lags_s=np.arange(-(N - 1), N) * step * prep.dt, ccf_P1=ccfs[0],
        ccf_P2=ccfs[1], ccf_band=float(Z95 / np.sqrt(ok.sum())))
