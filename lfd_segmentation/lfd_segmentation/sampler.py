"""One MCMC chain of the BP-AR-HMM (Fox, Sudderth, Jordan, Willsky 2009; AOAS 2014; thesis Ch. 4.4.2).

Model. Objects (sequences) i = 1..N choose features (motion categories) from a beta process,
``F ~ IBP(alpha)``; each object has unnormalised transition weights
``eta_i^{(j,k)} ~ Gamma(gamma + kappa * [j == k], 1)`` and transition rows
``pi_i^{(j)} = eta_i^{(j)} o f_i / sum(eta_i^{(j)} o f_i)`` over its own features (sticky HMM);
modes emit VAR(r) observations with an MNIW prior (:mod:`mniw`).

One sweep (the toolbox's ``IBPHMMinference.m`` order):

1. per object (random order): Metropolis-Hastings flips of shared features with the mode
   sequence marginalised by forward filtering, then a reversible-jump birth or death of one
   unique feature (birth proposals fitted on a random data window, Hughes et al. 2012);
2. blocked resampling of every mode sequence (backward messages, forward sampling);
3. conjugate updates of the transition weights (Dirichlet x Gamma) and of the VAR parameters (MNIW);
4. hyperparameters: alpha by its Gamma conditional, gamma and kappa by random-walk MH.

The chain's log likelihood (its trace and the value the chains are ranked by) is
``sum_i log p(y_i | F_i, eta_i, theta)`` with the mode sequences marginalised, after each sweep.

Reversible jump. Unique features of object i form a Poisson(alpha / N) number of iid draws
from the base measure; with a uniformly chosen feature to kill and births proposed with
probability ``p_b(n) = 1 if n == 0 else 1/2``, the birth acceptance ratio is
``alpha/N / (n+1) * p0(theta*)/q(theta*) * (1/2)/p_b(n) * L'/L`` (the toolbox's code carries
an extra 1/(n+1) from treating the unique features as ordered; the prior-sampling test in
``test/test_sampler.py`` checks that ours leaves the IBP prior invariant).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from lfd_segmentation import kernels, mniw
from lfd_segmentation.config import SegmentationConfig
from lfd_segmentation.preprocess import SequenceData


class SegmentationCancelled(RuntimeError):
    """Raised when a segmentation's cancel event is set; no result is produced."""


@dataclass
class FrozenModes:
    """Library modes entering a chain: fixed parameters and the library's IBP counts."""

    ids: list               # library label of each mode
    A: np.ndarray           # (k, d, m)
    Sigma: np.ndarray       # (k, d, d)
    counts: np.ndarray      # (k,) library objects using each mode
    n_objects: int          # library objects


@dataclass
class ChainResult:
    seed: int
    iterations: int
    log_likelihood: float
    trace: list
    z: list                         # per sequence: slot id of each modelled step
    slots: list                     # used slot ids
    A: dict                         # slot -> (d, m) list
    Sigma: dict                     # slot -> (d, d) list
    frozen_id: dict                 # slot -> library id (frozen modes)
    features: list                  # per sequence: list of used slot ids
    hyper: dict = field(default_factory=dict)
    accept: dict = field(default_factory=dict)


def make_prior(d: int, m: int, config: SegmentationConfig, S0_diag: np.ndarray | None = None) -> mniw.MniwPrior:
    """Toolbox defaults on preprocessed data: M = 0, K = k I, nu = d + 2 and the inverse-Wishart scale
    ``S0 = (nu - d - 1) * meanSigma`` with ``meanSigma = sigma_scale * diag(cov(diff))`` (``getModel.m``:
    ``nu_delta = (nu - d - 1) * meanSigma``), so the prior mean of every Sigma_k is meanSigma whatever nu.

    After preprocessing every dimension's first differences have unit variance (or less, for
    dimensions scaled by the floor), so ``diag(cov(diff))`` (``S0_diag``) is computed by the caller.
    """
    M = np.zeros((d, m))
    if config.prior_mean == "identity":
        M[:, :d] = np.eye(d)
    nu = d + config.nu_offset
    mean_sigma = config.sigma_scale * (np.ones(d) if S0_diag is None else np.asarray(S0_diag, float))
    return mniw.MniwPrior(M=M, K=config.k_precision * np.eye(m), nu=nu, S0=np.diag((nu - d - 1.0) * mean_sigma))


class Chain:
    def __init__(self, seqs: list[SequenceData], d: int, config: SegmentationConfig, seed: int,
                 S0_diag: np.ndarray | None = None, frozen: FrozenModes | None = None) -> None:
        self.cfg = config
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.seqs = seqs
        self.N = len(seqs)
        self.d = d
        self.q = seqs[0].Zxy.shape[1]
        self.m = self.q - d
        self.prior = make_prior(d, self.m, config, S0_diag)
        # the prior's scales as hyperparameters: S0 = s * S0_unit, K = c * I, nu = d + 1 + e (see
        # _sample_prior_scales); S0_unit = e * mean_unit, mean_unit = diag(cov(diff)) (the prior mean of Sigma at s = 1)
        self.s_scale = float(config.sigma_scale)
        self.c_prec = float(config.k_precision)
        self.mean_unit = self.prior.S0 / (self.s_scale * (self.prior.nu - d - 1.0))
        self.Zxy = np.ascontiguousarray(np.vstack([s.Zxy for s in seqs]))
        self.off = np.concatenate([[0], np.cumsum([s.length for s in seqs])]).astype(np.int64)
        self._c0 = -0.5 * d * math.log(2.0 * math.pi)
        self.alpha = float(config.ibp_mass)
        self.gamma = float(config.transition_gamma)
        self.kappa = float(config.sticky_kappa)
        self.frozen_modes = frozen
        nlib = 0 if frozen is None else len(frozen.ids)
        self.n_objects = self.N + (0 if frozen is None else int(frozen.n_objects))
        cap = nlib + self.N * config.initial_blocks + 8
        self._alloc(cap)
        self.accept = {"shared": [0, 0], "birth": [0, 0], "death": [0, 0], "split": [0, 0], "merge": [0, 0]}
        self._sweeps = 0
        self._seq_ll = None
        if frozen is not None:
            for j in range(nlib):
                self.alive[j] = True
                self.frozen[j] = True
                self.frozen_id[j] = int(frozen.ids[j])
                self.lib_counts[j] = int(frozen.counts[j])
                self.A[j] = frozen.A[j]
                self.Sigma[j] = frozen.Sigma[j]
        self._initialise(nlib)

    # -- storage --------------------------------------------------------------------------------
    def _alloc(self, cap: int) -> None:
        d, m, q, N = self.d, self.m, self.q, self.N
        self.cap = cap
        self.F = np.zeros((N, cap), np.int64)
        self.lib_counts = np.zeros(cap, np.int64)
        self.alive = np.zeros(cap, bool)
        self.frozen = np.zeros(cap, bool)
        self.frozen_id: dict[int, int] = {}
        self.A = np.zeros((cap, d, m))
        self.Sigma = np.tile(np.eye(d), (cap, 1, 1))
        self.W = np.zeros((cap, d, q))
        self.logdet = np.zeros(cap)
        self.eta = np.ones((N, cap, cap))
        self.LL = np.full((cap, self.Zxy.shape[0]), -np.inf)

    def _grow(self) -> None:
        old = (self.cap, self.F, self.lib_counts, self.alive, self.frozen, self.A, self.Sigma, self.W, self.logdet,
               self.eta, self.LL, self.frozen_id)
        c = old[0]
        self._alloc(2 * c)
        self.F[:, :c] = old[1]
        self.lib_counts[:c] = old[2]
        self.alive[:c] = old[3]
        self.frozen[:c] = old[4]
        self.A[:c] = old[5]
        self.Sigma[:c] = old[6]
        self.W[:c] = old[7]
        self.logdet[:c] = old[8]
        self.eta[:, :c, :c] = old[9]
        self.LL[:c] = old[10]
        self.frozen_id = old[11]

    def _free_slot(self) -> int:
        free = np.flatnonzero(~self.alive)
        if len(free) == 0:
            self._grow()
            free = np.flatnonzero(~self.alive)
        return int(free[0])

    @property
    def counts(self) -> np.ndarray:
        return self.F.sum(axis=0) + self.lib_counts

    # -- initialisation ---------------------------------------------------------------------------
    def _initialise(self, nlib: int) -> None:
        """Toolbox initialisation: each sequence is cut into ``initial_blocks`` blocks with labels
        unique to it; parameters drawn from their posterior given that partition. With a skill
        library, sequences start with every library mode on and a mode sequence drawn under them."""
        cfg = self.cfg
        nxt = nlib
        self.z = []
        for i, s in enumerate(self.seqs):
            T = s.length
            nb = max(1, min(cfg.initial_blocks, T))
            bounds = np.linspace(0, T, nb + 1).astype(int)
            z = np.empty(T, np.int64)
            for b in range(nb):
                z[bounds[b]:bounds[b + 1]] = nxt
                self.F[i, nxt] = 1
                self.alive[nxt] = True
                nxt += 1
            self.z.append(z)
        self._sample_theta()
        if nlib:
            for i in range(self.N):
                self.F[i, :nlib] = 1
        self._sample_eta()
        if nlib:
            self._sample_z()
            # drop the initial blocks nobody uses any more
            for i in range(self.N):
                used = set(self.z[i].tolist())
                for k in np.flatnonzero(self.F[i]):
                    if not self.frozen[k] and k not in used:
                        self.F[i, k] = 0
            self.alive &= (self.counts > 0) | self.frozen
            self._sample_eta()
            self._sample_theta()

    # -- pieces of one sweep ------------------------------------------------------------------------
    def _view(self, i: int):
        return self.LL[:, self.off[i]:self.off[i + 1]]

    def _feats(self, i: int) -> np.ndarray:
        return np.flatnonzero(self.F[i]).astype(np.int64)

    def _loglik(self, i: int, eta=None) -> float:
        feats = self._feats(i)
        return kernels.forward_log_marginal(self._view(i), self.eta[i] if eta is None else eta, feats, len(feats),
                                            self.seqs[i].starts)

    def _refresh_inactive_eta(self, i: int, extra: int) -> None:
        """Entries of eta_i outside its active block are marginalised out: draw afresh from the prior
        those a proposal of this sweep can reach (rows/columns of alive features and of ``extra``)."""
        idx = np.flatnonzero(self.alive)
        if extra >= 0 and not self.alive[extra]:
            idx = np.append(idx, extra)
        n = len(idx)
        G = self.rng.gamma(self.gamma, 1.0, size=(n, n))
        G[np.diag_indices(n)] = self.rng.gamma(self.gamma + self.kappa, 1.0, size=n)
        kernels.refresh_inactive(self.eta[i], idx.astype(np.int64), self.F[i], G)

    def _set_theta(self, rows: np.ndarray, A: np.ndarray, Sigma: np.ndarray) -> None:
        rows = np.asarray(rows, np.int64)
        self.A[rows] = A
        self.Sigma[rows] = Sigma
        kernels.whitening(self.A, self.Sigma, rows, self.W, self.logdet)

    def _compute_ll(self, rows: np.ndarray, lo: int = 0, hi: int | None = None) -> None:
        """LL[k, t] = log N(y_t; A_k x_t, Sigma_k) for modes ``rows`` over steps lo..hi."""
        hi = self.Zxy.shape[0] if hi is None else hi
        rows = np.asarray(rows, np.int64)
        if len(rows) == 0:
            return
        out = np.empty((len(rows), hi - lo))
        kernels.gaussian_log_likelihoods(self.W, self.Zxy[lo:hi], self.logdet, self.d, rows, out)
        self.LL[rows, lo:hi] = out

    def _window_posterior(self, i: int):
        """MNIW posterior given a random window of 15-100 steps of sequence i (Hughes et al. 2012)."""
        s = self.seqs[i]
        T = s.length
        lo, hi = self.cfg.birth_window
        L = int(min(T, self.rng.integers(lo, hi + 1)))
        start = int(self.rng.integers(0, T - L + 1))
        Z = s.Zxy[start:start + L]
        p = self.prior
        Mn, Sxx, Sn = np.empty((self.d, self.m)), np.empty((self.m, self.m)), np.empty((self.d, self.d))
        nu = kernels.mniw_posterior_one(Z.T @ Z, float(L), p.M, p.K, float(p.nu), p.S0, Mn, Sxx, Sn)
        return Mn, Sxx, nu, Sn

    def _prior_params(self):
        p = self.prior
        return p.M, p.K, float(p.nu), p.S0

    def _draw_mniw(self, Mn, Sxx, nu, Sn):
        d, m = self.d, self.m
        chi2 = self.rng.chisquare(nu - np.arange(d))
        zB = self.rng.standard_normal(d * (d - 1) // 2)
        zA = self.rng.standard_normal((d, m))
        A, Sig = np.empty((d, m)), np.empty((d, d))
        kernels.mniw_sample_one(Mn, Sxx, nu, Sn, chi2, zB, zA, A, Sig)
        return A, Sig

    def _birth_log_q(self, A, Sig, post):
        """(log q, log p0) of a unique feature's parameters under the data-driven birth proposal: an
        equal mixture of a prior draw and a draw from the MNIW posterior of a random window (Hughes
        et al. 2012, Sec. 4), scored as the mixture so a prior-like feature can still die."""
        log_p0 = kernels.mniw_log_density_one(A, Sig, *self._prior_params())
        log_w = kernels.mniw_log_density_one(A, Sig, *post)
        return float(np.logaddexp(log_p0, log_w) + math.log(0.5)), float(log_p0)

    def _sample_features(self, ignore_likelihood: bool = False) -> None:
        cfg = self.cfg
        for i in self.rng.permutation(self.N):
            j_birth = self._free_slot()
            self._refresh_inactive_eta(i, j_birth)
            view = self._view(i)
            starts = self.seqs[i].starts
            if ignore_likelihood:
                cur = 0.0
            elif self._seq_ll is not None:
                cur = self._seq_ll[i]
            else:
                cur = self._loglik(i)
            counts = self.counts
            f = self.F[i].copy()
            before = f.copy()
            log_u = np.log(self.rng.random(self.cap))
            cur = kernels.sample_shared_features(view, self.eta[i], f, counts, self.n_objects, self.alive.copy(),
                                                 starts, log_u, cur, ignore_likelihood)
            movable = self.alive & ((counts - f) > 0)
            self.accept["shared"][0] += int(np.sum(before[movable] != f[movable]))
            self.accept["shared"][1] += int(np.sum(movable))
            self.F[i] = f
            # -- reversible-jump birth / death of one unique feature --
            counts = self.counts
            unique = np.flatnonzero((self.F[i] == 1) & (counts == 1) & ~self.frozen)
            n = len(unique)
            lam = self.alpha / self.n_objects
            p_birth = 1.0 if n == 0 else 0.5
            if self.rng.random() < p_birth:
                j = j_birth
                view = self._view(i)
                if cfg.data_driven_birth:
                    post = self._window_posterior(i)
                    A, Sig = self._draw_mniw(*(post if self.rng.random() < 0.5 else self._prior_params()))
                    log_q, log_p0 = self._birth_log_q(A, Sig, post)
                else:
                    A, Sig = self._draw_mniw(*self._prior_params())
                    log_q = log_p0 = 0.0
                old = (self.A[j].copy(), self.Sigma[j].copy(), self.W[j].copy(), self.logdet[j])
                self._set_theta(np.array([j]), A[None], Sig[None])
                self._compute_ll(np.array([j]), int(self.off[i]), int(self.off[i + 1]))
                self.F[i, j] = 1
                new = 0.0 if ignore_likelihood else self._loglik(i)
                log_r = (math.log(lam) - math.log(n + 1) + log_p0 - log_q + math.log(0.5) - math.log(p_birth)
                         + new - cur)
                self.accept["birth"][1] += 1
                if new > -np.inf and math.log(self.rng.random()) < log_r:
                    self.alive[j] = True
                    self._compute_ll(np.array([j]))
                    self.accept["birth"][0] += 1
                else:
                    self.F[i, j] = 0
                    self.A[j], self.Sigma[j], self.W[j], self.logdet[j] = old
            else:
                k = int(unique[self.rng.integers(n)])
                self.F[i, k] = 0
                new = 0.0 if ignore_likelihood else self._loglik(i)
                if self.F[i].sum() == 0:
                    new = -np.inf
                if cfg.data_driven_birth:
                    log_q, log_p0 = self._birth_log_q(self.A[k], self.Sigma[k], self._window_posterior(i))
                else:
                    log_q = log_p0 = 0.0
                p_birth_rev = 1.0 if n - 1 == 0 else 0.5
                log_r = (math.log(n) - math.log(lam) + log_q - log_p0 + math.log(p_birth_rev) - math.log(0.5)
                         + new - cur)
                self.accept["death"][1] += 1
                if new > -np.inf and math.log(self.rng.random()) < log_r:
                    self.alive[k] = False
                    self.accept["death"][0] += 1
                else:
                    self.F[i, k] = 1

    # -- split-merge (Hughes, Fox, Sudderth 2012) -------------------------------------------------
    def _sm_constants(self):
        if getattr(self, "_smc", None) is None:
            p = self.prior
            d = self.d
            lmg = 0.25 * d * (d - 1) * math.log(math.pi) + sum(math.lgamma(0.5 * p.nu - 0.5 * j) for j in range(d))
            self._smc = (p.M, p.K, float(p.nu), p.S0, float(np.linalg.slogdet(p.K)[1]), float(np.linalg.slogdet(p.S0)[1]),
                         lmg)
            starts = np.zeros(self.Zxy.shape[0] + 1, bool)
            for i, s in enumerate(self.seqs):
                starts[self.off[i] + s.starts] = True
            self._is_start = starts
        return self._smc

    def _sm_stick(self) -> float:
        """Sequential allocation's weight of keeping the predecessor's side: the self-transition
        probability of a two-feature sticky HMM at the prior mean of eta, (gamma + kappa) /
        (2 gamma + kappa) (Hughes et al. 2012 build the proposal's transitions from eta's prior mean;
        ``getAllEta_PriorMean`` in their BPHMM code)."""
        return (self.gamma + self.kappa) / (2.0 * self.gamma + self.kappa)

    def _ibp_term(self, m: int) -> float:
        N = self.n_objects
        return math.lgamma(N - m + 1) + math.lgamma(m) - math.lgamma(N + 1)

    def _log_pz(self, i: int, z: np.ndarray, f: np.ndarray) -> float:
        feats = np.flatnonzero(f).astype(np.int64)
        return kernels.log_mode_sequence_prior(z, self.seqs[i].starts, feats, self.cap, self.gamma, self.kappa)

    _GHOST_NONE = (0.45, 0.45, 0.1)   # an object with neither side's steps keeps a, b or both
    _GHOST_EXTRA = 0.1                # an object with one side's steps also keeps the other

    def _ghost_logq(self, has_a: bool, has_b: bool, fa: int, fb: int) -> float:
        if has_a and has_b:
            return 0.0 if (fa and fb) else -np.inf
        if has_a:
            return math.log(self._GHOST_EXTRA if fb else 1 - self._GHOST_EXTRA) if fa else -np.inf
        if has_b:
            return math.log(self._GHOST_EXTRA if fa else 1 - self._GHOST_EXTRA) if fb else -np.inf
        g = self._GHOST_NONE
        return math.log(g[2] if (fa and fb) else g[0] if fa else g[1] if fb else 0.0) if (fa or fb) else -np.inf

    def _split_merge(self, ignore_likelihood: bool = False) -> None:
        """One split or merge proposal on (F, z) with theta and eta integrated out (a partially
        collapsed step: theta and eta are drawn from their conditionals right after).

        Two anchor steps are drawn uniformly. Same category k: propose splitting it in two by
        sequential allocation of its steps (anchors first, then in time order; each step by its
        collapsed MNIW predictive times a stickiness for its predecessor's side). Different
        categories: propose merging them; the reverse split's allocation probability is scored.
        Target: alpha^K exp(-alpha H_N) prod_k (N-m_k)!(m_k-1)!/N! * prod_i p(z_i | F_i) * prod_k ML_k.
        """
        cfg = self.cfg
        M, K, nu, S0, ldK, ldS0, lmg = self._sm_constants()
        Ttot = self.Zxy.shape[0]
        if Ttot < 3:
            return
        zall = np.concatenate(self.z)
        g1, g2 = (int(x) for x in self.rng.choice(Ttot, 2, replace=False))
        k1, k2 = int(zall[g1]), int(zall[g2])
        if self.frozen[k1] or self.frozen[k2]:
            return
        split = k1 == k2
        members = np.flatnonzero((zall == k1) | (zall == k2))
        rest = members[(members != g1) & (members != g2)]
        steps = np.concatenate([[g1, g2], rest]).astype(np.int64)
        pos = np.full(Ttot, -1, np.int64)
        pos[steps] = np.arange(len(steps))
        prev = np.where(self._is_start[steps], -1, pos[np.maximum(steps - 1, 0)]).astype(np.int64)
        prev[steps == 0] = -1
        fixed = np.array([0, 1], np.int64)
        n = len(steps)
        objs = np.searchsorted(self.off, steps, side="right") - 1
        if split:
            labels = np.empty(n, np.int64)
            u = self.rng.random(n)
            logq, mla, mlb = kernels.sequential_allocation(self.Zxy, steps, prev, fixed, u, labels, M, K, nu, S0, ldK,
                                                           ldS0, lmg, self._sm_stick(), True, ignore_likelihood)
            b = self._free_slot()
            a = k1
            new_z = [z.copy() for z in self.z]
            for st, lab, o in zip(steps, labels, objs):
                if lab == 1:
                    new_z[o][st - self.off[o]] = b
            users = np.flatnonzero(self.F[:, a])
            newF = self.F.copy()
            for i in users:
                has_a = bool(np.any(new_z[i] == a))
                has_b = bool(np.any(new_z[i] == b))
                if has_a and has_b:
                    fa, fb = 1, 1
                elif has_a:
                    fa, fb = 1, int(self.rng.random() < self._GHOST_EXTRA)
                elif has_b:
                    fa, fb = int(self.rng.random() < self._GHOST_EXTRA), 1
                else:
                    r = self.rng.random()
                    g = self._GHOST_NONE
                    fa, fb = (1, 0) if r < g[0] else (0, 1) if r < g[0] + g[1] else (1, 1)
                logq += self._ghost_logq(has_a, has_b, fa, fb)
                newF[i, a], newF[i, b] = fa, fb
            ma, mb, mk = int(newF[:, a].sum()), int(newF[:, b].sum()), len(users)
            log_prior = math.log(self.alpha) + self._ibp_term(ma) + self._ibp_term(mb) - self._ibp_term(mk)
            log_pz = sum(self._log_pz(i, new_z[i], newF[i]) - self._log_pz(i, self.z[i], self.F[i]) for i in users)
            if ignore_likelihood:
                log_ml = 0.0
            else:
                Z = self.Zxy[steps]
                mlk = kernels.mniw_log_marginal(Z.T @ Z, float(n), M, K, nu, S0, ldK, ldS0, lmg)
                log_ml = mla + mlb - mlk
            log_r = log_prior + log_pz + log_ml - logq
            self.accept["split"][1] += 1
            if math.log(self.rng.random()) < log_r:
                self.accept["split"][0] += 1
                self.z = new_z
                self.F = newF
                self.alive[b] = True
                self._seq_ll = None
        else:
            a, b = k1, k2
            labels = np.where(zall[steps] == a, 0, 1).astype(np.int64)
            logq, mla, mlb = kernels.sequential_allocation(self.Zxy, steps, prev, fixed, np.zeros(n), labels, M, K, nu,
                                                           S0, ldK, ldS0, lmg, self._sm_stick(), False,
                                                           ignore_likelihood)
            users = np.flatnonzero(self.F[:, a] | self.F[:, b])
            for i in users:
                logq += self._ghost_logq(bool(np.any(self.z[i] == a)), bool(np.any(self.z[i] == b)),
                                         int(self.F[i, a]), int(self.F[i, b]))
            new_z = [np.where(z == b, a, z) for z in self.z]
            newF = self.F.copy()
            newF[:, a] = self.F[:, a] | self.F[:, b]
            newF[:, b] = 0
            ma, mb, mk = int(self.F[:, a].sum()), int(self.F[:, b].sum()), len(users)
            log_prior = -math.log(self.alpha) + self._ibp_term(mk) - self._ibp_term(ma) - self._ibp_term(mb)
            log_pz = sum(self._log_pz(i, new_z[i], newF[i]) - self._log_pz(i, self.z[i], self.F[i]) for i in users)
            if ignore_likelihood:
                log_ml = 0.0
            else:
                Z = self.Zxy[steps]
                mlk = kernels.mniw_log_marginal(Z.T @ Z, float(n), M, K, nu, S0, ldK, ldS0, lmg)
                log_ml = mlk - mla - mlb
            log_r = log_prior + log_pz + log_ml + logq
            self.accept["merge"][1] += 1
            if math.log(self.rng.random()) < log_r:
                self.accept["merge"][0] += 1
                self.z = new_z
                self.F = newF
                self.alive[b] = False
                self._seq_ll = None

    def _sample_z(self) -> None:
        for i in range(self.N):
            feats = self._feats(i)
            u = self.rng.random(self.seqs[i].length)
            z = np.empty(self.seqs[i].length, np.int64)
            kernels.sample_mode_sequence(self._view(i), self.eta[i], feats, len(feats), self.seqs[i].starts, u, z)
            self.z[i] = z

    def _sample_eta(self) -> None:
        """eta_i^{(j)} restricted to object i's features: Dirichlet(gamma + kappa [j=k] + n_jk) times an
        independent Gamma(sum of prior shapes) total (the transition rows only see the normalised part)."""
        for i in range(self.N):
            feats = self._feats(i)
            nf = len(feats)
            n = kernels.local_transition_counts(self.z[i], self.seqs[i].starts, feats, self.cap)
            shape = self.gamma + self.kappa * np.eye(nf) + n
            G = self.rng.gamma(shape)
            pi = G / G.sum(axis=1, keepdims=True)
            tot = self.rng.gamma(nf * self.gamma + self.kappa, 1.0, size=nf)
            kernels.set_block(self.eta[i], feats, pi * tot[:, None])

    def _sample_theta(self) -> None:
        rows = np.flatnonzero(self.alive & ~self.frozen)
        S = np.zeros((self.cap, self.q, self.q))
        n = np.zeros(self.cap, np.int64)
        kernels.scatter_statistics(self.Zxy, np.concatenate(self.z), self.cap, S, n)
        if len(rows):
            post = mniw.posterior(self.prior, S[rows], n[rows])
            A, Sig = mniw.sample_mniw(self.rng, *post)
            self._set_theta(rows, A, Sig)
        frozen_rows = np.flatnonzero(self.frozen)
        if len(frozen_rows):
            self._set_theta(frozen_rows, self.A[frozen_rows], self.Sigma[frozen_rows])
        self._compute_ll(np.flatnonzero(self.alive))

    def _sample_hyper(self) -> None:
        cfg = self.cfg
        if not cfg.resample_hyperparameters:
            return
        # alpha | F ~ Gamma(a + K+, b + H_N)   (IBP mass, conjugate)
        a, b = cfg.ibp_mass_prior
        kplus = int(np.sum(self.counts > 0))
        H = float(np.sum(1.0 / np.arange(1, self.n_objects + 1)))
        self.alpha = float(self.rng.gamma(a + kplus, 1.0 / (b + H)))
        # gamma, kappa | active eta: random-walk MH in log space
        s_off, n_off, s_diag, n_diag = kernels.eta_log_statistics(self.eta, self.F)
        (ag, bg), (ak, bk) = cfg.transition_gamma_prior, cfg.sticky_kappa_prior

        def logp(g, k):
            if g <= 0 or k <= 0:
                return -np.inf
            return ((g - 1) * s_off - n_off * math.lgamma(g) + (g + k - 1) * s_diag - n_diag * math.lgamma(g + k)
                    + (ag - 1) * math.log(g) - bg * g + (ak - 1) * math.log(k) - bk * k)

        g, k = self.gamma, self.kappa
        lp = logp(g, k)
        steps = self.rng.standard_normal((20, 2)) * 0.1
        lu = np.log(self.rng.random(20))
        for s in range(20):
            g2, k2 = g * math.exp(steps[s, 0]), k * math.exp(steps[s, 1])
            lp2 = logp(g2, k2)
            # log-space walk: Jacobian log(g2 k2) - log(g k)
            if lu[s] < lp2 - lp + steps[s, 0] + steps[s, 1]:
                g, k, lp = g2, k2, lp2
        self.gamma, self.kappa = g, k

    PRIOR_SCALE_MIN = 1e-2
    # support of the discretised hyperprior on the IW's excess degrees of freedom e = nu - d - 1
    # (nu = d + 1.1 ... d + 51): a log grid, each point weighted by the Gamma density times its cell width
    NU_EXCESS_GRID = np.geomspace(0.1, 50.0, 120)

    @property
    def S0_unit(self) -> np.ndarray:
        """S0 at s = 1: (nu - d - 1) diag(cov(diff))."""
        return (float(self.prior.nu) - self.d - 1.0) * self.mean_unit

    def nu_excess_log_prior(self) -> np.ndarray:
        """log of the discrete hyperprior on ``NU_EXCESS_GRID``: Gamma(shape, rate) density x cell width (the
        grid is geometric, so the width is proportional to e), normalised."""
        a, b = self.cfg.nu_excess_prior
        e = self.NU_EXCESS_GRID
        lp = a * np.log(e) - b * e
        return lp - np.logaddexp.reduce(lp)

    def _sample_nu(self, rows: np.ndarray) -> None:
        """Gibbs draw of the IW's degrees of freedom nu = d + 1 + e given the modes' Sigma_k, with the prior
        mean of Sigma kept (S0 = e s mean_unit, so e sets only the prior's confidence):

            p(e | Sigma_{1:K}) ~ p(e) prod_k IW(Sigma_k; d + 1 + e, e s diag(cov(diff))),

        exact on the grid of the discretised hyperprior (``nu_excess_log_prior``). A hyperprior on the
        Wishart's degrees of freedom, resampled from the components, is Rasmussen's (NIPS 2000, the infinite
        Gaussian mixture; Goerur & Rasmussen 2010 sample it the same way); here it lets the robot's data say how
        tightly the motion categories' noise is tied to its prior mean (the toolbox fixed nu = d + 2, with the
        advice "if oversegmenting, try d + 6")."""
        from scipy.special import gammaln
        d = self.d
        e = self.NU_EXCESS_GRID
        nu = d + 1.0 + e
        D = self.s_scale * self.mean_unit
        Sig = self.Sigma[rows]
        ld_sig = float(np.sum(np.linalg.slogdet(Sig)[1]))
        tr = float(np.einsum("ij,kji->", D, np.linalg.inv(Sig)))
        K = len(rows)
        ld_D = float(np.linalg.slogdet(D)[1])
        mg = 0.25 * d * (d - 1) * math.log(math.pi) + gammaln(0.5 * nu[:, None] - 0.5 * np.arange(d)[None, :]).sum(1)
        lp = (K * (0.5 * nu * (d * np.log(e) + ld_D) - 0.5 * nu * d * math.log(2.0) - mg)
              - 0.5 * (nu + d + 1.0) * ld_sig - 0.5 * e * tr + self.nu_excess_log_prior())
        w = np.exp(lp - lp.max())
        j = int(np.searchsorted(np.cumsum(w), self.rng.random() * w.sum()))
        j = min(j, len(e) - 1)
        self.prior.nu = float(nu[j])
        self.prior.S0 = self.s_scale * self.S0_unit

    def _truncated_gamma(self, shape: float, rate: float) -> float:
        """A Gamma(shape, rate) draw conditioned on >= PRIOR_SCALE_MIN."""
        from scipy.stats import gamma as gamma_dist
        lo = self.PRIOR_SCALE_MIN
        x = float(self.rng.gamma(shape, 1.0 / rate))
        if x >= lo:
            return x
        sf = float(gamma_dist.sf(lo, shape, scale=1.0 / rate))
        if not sf > 0.0:
            return lo
        return max(lo, float(gamma_dist.isf(self.rng.random() * sf, shape, scale=1.0 / rate)))

    def _sample_prior_scales(self) -> None:
        """Gibbs updates of the MNIW prior's two scales from the current modes (the data choose them).

        ``S0 = s * S0_unit`` (S0_unit = (nu - d - 1) diag(cov(diff))) and ``K = c * I`` with Gamma(shape,
        rate) hyperpriors are conjugate to the K+ modes' IW / matrix-normal densities:

            s | Sigma_{1:K} ~ Gamma(a_s + K nu d / 2,  b_s + 1/2 sum_k tr(S0_unit Sigma_k^{-1})),
            c | A, Sigma   ~ Gamma(a_c + K d m / 2,   b_c + 1/2 sum_k tr(Sigma_k^{-1} (A_k - M)(A_k - M)^T)).

        The first is the hierarchical Wishart scale of Rasmussen's infinite Gaussian mixture (NIPS 2000;
        Goerur & Rasmussen, J. Comput. Sci. Technol. 25, 2010, compare it with fixed base measures);
        the second is the shared-precision case of the ARD prior on the VAR dynamics of Fox, Sudderth,
        Jordan & Willsky (IEEE Trans. Signal Process. 59, 2011, Sec. IV; the toolbox's 'ARD' prior type).
        Library (frozen) modes come from another fit and are left out. Both hyperpriors are truncated
        below at ``PRIOR_SCALE_MIN`` (drawn exactly, by the inverse survival function): on nearly
        deterministic robot data the S0 scale can otherwise run away to zero (measured), where the
        MNIW updates break down numerically."""
        cfg = self.cfg
        rows = np.flatnonzero(self.alive & ~self.frozen)
        if len(rows) == 0:
            return
        if cfg.resample_nu:
            self._sample_nu(rows)
        d, m, nu = self.d, self.m, float(self.prior.nu)
        Si = np.linalg.inv(self.Sigma[rows])
        if cfg.resample_sigma_scale:
            a, b = cfg.sigma_scale_prior
            tr = float(np.einsum("ij,kji->", self.S0_unit, Si))
            self.s_scale = self._truncated_gamma(a + 0.5 * len(rows) * nu * d, b + 0.5 * tr)
            self.prior.S0 = self.s_scale * self.S0_unit
        if cfg.resample_k_precision:
            a, b = cfg.k_precision_prior
            D = self.A[rows] - self.prior.M
            tr = float(np.einsum("kij,kil,kjl->", Si, D, D))
            self.c_prec = self._truncated_gamma(a + 0.5 * len(rows) * d * m, b + 0.5 * tr)
            self.prior.K = self.c_prec * np.eye(m)
        self._smc = None

    def log_likelihood(self) -> float:
        """sum_i log p(y_i | F_i, eta_i, theta); cached for the next sweep's feature moves."""
        self._seq_ll = np.array([self._loglik(i) for i in range(self.N)])
        return float(self._seq_ll.sum())

    def sweep(self) -> float:
        self._sample_features()
        self._seq_ll = None
        self._sample_z()
        self._sweeps += 1
        if self.cfg.split_merge and self._sweeps % max(1, self.cfg.split_merge_every) == 0:
            self._split_merge()
        self._sample_eta()
        self._sample_theta()
        if self.cfg.resample_sigma_scale or self.cfg.resample_k_precision or self.cfg.resample_nu:
            self._sample_prior_scales()
        self._sample_hyper()
        return self.log_likelihood()

    # -- result -------------------------------------------------------------------------------
    def result(self, iterations: int, ll: float, trace: list) -> ChainResult:
        used = sorted(set(int(k) for z in self.z for k in np.unique(z)))
        return ChainResult(
            seed=self.seed, iterations=iterations, log_likelihood=float(ll), trace=[float(x) for x in trace],
            z=[z.copy() for z in self.z], slots=used,
            A={k: self.A[k].tolist() for k in used}, Sigma={k: self.Sigma[k].tolist() for k in used},
            frozen_id={k: self.frozen_id[k] for k in used if k in self.frozen_id},
            features=[[int(k) for k in self._feats(i)] for i in range(self.N)],
            hyper={"ibp_mass_alpha": self.alpha, "transition_gamma": self.gamma, "sticky_kappa": self.kappa,
                   "sigma_scale": self.s_scale, "k_precision": self.c_prec,
                   "nu_offset": float(self.prior.nu) - self.d},
            accept={k: list(v) for k, v in self.accept.items()},
        )


def run_chain(seqs: list[SequenceData], d: int, config: SegmentationConfig, seed: int,
              S0_diag: np.ndarray | None = None, frozen: FrozenModes | None = None,
              report: Callable[[int, float, int], None] | None = None,
              should_stop: Callable[[], bool] | None = None) -> ChainResult:
    """Run ``config.iterations`` sweeps; ``report(iteration, log_lik, num_modes)`` every few sweeps."""
    chain = Chain(seqs, d, config, seed, S0_diag, frozen)
    trace = []
    ll = -np.inf
    for it in range(1, config.iterations + 1):
        if should_stop is not None and should_stop():
            raise SegmentationCancelled("segmentation cancelled")
        ll = chain.sweep()
        if config.keep_trace:
            trace.append(ll)
        if report is not None and (it % config.progress_every == 0 or it == config.iterations):
            report(it, ll, int(np.sum(chain.counts > 0)))
    return chain.result(config.iterations, ll, trace)
