"""Infinite Gaussian mixture model (IGMM) by Gibbs sampling (thesis Sec. 3.2.5 and 3.4.1; Rasmussen 2000).

Generative model (thesis Sec. 3.2.5)::

    G | alpha, G0 ~ DP(alpha, G0),   theta_i | G ~ G,   x_i | theta_i ~ N(theta_i^mu, theta_i^Sigma)

with the conjugate Normal-inverse-Wishart base measure ``G0 = NIW(mu0, kappa0, nu0, Psi0)``:
``Sigma ~ IW(Psi0, nu0)``, ``mu | Sigma ~ N(mu0, Sigma / kappa0)``, and a Gamma(a, b) prior on the
concentration ``alpha``. The sampler integrates the cluster parameters out (collapsed Gibbs,
Neal 2000 Algorithm 3, the conjugate case of Rasmussen's sampler): each indicator ``c_i`` is drawn
given all others from ``n_k * t(x_i | cluster k) `` for the occupied clusters and
``alpha * t(x_i | prior)`` for a new one (Student-t posterior predictives), and after every sweep
``alpha`` is redrawn given the number of clusters by Escobar and West's (1995) auxiliary-variable
step (exact, so Rasmussen's adaptive rejection sampling is not needed for it).

After a burn-in, the kept clustering is the sample with the highest joint likelihood of the class
indicators (thesis Sec. 3.4.1, "as defined by Rasmussen"): we score each sample by
``log p(c | alpha) + log p(X | c)``, the Dirichlet-process (Chinese restaurant) probability of the
indicators times the NIW marginal likelihood of the data they group. ``fit_igmm(chains=n)`` runs n
independent chains and keeps the best sample of all: on the Light-Chain subgoals a single chain
can keep one light's cluster split for thousands of sweeps although the merged labelling's joint
is hundreds of nats higher (README). Split-merge moves (Jain and Neal 2004) were tried and are not
used: correct ones sample the posterior mass, which there favours soft splits, not the best labelling.

The prior's hyperparameters are set from the data as Rasmussen does (``niw_prior_from_data``):
``mu0`` the data mean, an expected cluster covariance a fraction ``scale`` of the data's per-axis
variances, and the weakest ``nu0 = d + 2`` with a finite prior mean of ``Sigma``. Rasmussen also
puts vague priors on these hyperparameters and samples them; here they are fixed (reported with the
result). The small extra clusters the IGMM kept on Light-Chain subgoals collected with 10 episodes
per task (groups of a few tasks' samples, which share their offsets to the other lights) raise the
joint under 10 of the 12 priors tried, the (nu0, E[Sigma]) of highest marginal likelihood too: they are
the model's answer to dependent samples, and went away with independent ones (one episode per
task, experiment.py); ``options.option_sets_from_clusters`` keeps any such cluster from becoming
an option.

The sweep is compiled with numba; every cluster keeps the Cholesky factor of its predictive scale
so a point costs one triangular solve per occupied cluster.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit


@dataclass(frozen=True)
class NiwPrior:
    """Normal-inverse-Wishart base measure G0 and the Gamma(a, b) prior of the concentration."""
    mu0: np.ndarray
    kappa0: float
    nu0: float
    psi0: np.ndarray
    alpha_a: float = 1.0
    alpha_b: float = 1.0

    def __post_init__(self):
        d = np.asarray(self.mu0).size
        psi = np.asarray(self.psi0, float)
        if psi.shape != (d, d):
            raise ValueError(f"psi0 must be {d} x {d}, got {psi.shape}")
        if not self.nu0 > d - 1:
            raise ValueError(f"nu0 must exceed d - 1 = {d - 1}, got {self.nu0}")
        if not (self.kappa0 > 0 and self.alpha_a > 0 and self.alpha_b > 0):
            raise ValueError("kappa0, alpha_a and alpha_b must be positive")
        try:
            np.linalg.cholesky(psi)
        except np.linalg.LinAlgError:
            raise ValueError("psi0 must be symmetric positive definite") from None


def niw_prior_from_data(X: np.ndarray, scale: float = 1.0, alpha_a: float = 1.0, alpha_b: float = 1.0) -> NiwPrior:
    """Rasmussen-style data-dependent prior: mean ``mean(X)``, ``E[Sigma] = scale * diag(var(X))``,
    ``nu0 = d + 2``, ``kappa0 = scale`` (the prior spread of the cluster means is then the data's)."""
    X = np.asarray(X, float)
    d = X.shape[1]
    var = np.maximum(X.var(axis=0), 1e-12)
    nu0 = d + 2.0
    return NiwPrior(mu0=X.mean(axis=0), kappa0=float(scale), nu0=nu0,
                    psi0=np.diag(var * scale * (nu0 - d - 1.0)), alpha_a=alpha_a, alpha_b=alpha_b)


@dataclass
class IgmmResult:
    """The kept (highest joint likelihood) clustering and the chain's traces."""
    labels: np.ndarray              # (N,) 0..K-1, clusters ordered by decreasing size
    means: np.ndarray               # (K, d) NIW posterior means of mu
    covariances: np.ndarray         # (K, d, d) NIW posterior means of Sigma
    best_log_joint: float
    alpha: float                    # concentration of the kept sample
    num_clusters_trace: np.ndarray  # (burn_in + samples,)
    alpha_trace: np.ndarray
    log_joint_trace: np.ndarray     # (samples,)
    prior: NiwPrior = field(repr=False)
    seed: int = 0
    chain_best_log_joints: tuple = ()   # per chain: its best log joint (the result is the chain with the highest)

    @property
    def num_clusters(self) -> int:
        return int(self.means.shape[0])


# ---------------------------------------------------------------------------------------------
# compiled core

@njit(cache=True)
def _seed(seed):
    np.random.seed(seed)


@njit(cache=True)
def _chol(A, L):
    d = A.shape[0]
    for j in range(d):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            s = 1e-300
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, d):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
        for i in range(j):
            L[i, j] = 0.0


@njit(cache=True)
def _lmvgamma(a, d):
    s = 0.25 * d * (d - 1) * math.log(math.pi)
    for j in range(d):
        s += math.lgamma(a - 0.5 * j)
    return s


@njit(cache=True)
def _posterior_psi(n, sx, sxx, mu0, kappa0, psi0, mun, psin):
    """NIW posterior mean and scale from the statistics (n, sum x, sum x x^T)."""
    d = mu0.shape[0]
    kn = kappa0 + n
    for a in range(d):
        mun[a] = (kappa0 * mu0[a] + sx[a]) / kn
    for a in range(d):
        for b in range(d):
            psin[a, b] = psi0[a, b] + sxx[a, b] + kappa0 * mu0[a] * mu0[b] - kn * mun[a] * mun[b]
    return kn


@njit(cache=True)
def _update_cache(k, n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work):
    """Predictive Student-t of cluster k: location mun[k], Cholesky L[k] of its scale, log-constant."""
    d = mu0.shape[0]
    kn = _posterior_psi(n[k], sx[k], sxx[k], mu0, kappa0, psi0, mun[k], work)
    nun = nu0 + n[k]
    df = nun - d + 1.0
    f = (kn + 1.0) / (kn * df)
    for a in range(d):
        for b in range(d):
            work[a, b] *= f
    _chol(work, L[k])
    logdet = 0.0
    for a in range(d):
        logdet += 2.0 * math.log(L[k, a, a])
    nudf[k] = df
    const[k] = (math.lgamma(0.5 * (df + d)) - math.lgamma(0.5 * df) - 0.5 * d * math.log(df * math.pi)
                - 0.5 * logdet)


@njit(cache=True)
def _logt(x, k, mun, L, const, nudf, z):
    d = x.shape[0]
    q = 0.0
    for a in range(d):
        t = x[a] - mun[k, a]
        for b in range(a):
            t -= L[k, a, b] * z[b]
        z[a] = t / L[k, a, a]
        q += z[a] * z[a]
    df = nudf[k]
    return const[k] - 0.5 * (df + d) * math.log1p(q / df)


@njit(cache=True)
def _log_marginal(n, sx, sxx, mu0, kappa0, nu0, psi0, logdet_psi0, work, Lw):
    d = mu0.shape[0]
    mun = np.empty(d)
    kn = _posterior_psi(n, sx, sxx, mu0, kappa0, psi0, mun, work)
    nun = nu0 + n
    _chol(work, Lw)
    logdet = 0.0
    for a in range(d):
        logdet += 2.0 * math.log(Lw[a, a])
    return (-0.5 * n * d * math.log(math.pi) + _lmvgamma(0.5 * nun, d) - _lmvgamma(0.5 * nu0, d)
            + 0.5 * nu0 * logdet_psi0 - 0.5 * nun * logdet + 0.5 * d * (math.log(kappa0) - math.log(kn)))


@njit(cache=True)
def _sample_alpha(alpha, k, n, a, b):
    """Escobar and West (1995): alpha | k, n with a Gamma(a, b) prior (rate b)."""
    eta = np.random.beta(alpha + 1.0, n)
    rate = b - math.log(eta)
    odds = (a + k - 1.0) / (n * rate)
    shape = a + k if np.random.random() < odds / (1.0 + odds) else a + k - 1.0
    if shape <= 0.0:
        shape = a + k
    return np.random.gamma(shape, 1.0 / rate)


@njit(cache=True)
def _add_point(x, s, sign, n, sx, sxx):
    """Add (sign = 1) or remove (sign = -1) point x to / from cluster slot s's sufficient statistics."""
    n[s] += sign
    for a in range(x.shape[0]):
        sx[s, a] += sign * x[a]
        for b in range(x.shape[0]):
            sxx[s, a, b] += sign * x[a] * x[b]


@njit(cache=True)
def _assign(x, K, active, n, alpha, P, mun, L, const, nudf, z, logp):
    """Draw a point's cluster from its collapsed Gibbs conditional (Rasmussen 2000; Neal 2000, Algorithm 3:
    n_k x Student-t predictive for an occupied cluster, alpha x prior predictive for a new one).
    Returns the slot of the chosen occupied cluster, or -1 for a new one."""
    for j in range(K):
        t = active[j]
        logp[j] = math.log(n[t]) + _logt(x, t, mun, L, const, nudf, z)
    logp[K] = math.log(alpha) + _logt(x, P, mun, L, const, nudf, z)
    m = logp[0]
    for j in range(1, K + 1):
        if logp[j] > m:
            m = logp[j]
    tot = 0.0
    for j in range(K + 1):
        logp[j] = math.exp(logp[j] - m)
        tot += logp[j]
    u = np.random.random() * tot
    j = 0
    acc = logp[0]
    while acc < u and j < K:
        j += 1
        acc += logp[j]
    return -1 if j == K else active[j]


@njit(cache=True)
def _gibbs(X, labels, alpha, mu0, kappa0, nu0, psi0, a_alpha, b_alpha, n_burn, n_keep,
           fixed_alpha, sequential_init, seed, best_labels, k_trace, alpha_trace, lj_trace):
    """Collapsed Gibbs sweeps; returns (best log joint, alpha of the best sample, final alpha).

    labels: initial indicators (ignored when sequential_init, which seats the points one by one in
    a random order from their conditional given the points seated before). best_labels receives
    the kept sample (the highest log p(c | alpha) + log p(X | c) among the n_keep kept sweeps; the
    last sample when n_keep == 0)."""
    np.random.seed(seed)
    N, d = X.shape
    cap = N + 1
    n = np.zeros(cap)
    sx = np.zeros((cap, d))
    sxx = np.zeros((cap, d, d))
    mun = np.zeros((cap, d))
    L = np.zeros((cap, d, d))
    const = np.zeros(cap)
    nudf = np.zeros(cap)
    work = np.zeros((d, d))
    Lw = np.zeros((d, d))
    z = np.zeros(d)
    active = np.zeros(cap, np.int64)   # active[0:K] are the occupied slots
    where = -np.ones(cap, np.int64)    # slot -> position in active
    free = np.zeros(cap, np.int64)
    logp = np.zeros(cap)
    lab = labels.copy()
    # prior predictive (slot cap-1 is kept empty for it)
    P = cap - 1
    _update_cache(P, n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work)
    _chol(psi0, Lw)
    logdet_psi0 = 0.0
    for a in range(d):
        logdet_psi0 += 2.0 * math.log(Lw[a, a])

    K = 0
    nfree = 0
    for s in range(P - 1, -1, -1):
        free[nfree] = s
        nfree += 1

    if sequential_init:
        order = np.random.permutation(N)
        for i in range(N):
            lab[i] = -1
        for ii in range(N):
            i = order[ii]
            x = X[i]
            s = _assign(x, K, active, n, alpha, P, mun, L, const, nudf, z, logp)
            if s < 0:  # a new cluster: take a free slot
                nfree -= 1
                s = free[nfree]
                active[K] = s
                where[s] = K
                K += 1
            lab[i] = s
            _add_point(x, s, 1.0, n, sx, sxx)
            _update_cache(s, n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work)
    else:
        # map the given labels onto slots
        mp = -np.ones(N + 1, np.int64)
        for i in range(N):
            c = labels[i]
            if mp[c] < 0:
                nfree -= 1
                s = free[nfree]
                mp[c] = s
                active[K] = s
                where[s] = K
                K += 1
            lab[i] = mp[labels[i]]

    best = -np.inf
    best_alpha = alpha
    total = n_burn + n_keep
    for it in range(total):
        # exact statistics (no drift from the running up/down-dates)
        for j in range(K):
            s = active[j]
            n[s] = 0.0
            sx[s] = 0.0
            sxx[s] = 0.0
        for i in range(N):
            s = lab[i]
            n[s] += 1.0
            for a in range(d):
                sx[s, a] += X[i, a]
                for b in range(d):
                    sxx[s, a, b] += X[i, a] * X[i, b]
        for j in range(K):
            _update_cache(active[j], n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work)
        for i in range(N):
            x = X[i]
            s = lab[i]
            _add_point(x, s, -1.0, n, sx, sxx)
            if n[s] < 0.5:
                # free the slot
                j = where[s]
                last = active[K - 1]
                active[j] = last
                where[last] = j
                where[s] = -1
                K -= 1
                n[s] = 0.0
                sx[s] = 0.0
                sxx[s] = 0.0
                free[nfree] = s
                nfree += 1
            else:
                _update_cache(s, n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work)
            t = _assign(x, K, active, n, alpha, P, mun, L, const, nudf, z, logp)
            if t < 0:  # a new cluster: take a free slot
                nfree -= 1
                t = free[nfree]
                active[K] = t
                where[t] = K
                K += 1
            lab[i] = t
            _add_point(x, t, 1.0, n, sx, sxx)
            _update_cache(t, n, sx, sxx, mu0, kappa0, nu0, psi0, mun, L, const, nudf, work)
        if not fixed_alpha:
            alpha = _sample_alpha(alpha, K, N, a_alpha, b_alpha)
        k_trace[it] = K
        alpha_trace[it] = alpha
        if it >= n_burn or n_keep == 0:
            lj = K * math.log(alpha) + math.lgamma(alpha) - math.lgamma(N + alpha)
            for j in range(K):
                s = active[j]
                lj += math.lgamma(n[s])
                lj += _log_marginal(n[s], sx[s], sxx[s], mu0, kappa0, nu0, psi0, logdet_psi0, work, Lw)
            if n_keep > 0:
                lj_trace[it - n_burn] = lj
            if lj > best or n_keep == 0:
                best = lj
                best_alpha = alpha
                for i in range(N):
                    best_labels[i] = lab[i]
    return best, best_alpha, alpha


# ---------------------------------------------------------------------------------------------

def _compact(labels: np.ndarray) -> np.ndarray:
    """Relabel 0..K-1 by decreasing cluster size (ties by first appearance)."""
    u, inv, counts = np.unique(labels, return_inverse=True, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[inv].astype(np.int64)


def niw_posterior_means(X: np.ndarray, labels: np.ndarray, prior: NiwPrior):
    """Posterior means of (mu_k, Sigma_k) of every cluster 0..K-1 under the NIW prior."""
    X = np.asarray(X, float)
    K = int(labels.max()) + 1 if labels.size else 0
    d = X.shape[1]
    means = np.zeros((K, d))
    covs = np.zeros((K, d, d))
    for k in range(K):
        Xk = X[labels == k]
        nk = Xk.shape[0]
        kn = prior.kappa0 + nk
        mun = (prior.kappa0 * prior.mu0 + Xk.sum(0)) / kn
        psin = prior.psi0 + Xk.T @ Xk + prior.kappa0 * np.outer(prior.mu0, prior.mu0) - kn * np.outer(mun, mun)
        nun = prior.nu0 + nk
        means[k] = mun
        denom = nun - d - 1.0
        covs[k] = psin / denom if denom > 0 else psin / nun
    return means, covs


def gibbs_sweeps(X, labels, alpha: float, prior: NiwPrior, sweeps: int, seed: int, fixed_alpha: bool = False):
    """Run ``sweeps`` collapsed Gibbs sweeps from the given indicators; return (labels, alpha).

    The building block of the posterior checks (Geweke's successive-conditional simulator)."""
    X = np.ascontiguousarray(X, float)
    labels = np.asarray(labels, np.int64)
    out = np.zeros(X.shape[0], np.int64)
    kt = np.zeros(max(sweeps, 1))
    at = np.zeros(max(sweeps, 1))
    lt = np.zeros(1)
    _, _, a = _gibbs(X, labels, float(alpha), np.asarray(prior.mu0, float), float(prior.kappa0), float(prior.nu0),
                     np.ascontiguousarray(prior.psi0, float), float(prior.alpha_a), float(prior.alpha_b),
                     int(sweeps), 0, bool(fixed_alpha), False, int(seed) % (2 ** 31), out, kt, at, lt)
    return _compact(out), float(a)


def fit_igmm(X: np.ndarray, burn_in: int = 10000, samples: int = 10000, seed: int = 0,
             prior: NiwPrior | None = None, prior_scale: float = 1.0, alpha0: float = 1.0,
             init: str = "one", chains: int = 1) -> IgmmResult:
    """Cluster X (N x d) with the IGMM: ``burn_in`` sweeps, then ``samples`` more, keeping the one
    with the highest joint likelihood of the indicators (thesis Sec. 3.4.1: 10,000 and 10,000).
    With ``chains`` > 1, that many independent chains (seeds ``seed``, ``seed + 1``, ...) and the
    highest-joint sample of them all: the same criterion searched from several starts (a chain
    that splits a cluster early can keep the split for thousands of sweeps; the traces returned
    are those of the winning chain).

    ``init``: ``"one"`` starts with every point in one cluster (as Rasmussen's sampler does);
    ``"sequential"`` seats the points one by one in a random order, each from its conditional
    given those seated before."""
    X = np.ascontiguousarray(X, float)
    if X.ndim != 2 or X.shape[0] < 2:
        raise ValueError(f"IGMM needs an N x d array with N >= 2, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("IGMM data contain NaN or infinite values")
    if burn_in < 0 or samples < 1:
        raise ValueError(f"need burn_in >= 0 and samples >= 1 (got {burn_in}, {samples})")
    if not alpha0 > 0:
        raise ValueError(f"alpha0 must be positive, got {alpha0}")
    if init not in ("one", "sequential"):
        raise ValueError(f"init must be 'one' or 'sequential', got {init!r}")
    if chains < 1:
        raise ValueError(f"chains must be >= 1, got {chains}")
    if prior is None:
        prior = niw_prior_from_data(X, prior_scale)
    if np.asarray(prior.mu0).size != X.shape[1]:
        raise ValueError(f"prior dimension {np.asarray(prior.mu0).size} != data dimension {X.shape[1]}")
    N = X.shape[0]
    win = None
    per_chain = []
    for c in range(int(chains)):
        best = np.zeros(N, np.int64)
        kt = np.zeros(burn_in + samples)
        at = np.zeros(burn_in + samples)
        lt = np.zeros(samples)
        best_lj, best_alpha, _ = _gibbs(X, np.zeros(N, np.int64), float(alpha0), np.asarray(prior.mu0, float),
                                        float(prior.kappa0), float(prior.nu0), np.ascontiguousarray(prior.psi0, float),
                                        float(prior.alpha_a), float(prior.alpha_b), int(burn_in), int(samples),
                                        False, init == "sequential", (int(seed) + c) % (2 ** 31), best, kt, at, lt)
        per_chain.append(float(best_lj))
        if win is None or best_lj > win[0]:
            win = (float(best_lj), float(best_alpha), best, kt, at, lt)
    best_lj, best_alpha, best, kt, at, lt = win
    labels = _compact(best)
    means, covs = niw_posterior_means(X, labels, prior)
    return IgmmResult(labels=labels, means=means, covariances=covs, best_log_joint=best_lj,
                      alpha=best_alpha, num_clusters_trace=kt.astype(np.int64), alpha_trace=at,
                      log_joint_trace=lt, prior=prior, seed=int(seed), chain_best_log_joints=tuple(per_chain))


def log_joint(X: np.ndarray, labels: np.ndarray, alpha: float, prior: NiwPrior) -> float:
    """``log p(c | alpha) + log p(X | c)`` (the score of the kept sample), in plain NumPy/SciPy."""
    from scipy.special import gammaln, multigammaln
    X = np.asarray(X, float)
    N, d = X.shape
    labels = _compact(np.asarray(labels))
    K = int(labels.max()) + 1
    lj = K * np.log(alpha) + gammaln(alpha) - gammaln(N + alpha)
    _, ld0 = np.linalg.slogdet(prior.psi0)
    for k in range(K):
        Xk = X[labels == k]
        nk = Xk.shape[0]
        kn = prior.kappa0 + nk
        mun = (prior.kappa0 * prior.mu0 + Xk.sum(0)) / kn
        psin = prior.psi0 + Xk.T @ Xk + prior.kappa0 * np.outer(prior.mu0, prior.mu0) - kn * np.outer(mun, mun)
        nun = prior.nu0 + nk
        _, ldn = np.linalg.slogdet(psin)
        lj += gammaln(nk) - 0.5 * nk * d * np.log(np.pi) + multigammaln(0.5 * nun, d) - multigammaln(0.5 * prior.nu0, d) \
            + 0.5 * prior.nu0 * ld0 - 0.5 * nun * ldn + 0.5 * d * (np.log(prior.kappa0) - np.log(kn))
    return float(lj)
