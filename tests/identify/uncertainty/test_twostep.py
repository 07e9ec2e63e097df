"""The two-step covariance (docs/identification.md, "Uncertainty"): the Bartlett meat
against the direct sum, the covariance formula against a Monte Carlo of a linear two-step
estimator, stage 2's ``d theta2 / d theta1`` against re-running stage 2 with a frozen
value perturbed, and the statuses of the values stage 2 keeps from stage 1."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pvtool.identify.estimation.continuity import Problem, nnls_normal, stack
from pvtool.identify.estimation.equation_error import equation_error
from pvtool.identify.estimation.output_error import output_error
from pvtool.identify.estimation.preprocess import prepare
from pvtool.identify.estimation.pressure_model import PressureModel
from pvtool.identify.estimation.shooting import DEADBAND, KNOT_INCREMENT, Parametrisation
from pvtool.identify.parameters import ESTIMATED, FROM_STAGE1, NOMINAL, NOT_DETERMINED
from pvtool.identify.readers import read_log
from pvtool.identify.settings import IdentifySettings
from pvtool.identify.uncertainty import stage1
from pvtool.identify.uncertainty.compose import uncertainty
from pvtool.identify.uncertainty.sandwich import bartlett_meat
from pvtool.identify.uncertainty.stage1 import nominal_deadbands
from pvtool.identify.uncertainty.status import at_bounds, parameter_status, prior_status
from pvtool.identify.uncertainty.twostep import two_step
from pvtool.model.params import Rig
from pvtool.model.rigfile import load_rig
from pvtool.synth.logs import LogSpec, SynthSettings, synthesize_logs

DATA = Path(__file__).resolve().parents[3] / "data"
SETTINGS = IdentifySettings()


def test_bartlett_meat_equals_the_direct_lag_sum() -> None:
    S = np.random.default_rng(1).normal(size=(57, 4))
    for b in (0, 1, 5, 80):
        direct = sum(max(0.0, 1.0 - abs(k - m) / (b + 1.0)) * np.outer(S[k], S[m])
                     for k in range(57) for m in range(57))
        assert np.allclose(bartlett_meat(S, b), direct, rtol=1e-12, atol=1e-12)


def test_two_step_covariance_matches_monte_carlo_of_a_linear_two_step_estimator() -> None:
    """y = X2 b2 + X1 b1 + e; stage 1 estimates b1 from its own data (covariance V1),
    stage 2 is least squares in b2 with b1 held at stage 1's value. The spread of b2 over
    repeated data is stage 2's own covariance plus A V1 A^T (Murphy & Topel)."""
    rng = np.random.default_rng(2)
    n, sig = 200, 0.3
    X = rng.normal(size=(n, 4))
    X[:, 2] += 0.8 * X[:, 0]  # frozen columns correlated with the free ones
    X2, X1 = X[:, :2], X[:, 2:]
    Z = rng.normal(size=(40, 2))
    b1, b2 = np.array([1.0, -2.0]), np.array([0.5, 3.0])
    V1 = sig**2 * np.linalg.inv(Z.T @ Z)
    est = []
    for _ in range(4000):
        b1_hat = np.linalg.lstsq(Z, Z @ b1 + sig * rng.normal(size=40), rcond=None)[0]
        y = X2 @ b2 + X1 @ b1 + sig * rng.normal(size=n)
        est.append(np.linalg.lstsq(X2, y - X1 @ b1_hat, rcond=None)[0])
    cov_mc = np.cov(np.array(est).T)
    keep = np.array([True, True, False, False])
    V1_all = np.zeros((4, 4))
    V1_all[2:, 2:] = V1
    cov, dth = two_step(sig**2 * np.linalg.inv(X2.T @ X2), X.T @ X, keep, V1_all)
    assert np.allclose(dth, -np.linalg.solve(X2.T @ X2, X2.T @ X1))
    # Monte Carlo: the SD of a variance estimate from 4000 draws is about 2.2 %.
    assert np.allclose(np.diag(cov[:2, :2]), np.diag(cov_mc), rtol=0.1)
    assert np.allclose(cov[2:, 2:], V1)
    # the first parameter (coupled to the frozen ones): its spread is well beyond stage
    # 2's own variance, so the check above is not passed by that alone
    assert cov_mc[0, 0] > 2.0 * sig**2 * np.linalg.inv(X2.T @ X2)[0, 0]


@pytest.fixture(scope="module")
def tiny(rig: Rig, tmp_path_factory):
    truth = load_rig(DATA / "truth.toml")
    spec = LogSpec("ident.csv.gz", 8.0, 0.0)
    path = synthesize_logs(rig, truth, tmp_path_factory.mktemp("tiny"),
                           SynthSettings(seed=3, specs=(spec,)))[0]
    prep = prepare(read_log(path), rig, SETTINGS.preprocess)
    st = stack([prep], rig)
    return prep, st, equation_error(st, rig, SETTINGS.equation_error)


def _frozen_rule(pick, shift: float = 0.0):
    """A freezing rule of stage 2 that holds the parameter ``pick(par)`` at its stage-1
    value + ``shift`` and keeps the others free."""
    def rule(H, rss, n_res, theta, par, L):
        keep = np.ones(theta.size, dtype=bool)
        keep[pick(par)] = False
        held = theta.copy()
        held[~keep] += shift
        return keep, held
    return rule


def _stage2(prep, rig, s1, pick, shift: float):
    """Stage 2 with the parameter ``pick(par)`` frozen at its stage-1 value + ``shift``,
    converged tightly; the free parameters, the two-step ``d theta2 / d theta1`` of the
    frozen one (as the uncertainty forms it: at the optimum, in the directions of every
    parameter, the free ones at a bound held) and the condensed Gauss-Newton matrix of
    the free parameters."""
    tight = dataclasses.replace(SETTINGS.output_error, tol=1e-12, max_iter=25)
    model = PressureModel(rig, prep.dt, tight)
    opt = output_error([prep], rig, s1, model, tight, freeze_rule=_frozen_rule(pick, shift))
    nom = nominal_deadbands(s1, opt.layout)
    M = np.hstack([opt.full.M, nom])
    keep = np.concatenate([opt.keep, np.zeros(nom.shape[1], dtype=bool)])
    H = opt.information(M).H
    zero = np.zeros_like(H)  # the sensitivity does not depend on the covariances
    _, dth = two_step(zero[np.ix_(keep, keep)], H, keep, zero, at_bounds(opt.par, opt.theta))
    return opt.theta, dth[:, 0], H[np.ix_(keep, keep)]


def test_sensitivity_to_a_frozen_value_matches_rerunning_stage_2(tiny, rig):
    """``-H22^-1 H21`` (Gauss-Newton, condensed) against the central difference of the
    re-solved free parameters with one frozen value (a deadband, else the first knot
    increment) moved by +-h, compared in the norm of the information ``H22`` (its
    eigenvalues span about eight decades, so the plain norm would be the weakest
    direction's alone); 10 % is asked for Gauss-Newton's neglect of the residuals'
    curvature. The free parameters at a bound of stage 2's fit stay there when the frozen
    value moves, and ``two_step`` holds them (its ``active``): on the 12-knot grid of
    data/rig.toml the difference is 1.8, 1.9, 2.2 and 3.0 % at +-0.5, 1, 2 and 4 mV, and
    was 9.5, 9.7, 10.2 and 11.1 % with them free."""
    prep, _, s1 = tiny

    def pick(par):
        db = np.flatnonzero(par.kind == DEADBAND)
        return int(db[0]) if db.size else int(np.flatnonzero(par.kind == KNOT_INCREMENT)[0])

    h = 2e-3
    th_p, dth, H22 = _stage2(prep, rig, s1, pick, +h)
    th_m, _, _ = _stage2(prep, rig, s1, pick, -h)
    fd = (th_p - th_m) / (2 * h)
    R = np.linalg.cholesky(H22).T

    def norm(v):
        return float(np.linalg.norm(R @ v))

    assert norm(dth) > 0.0
    assert norm(fd - dth) <= 0.1 * norm(dth), (norm(fd - dth), norm(dth))


def test_stage1_jacobian_reproduces_stage_1s_normal_equations(tiny, rig) -> None:
    """The stage-1 covariance's design (its columns in beta and the knot increments) is
    stage 1's own: ``J^T J`` is the normal matrix that stage 1 assembles blockwise, and
    the deadband columns exist for the identified deadbands only."""
    _, st, s1 = tiny
    prob = Problem(st, rig, s1.weights, SETTINGS.equation_error)
    r, J, blocks, sol, _ = stage1._jacobian(prob, s1, SETTINGS.uncertainty.db_step)
    nm = prob.assemble(s1.params.deadbands, s1.free)
    n = nm.G.shape[0]
    assert np.allclose(J[:, :n].T @ J[:, :n], nm.G, rtol=1e-9, atol=1e-12 * np.abs(nm.G).max())
    assert J.shape[1] == n + sum(s1.deadband_identified[i] for i, _, _ in blocks)
    assert np.isclose(r @ r, nm.bb - 2 * nm.h @ sol + sol @ nm.G @ sol, rtol=1e-8)


def test_stage1_response_to_a_nominal_deadband_matches_resolving_stage_1(tiny, rig) -> None:
    """``d theta1 / d db`` of a deadband stage 1 left nominal (its normal equations
    differentiated, curvature term included) against the central difference of stage 1
    re-solved with that deadband moved by +-0.5 mV (its own assembly and NNLS), in the
    norm of stage 1's information (the plain norm: see the module). Every deadband is
    taken as nominal here, so that the re-solve holds the same parameters fixed. 2 % is
    asked: the samples near a valve's opening, which enter its regressors, change with the
    deadband by whole samples; measured 0.01-0.7 % at +-2 mV before the air column,
    without the curvature term 1-13 %. The air column (alpha0) weighs the samples at low
    pressure heavily, and one of them crossing v3's opening between 0.5 and 1 mV moves
    the re-solve by a jump: at +-1, 2, 4, 8 mV the difference is 27, 14, 7, 4 % (v3), at
    +-0.5 mV 0.02 %; the derivative is checked between crossings."""
    _, st, s1 = tiny
    s1n = dataclasses.replace(s1, deadband_identified=(False,) * 5)
    prob = Problem(st, rig, s1n.weights, SETTINGS.equation_error)
    r, J, blocks, sol, rhs = stage1._jacobian(prob, s1n, SETTINGS.uncertainty.db_step)
    assert rhs.shape == (J.shape[1], len(blocks)) and J.shape[1] == sol.size
    S = stage1.bounded_response(J.T @ J, sol, rhs)  # as stage1_covariance, before its map
    R = np.linalg.cholesky(J.T @ J).T
    h = 5e-4
    for col, (i, _, _) in enumerate(blocks):
        moved = []
        for d in (+h, -h):
            dbs = list(s1n.params.deadbands)
            dbs[i] += d
            nm = prob.assemble(dbs, s1n.free)
            moved.append(nnls_normal(nm.G, nm.h, nm.bb)[0])
        fd = (moved[0] - moved[1]) / (2 * h)
        err, size = np.linalg.norm(R @ (fd - S[:, col])), np.linalg.norm(R @ S[:, col])
        assert size > 0.0 and err <= 0.02 * size, (i, err, size)


def _kept_case(H: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
    """p = [beta, db1, db2, k1, k2, k3]; parameters: beta (free), db1 (frozen), the
    increments of k1 (free), k2 and k3 (frozen; knot j is the sum of the increments up
    to j), then db2 as a nominal deadband. Statuses of the final (free) parameters with
    information ``H``, the columns of all and which are free."""
    M = np.zeros((6, 6))
    M[0, 0] = M[1, 1] = M[2, 5] = 1.0
    for c, first in ((2, 3), (3, 4), (4, 5)):
        M[first:, c] = 1e-8  # K_SCALE-like units
    keep = np.array([True, False, True, False, False, False])
    par = Parametrisation(p0=np.zeros(6), M=M[:, keep], lb=np.zeros(2), ub=np.full(2, 2.0),
                          theta0=np.ones(2), kind=np.zeros(2, int), valve=np.zeros(2, int))
    return parameter_status(par, np.ones(2), H), M, keep


def test_prior_status_marks_values_kept_from_stage_1_where_they_have_a_variance():
    status, M, keep = _kept_case(np.eye(2))
    assert status == [ESTIMATED] + [NOT_DETERMINED] * 2 + [ESTIMATED] + [NOT_DETERMINED] * 2
    var = np.array([1.0, 1e-4, 1.0, 4e-2, 0.0, 1.0 / 12.0])  # k3's increment: no variance
    assert prior_status(status, M, keep, var, 1) == [
        ESTIMATED, FROM_STAGE1, NOMINAL, ESTIMATED, FROM_STAGE1, NOT_DETERMINED]
    # nan, zero (a nominal-deadband prior of 0) or negative: no variance, not determined
    var_none = np.array([1.0, np.nan, 1.0, -1e-30, 0.0, 0.0])
    assert prior_status(status, M, keep, var_none, 1) == status
    # a free parameter in the null space of the information stays not determined, even
    # though the covariance has a (pseudo-inverse) variance for it
    singular, M, keep = _kept_case(np.ones((2, 2)))
    assert singular[0] == singular[3] == NOT_DETERMINED
    assert prior_status(singular, M, keep, var, 1)[0::3] == [NOT_DETERMINED] * 2


def test_discrepancy_scale_is_the_mean_squared_standardised_difference() -> None:
    th1 = np.array([1.0, 2.0, 3.0, 4.0])
    var = np.array([0.25, 1.0, 0.0, np.nan])  # the last two have no variance: left out
    th2 = th1 + np.array([1.0, 0.0, 5.0, 5.0])  # 2 SE and 0 SE apart
    t_over_z = 4.302653 / 1.959964  # 97.5 % quantiles: Student's t, 2 dof; normal
    assert stage1.discrepancy_scale(th1, th2, var) == pytest.approx(
        t_over_z**2 * (4.0 + 0.0) / 2, rel=1e-6)
    assert stage1.discrepancy_scale(th1, th1 + 0.1 * np.sqrt([0.25, 1.0, 1.0, 1.0]),
                                     var) == 1.0  # never narrower than stage 1's own
    assert stage1.discrepancy_scale(th1, th2, np.zeros(4)) == 1.0


@pytest.mark.parametrize("understated", [1.0, 3.0])
def test_discrepancy_scale_gives_the_kept_values_their_coverage(understated) -> None:
    """A linear toy of the two stages, apart from the pipeline: stage 1 errs by
    ``understated`` times its reported SE on every parameter, stage 2 re-estimates 8 of
    12 (error 0.1 SE) and keeps stage 1's value of the other 4. Stage 1's own interval
    covers about 95 % / 50 % of those; scaled by the discrepancy it must cover 95 %
    where stage 1 understates (the Monte Carlo's SD is about 0.3 %), and not less where
    it is right (more: the factor is never below 1)."""
    rng = np.random.default_rng(7)
    sd1 = rng.uniform(0.5, 2.0, size=12)
    keep = np.arange(12) < 8
    plain, scaled = [], []
    for _ in range(4000):
        th1 = sd1 * understated * rng.normal(size=12)  # truth 0
        th2 = 0.1 * sd1[keep] * rng.normal(size=8)
        c2 = stage1.discrepancy_scale(th1[keep], th2, sd1[keep] ** 2)
        z = np.abs(th1[~keep]) / sd1[~keep]
        plain.append(z <= 1.959964)
        scaled.append(z <= 1.959964 * np.sqrt(c2))
    plain_cov, scaled_cov = float(np.mean(plain)), float(np.mean(scaled))
    if understated == 1.0:
        assert 0.93 <= plain_cov <= 0.97
        assert 0.95 <= scaled_cov <= 0.995, (plain_cov, scaled_cov)
    else:
        assert plain_cov < 0.6
        assert 0.935 <= scaled_cov <= 0.965, (plain_cov, scaled_cov)


def test_stage2_scales_the_whole_two_step_term_by_the_discrepancy(tiny, rig):
    """With one value frozen, the covariance of p minus stage 2's own (frozen values
    exact) and minus the grid term (which does not come from stage 1) is the two-step
    term; with the factor of :func:`stage1.discrepancy_scale` it is exactly that factor
    times the term without it (the nominal-deadband prior set to 0, which the factor does
    not touch)."""
    prep, st, s1 = tiny
    model = PressureModel(rig, prep.dt, SETTINGS.output_error)
    opt = output_error([prep], rig, s1, model, SETTINGS.output_error, freeze_rule=_frozen_rule(
        lambda par: int(np.flatnonzero(par.kind == KNOT_INCREMENT)[-1])))
    no_prior = dataclasses.replace(SETTINGS.uncertainty, nominal_deadband_sd=0.0)
    scaled = dataclasses.replace(SETTINGS, uncertainty=no_prior)
    plain = dataclasses.replace(SETTINGS, uncertainty=dataclasses.replace(
        no_prior, scale_stage1=False))
    u, u_one = (uncertainty(s1, opt, st, rig, s) for s in (scaled, plain))
    assert u.stage1_scale > 1.0 and u_one.stage1_scale == 1.0
    assert np.array_equal(u.grid_var, u_one.grid_var)
    term = u.cov_p - np.diag(u.grid_var) - u.cov_p_stage2
    term_one = u_one.cov_p - np.diag(u_one.grid_var) - u_one.cov_p_stage2
    assert np.abs(term_one).max() > 0.0
    # the term is a difference of two covariances of p: its precision is that of their
    # entries (up to 8e7 times the term's own on the deadbands held at a bound)
    np.testing.assert_allclose(term, u.stage1_scale * term_one, rtol=1e-9,
                               atol=1e-12 * np.abs(u.cov_p).max())
    assert FROM_STAGE1 in u.status.entries()
