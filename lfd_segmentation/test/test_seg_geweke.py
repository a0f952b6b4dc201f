"""Checks that the whole sampler targets the BP-AR-HMM posterior, each of which fails when a move is
wrong: a joint Geweke (2004) test with the likelihood on, the hyperparameter updates against their
exact conditionals, the thesis' pinned settings, and the preprocessing."""
import math

import numpy as np
import pytest

from lfd_data import DataError
from lfd_segmentation import SegmentationConfig
from lfd_segmentation.preprocess import SequenceData, fit_preprocessing
from lfd_segmentation.sampler import Chain, make_prior

# -- joint Geweke test: marginal-conditional vs successive-conditional simulator ---------------------
# Geweke (2004, JASA 99:799) "Getting it right": draws of (parameters, data) from the prior and the
# likelihood (marginal-conditional) must agree in distribution with the chain that alternates one MCMC
# sweep given the data with a fresh draw of the data given the parameters (successive-conditional).
N_OBJ, T_GW, Y0 = 3, 8, 0.5
GW_CFG = SegmentationConfig(ibp_mass=1.5, transition_gamma=1.0, sticky_kappa=3.0, resample_hyperparameters=False,
                            k_precision=10.0, sigma_scale=1.0, resample_sigma_scale=True, sigma_scale_prior=(10.0, 10.0),
                            resample_k_precision=True, k_precision_prior=(20.0, 2.0),
                            resample_nu=True, nu_excess_prior=(20.0, 4.0))


def _seqdata(y):
    return SequenceData(np.ascontiguousarray(np.column_stack([y[:-1], y[1:]])), np.array([0], np.int64),
                        [np.arange(len(y))], 1)


def _simulate(rng, z, A, Sig):
    y = [Y0]
    for t in range(len(z)):
        y.append(A[z[t]] * y[-1] + math.sqrt(Sig[z[t]]) * rng.standard_normal())
    return np.array(y)


def _stats(F, z, A, Sig, s, c, e):
    k0 = z[0][0]
    return [F.sum(1).mean(), int(np.sum(F.sum(0) > 0)), sum(int(np.sum(np.diff(zz) != 0)) for zz in z), A[k0],
            math.log(Sig[k0]), math.log(s), math.log(c), math.log(e)]


def _marginal_conditional(cfg, n, rng):
    """Exact draws from the prior: IBP(alpha) with no empty row, the prior's scales from their Gamma
    hyperpriors, nu = d + 1 + e with e from its discretised hyperprior (S0 = e s: the prior mean of Sigma is s),
    MNIW(M, K^-1, nu, S0) modes (d = 1), eta ~ Gamma(gamma + kappa [j = k]), uniform initial mode, sticky
    transitions."""
    p = make_prior(1, 1, cfg.replace(sigma_scale=1.0, k_precision=1.0))
    M = p.M[0, 0]
    grid = Chain.NU_EXCESS_GRID
    a_e, b_e = cfg.nu_excess_prior
    w = np.exp(a_e * np.log(grid) - b_e * grid - np.max(a_e * np.log(grid) - b_e * grid))   # density x cell width
    out = []
    while len(out) < n:
        s = rng.gamma(cfg.sigma_scale_prior[0], 1.0 / cfg.sigma_scale_prior[1])
        K = rng.gamma(cfg.k_precision_prior[0], 1.0 / cfg.k_precision_prior[1])
        e = float(rng.choice(grid, p=w / w.sum()))
        nu = 2.0 + e
        S0 = s * e
        m, rows = [], []
        for i in range(1, N_OBJ + 1):
            r = [k for k in range(len(m)) if rng.random() < m[k] / i]
            for k in r:
                m[k] += 1
            new = rng.poisson(cfg.ibp_mass / i)
            r += list(range(len(m), len(m) + new))
            m += [1] * new
            rows.append(r)
        if min(len(r) for r in rows) == 0:
            continue
        F = np.zeros((N_OBJ, len(m)), int)
        for i, r in enumerate(rows):
            F[i, r] = 1
        Sig = S0 / rng.chisquare(nu, size=len(m))                 # IW(nu, S0) in one dimension
        A = M + np.sqrt(Sig / K) * rng.standard_normal(len(m))     # MN(M, Sigma, K^-1)
        z = []
        for r in rows:
            f = np.array(r)
            nf = len(f)
            eta = rng.gamma(cfg.transition_gamma + cfg.sticky_kappa * np.eye(nf))
            C = np.cumsum(eta / eta.sum(1, keepdims=True), axis=1)
            a = int(rng.integers(nf))
            zz = [a]
            for _ in range(1, T_GW):
                a = min(int(np.searchsorted(C[a], rng.random())), nf - 1)
                zz.append(a)
            z.append(f[np.array(zz)])
        out.append(_stats(F, z, A, Sig, s, K, e))
    return np.array(out)


def _successive_conditional(cfg, n, seed, burn=150):
    rng = np.random.default_rng(seed + 100)
    data = [_seqdata(np.r_[Y0, rng.standard_normal(T_GW)]) for _ in range(N_OBJ)]
    ch = Chain(data, 1, cfg, seed=seed)
    out = []
    for it in range(burn + n):
        ch.sweep()
        for i in range(N_OBJ):
            ch.seqs[i].Zxy = _seqdata(_simulate(rng, ch.z[i], ch.A[:, 0, 0], ch.Sigma[:, 0, 0])).Zxy
        ch.Zxy = np.ascontiguousarray(np.vstack([s.Zxy for s in ch.seqs]))
        ch._compute_ll(np.flatnonzero(ch.alive))
        ch._seq_ll = None
        if it >= burn:
            out.append(_stats(ch.F, ch.z, ch.A[:, 0, 0], ch.Sigma[:, 0, 0], ch.s_scale, ch.c_prec, ch.prior.nu - 2.0))
    return np.array(out), ch


def test_joint_geweke_with_the_likelihood_on():
    """Every move of a default sweep (shared-feature MH, data-driven birth/death, split-merge, blocked z,
    eta, theta, the prior's scales s and c and its degrees of freedom nu), with the likelihood on, on 3
    sequences x 8 steps of 1-D data. Statistics: features per object, K+, number of mode switches, A and log
    Sigma of the first step's mode, log s, log c, log(nu - d - 1); batch-means z-scores.
    (Measured: the first round's window-only birth scoring gives z ~ 9 on the feature counts; a nu update
    that leaves out the K+ factor of the IW normaliser, z ~ -21 on log e.)"""
    cfg = GW_CFG.replace(split_merge=True)
    mc = _marginal_conditional(cfg, 4000, np.random.default_rng(0))
    sc, ch = _successive_conditional(cfg, 1500, seed=3)
    assert ch.accept["split"][0] > 20 and ch.accept["merge"][0] > 20 and ch.accept["birth"][0] > 100
    nb = 20
    bm = sc[:len(sc) // nb * nb].reshape(nb, -1, sc.shape[1]).mean(1)
    se = np.sqrt(bm.var(0, ddof=1) / nb + mc.var(0) / len(mc))
    zscores = (sc.mean(0) - mc.mean(0)) / se
    names = ["features/object", "K+", "switches", "A", "log Sigma", "log s", "log c", "log e"]
    assert np.all(np.abs(zscores) < 4.0), dict(zip(names, zscores.round(2)))


# -- hyperparameter updates against their exact conditionals -------------------------------------------

def _small_chain(cfg, seed=0):
    rng = np.random.default_rng(seed)
    data = [_seqdata(np.r_[Y0, rng.standard_normal(20)]) for _ in range(N_OBJ)]
    return Chain(data, 1, cfg, seed=seed)


def test_ibp_mass_update_is_its_gamma_conditional_with_the_harmonic_number():
    """alpha | F ~ Gamma(a + K+, b + H_N) (Fox et al. 2014 Sec. 4.3; the toolbox's ``harmonic``); an update
    that uses N or 1 in place of H_N = 1 + 1/2 + 1/3 moves the mean by > 20 standard errors here."""
    ch = _small_chain(SegmentationConfig())
    ch.F[:] = 0
    ch.F[0, [0, 1, 2]] = 1
    ch.F[1, [1, 3]] = 1
    ch.F[2, [2, 4]] = 1
    a, b = 0.1, 1.0                                    # toolbox a_gamma, b_gamma (its name for the IBP mass)
    assert ch.cfg.ibp_mass_prior == (a, b)
    draws = []
    for _ in range(3000):
        ch._sample_hyper()
        draws.append(ch.alpha)
    H = 1 + 1 / 2 + 1 / 3
    shape, rate = a + 5, b + H
    assert np.mean(draws) == pytest.approx(shape / rate, abs=4 * math.sqrt(shape) / rate / math.sqrt(3000))
    assert np.var(draws) == pytest.approx(shape / rate ** 2, rel=0.1)


def test_gamma_and_kappa_random_walk_targets_their_exact_conditional():
    """gamma, kappa | eta (active blocks) by random-walk MH in log space: the chain's means must match
    the posterior computed on a grid; dropping the walk's Jacobian (g' k' / g k) shifts them by several
    standard errors (weak hyperpriors here so that the Jacobian matters)."""
    cfg = SegmentationConfig(transition_gamma_prior=(2.0, 1.0), sticky_kappa_prior=(2.0, 0.2))
    ch = _small_chain(cfg, seed=1)
    rng = np.random.default_rng(5)
    K = 3
    ch.F[:] = 0
    ch.F[:, :K] = 1
    ch.eta[:, :K, :K] = rng.gamma(0.8 + 4.0 * np.eye(K), size=(N_OBJ, K, K))
    blocks = ch.eta[:, :K, :K]
    off = ~np.eye(K, dtype=bool)
    lo, ld = np.log(blocks[:, off]), np.log(blocks[:, ~off])
    g = np.linspace(0.01, 4.0, 500)[:, None]
    k = np.linspace(0.01, 40.0, 500)[None, :]
    from scipy.special import gammaln
    logp = ((g - 1) * lo.sum() - lo.size * gammaln(g) + (g + k - 1) * ld.sum() - ld.size * gammaln(g + k)
            + (2.0 - 1) * np.log(g) - 1.0 * g + (2.0 - 1) * np.log(k) - 0.2 * k)
    w = np.exp(logp - logp.max())
    w /= w.sum()
    Eg, Ek = float((w * g).sum()), float((w * k).sum())
    sd_g, sd_k = math.sqrt(float((w * g ** 2).sum()) - Eg ** 2), math.sqrt(float((w * k ** 2).sum()) - Ek ** 2)
    gs, ks = [], []
    for _ in range(2500):
        ch._sample_hyper()
        gs.append(ch.gamma)
        ks.append(ch.kappa)
    gs, ks = np.array(gs[100:]), np.array(ks[100:])
    # batch means for the standard error of the (autocorrelated) chain means
    se = [x[:2400].reshape(20, -1).mean(1).std(ddof=1) / math.sqrt(20) for x in (gs, ks)]
    assert gs.mean() == pytest.approx(Eg, abs=4 * se[0] + 0.01 * sd_g)
    assert ks.mean() == pytest.approx(Ek, abs=4 * se[1] + 0.01 * sd_k)
    assert gs.std() == pytest.approx(sd_g, rel=0.15) and ks.std() == pytest.approx(sd_k, rel=0.15)


def test_nu_update_is_its_exact_conditional_on_the_grid():
    """nu = d + 1 + e | Sigma_{1:K} (d = 3, six modes): the chain's draws against the conditional computed
    with scipy's inverse-Wishart density on the hyperprior's grid, S0 = e s diag(cov(diff))."""
    from scipy.stats import invwishart
    rng = np.random.default_rng(0)
    d = 3
    data = [SequenceData(np.ascontiguousarray(np.column_stack([y[:-1], y[1:]])), np.array([0], np.int64),
                         [np.arange(len(y))], 1) for y in (np.cumsum(rng.standard_normal((40, d)), 0) for _ in range(3))]
    ch = Chain(data, d, SegmentationConfig(resample_nu=True, nu_excess_prior=(2.0, 0.5)), seed=1,
               S0_diag=np.array([1.0, 0.5, 2.0]))
    rows = np.flatnonzero(ch.alive & ~ch.frozen)
    assert len(rows) >= 4
    e = Chain.NU_EXCESS_GRID
    lp = np.array([sum(invwishart.logpdf(ch.Sigma[k], df=d + 1 + x, scale=x * ch.s_scale * ch.mean_unit) for k in rows)
                   for x in e]) + (2.0 * np.log(e) - 0.5 * e)
    w = np.exp(lp - lp.max())
    w /= w.sum()
    mean, sd = float(w @ e), math.sqrt(float(w @ e ** 2) - float(w @ e) ** 2)
    draws = []
    for _ in range(2000):
        ch._sample_nu(rows)
        draws.append(ch.prior.nu - d - 1)
    np.testing.assert_allclose(ch.prior.S0, draws[-1] * ch.s_scale * ch.mean_unit)   # the prior mean of Sigma kept
    assert np.mean(draws) == pytest.approx(mean, abs=4 * sd / math.sqrt(2000))
    assert np.std(draws) == pytest.approx(sd, rel=0.1)


# -- the thesis' settings, pinned against their sources ---------------------------------------------------

def test_defaults_are_the_thesis_and_toolbox_settings():
    """Literal values from the sources, not SegmentationConfig() against itself:
    thesis Ch. 4.5 (p. 754 of the text): "the sampler 10 times for 1000 iterations each ... the
    segmentation from the 10 runs with the highest log likelihood"; toolbox test_Scott_Niekum.m:
    ``meanSigma = 2.0*cov(diff(.))`` (diagonal), ``a_alpha = 1; b_alpha = 1; a_kappa = 100; b_kappa = 1;
    a_gamma = 0.1; b_gamma = 1``, ``Ninit = 2``, r = 1, ``nu = d+2;  %If oversegmenting, try d+6``,
    ``K = inv(diag(1*ones(1,m)))``; getModel.m: ``nu_delta = (nu-d-1)*meanSigma``. The three documented
    departures (config module docstring, issue 11): M = I, nu = d + 6, K = c I with c resampled from
    the toolbox's K = I."""
    c = SegmentationConfig()
    assert (c.chains, c.iterations) == (10, 1000)
    assert c.ar_order == 1 and c.affine is False and c.initial_blocks == 2
    assert c.transition_gamma_prior == (1.0, 1.0)          # toolbox a_alpha, b_alpha (Dirichlet concentration)
    assert c.sticky_kappa_prior == (100.0, 1.0)            # a_kappa, b_kappa
    assert c.ibp_mass_prior == (0.1, 1.0)                  # a_gamma, b_gamma (the IBP mass)
    assert c.resample_hyperparameters is True and c.split_merge is True
    assert c.sigma_scale == 2.0 and c.resample_sigma_scale is False
    assert c.prior_mean == "identity" and c.nu_offset == 6.0
    assert c.k_precision == 1.0 and c.resample_k_precision is True and c.k_precision_prior == (1.0, 1.0)
    assert c.resample_nu is False
    d = 8
    p = make_prior(d, d, c, np.full(d, 1.0))
    np.testing.assert_array_equal(p.M, np.eye(8))
    np.testing.assert_array_equal(p.K, np.eye(8))
    assert p.nu == 14.0
    np.testing.assert_allclose(p.S0, (14 - 8 - 1) * 2.0 * np.eye(8))
    # the toolbox's own prior
    t = make_prior(d, d, c.replace(prior_mean="zero", nu_offset=2.0), np.full(d, 1.0))
    np.testing.assert_array_equal(t.M, np.zeros((8, 8)))
    assert t.nu == 10.0
    np.testing.assert_allclose(t.S0, (10 - 8 - 1) * 2.0 * np.eye(8))
    # nu moves the IW's confidence but keeps the prior mean of Sigma (the first round scaled it the wrong way)
    np.testing.assert_allclose(p.S0 / (p.nu - d - 1), t.S0 / (t.nu - d - 1))


# -- preprocessing ---------------------------------------------------------------------------------------

def test_fit_preprocessing_centres_scales_floors_and_drops_constant_dimensions():
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(0, 0.3, size=(200, 4)), axis=0) + [1.0, -2.0, 5.0, 0.0]
    a[:, 2] = 5.0                                  # constant: dropped
    a[:, 3] = 0.7 + 1e-5 * np.arange(200)          # tiny steps: scale floored at min_diff_std
    b = a[:50] + 0.1
    pp = fit_preprocessing([a, b], 1e-3)
    np.testing.assert_array_equal(pp.keep, [True, True, False, True])
    allc = np.vstack([a, b])
    np.testing.assert_allclose(pp.mean, allc.mean(0))
    dif = np.vstack([np.diff(a, axis=0), np.diff(b, axis=0)])   # differences within chunks only
    np.testing.assert_allclose(pp.scale[:2], dif[:, :2].std(0, ddof=1))
    assert pp.scale[3] == 1e-3
    out = np.vstack([np.diff(pp.apply(c), axis=0) for c in (a, b)])
    assert out.shape[1] == 3
    np.testing.assert_allclose(out[:, :2].std(0, ddof=1), 1.0)
    np.testing.assert_allclose(np.vstack([pp.apply(a), pp.apply(b)]).mean(0), 0.0, atol=1e-12)
    with pytest.raises(DataError, match="every dimension is constant"):
        fit_preprocessing([np.ones((10, 3))], 1e-3)
