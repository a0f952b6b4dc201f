"""Compiled hot loops of the BP-AR-HMM sampler (numba, ``cache=True`` so worker processes reuse them).

All kernels are deterministic given their inputs: random numbers come in as uniforms drawn by
the chain's own ``numpy.random.Generator``, so a seed fixes a chain's whole trajectory.

Notation (Fox et al. 2014, Sec. 4): ``LL[k, t]`` is the log-likelihood of step t of a sequence
under motion category k's VAR parameters; ``eta[j, k]`` are a sequence's unnormalised transition
weights (the transition row of j is ``eta[j, f] / sum(eta[j, f])`` over the sequence's features
``f``); ``starts`` holds the steps where a new chunk begins (the start of a sequence, or a forced
break where the active arm switched, Ch. 5.3.1): there the mode is drawn from the initial
distribution, uniform over the sequence's features.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True)


@nb.njit(**_JIT)
def _transition(eta, feats, nf, P):
    for a in range(nf):
        s = 0.0
        for b in range(nf):
            v = eta[feats[a], feats[b]]
            P[a, b] = v
            s += v
        for b in range(nf):
            P[a, b] /= s


@nb.njit(**_JIT)
def forward_log_marginal(LL, eta, feats, nf, starts):
    """log p(y_{1:T} | F_i, eta_i, theta): forward filtering with the mode sequence summed out."""
    T = LL.shape[1]
    if nf == 0:
        return -np.inf
    P = np.empty((nf, nf))
    _transition(eta, feats, nf, P)
    alpha = np.empty(nf)
    new = np.empty(nf)
    lik = np.empty(nf)
    total = 0.0
    ci = 0
    ns = starts.shape[0]
    for t in range(T):
        c = -np.inf
        for a in range(nf):
            v = LL[feats[a], t]
            lik[a] = v
            if v > c:
                c = v
        if c == -np.inf:
            return -np.inf
        for a in range(nf):
            lik[a] = math.exp(lik[a] - c)
        if ci < ns and starts[ci] == t:
            ci += 1
            for a in range(nf):
                new[a] = lik[a] / nf
        else:
            for b in range(nf):
                s = 0.0
                for a in range(nf):
                    s += alpha[a] * P[a, b]
                new[b] = s * lik[b]
        z = 0.0
        for a in range(nf):
            z += new[a]
        if not (z > 0.0):
            return -np.inf
        for a in range(nf):
            alpha[a] = new[a] / z
        total += math.log(z) + c
    return total


@nb.njit(**_JIT)
def _active(f, feats):
    n = 0
    for k in range(f.shape[0]):
        if f[k]:
            feats[n] = k
            n += 1
    return n


@nb.njit(**_JIT)
def _forward_scaled(lik, col, feats, nf, P, starts, base):
    """Forward filtering on likelihoods pre-scaled per step (``lik[t, j] = exp(LL - c_t)``);
    returns NaN when the scaled values underflow (the caller then works in the log domain)."""
    T = lik.shape[0]
    alpha = np.empty(nf)
    new = np.empty(nf)
    total = base
    ci = 0
    ns = starts.shape[0]
    for t in range(T):
        if ci < ns and starts[ci] == t:
            ci += 1
            for a in range(nf):
                new[a] = lik[t, col[feats[a]]] / nf
        else:
            for b in range(nf):
                s = 0.0
                for a in range(nf):
                    s += alpha[a] * P[a, b]
                new[b] = s * lik[t, col[feats[b]]]
        z = 0.0
        for a in range(nf):
            z += new[a]
        if not (z > 1e-250):
            return np.nan
        for a in range(nf):
            alpha[a] = new[a] / z
        total += math.log(z)
    return total


@nb.njit(**_JIT)
def sample_shared_features(LL, eta, f, counts, n_objects, movable, starts, log_u, cur_ll, ignore_likelihood):
    """Metropolis-Hastings flips of the shared features of one sequence (Fox et al. 2014, Sec. 4.1).

    For every feature k that some other object uses (``counts[k] - f[k] > 0``) propose
    ``f_ik -> 1 - f_ik``; the IBP prior gives ``p(f_ik = 1 | F_-ik) = m_-ik / N`` and the
    likelihood ratio comes from forward filtering with the mode sequence marginalised. Updates
    ``f`` and ``counts`` in place and returns the log marginal likelihood of the final state.
    The per-step likelihoods of the candidate features are exponentiated once (scaled by their
    per-step maximum); a proposal whose scaled values underflow is recomputed in the log domain.
    """
    K = f.shape[0]
    T = LL.shape[1]
    feats = np.empty(K, np.int64)
    col = np.full(K, -1, np.int64)
    nc = 0
    for k in range(K):
        if movable[k] or f[k]:
            col[k] = nc
            nc += 1
    lik = np.empty((T, max(nc, 1)))
    base = 0.0
    if not ignore_likelihood:
        for t in range(T):
            c = -np.inf
            for k in range(K):
                if col[k] >= 0 and LL[k, t] > c:
                    c = LL[k, t]
            base += c
            for k in range(K):
                if col[k] >= 0:
                    lik[t, col[k]] = math.exp(LL[k, t] - c)
    P = np.empty((K, K))
    for k in range(K):
        if not movable[k]:
            continue
        m = counts[k] - f[k]
        if m <= 0:
            continue
        f[k] = 1 - f[k]
        nf = _active(f, feats)
        if nf == 0:
            new_ll = -np.inf
        elif ignore_likelihood:
            new_ll = 0.0
        else:
            _transition(eta, feats, nf, P)
            new_ll = _forward_scaled(lik, col, feats, nf, P, starts, base)
            if np.isnan(new_ll):
                new_ll = forward_log_marginal(LL, eta, feats, nf, starts)
        f[k] = 1 - f[k]
        if f[k] == 1:   # propose turning it off
            log_r = math.log(n_objects - m) - math.log(m) + new_ll - cur_ll
        else:           # propose turning it on
            log_r = math.log(m) - math.log(n_objects - m) + new_ll - cur_ll
        if new_ll > -np.inf and log_u[k] < log_r:
            if f[k] == 1:
                f[k] = 0
                counts[k] -= 1
            else:
                f[k] = 1
                counts[k] += 1
            cur_ll = new_ll
    return cur_ll


@nb.njit(**_JIT)
def sample_mode_sequence(LL, eta, feats, nf, starts, u, z):
    """Blocked draw of one sequence's mode sequence z_{1:T} (Fox et al. 2014, Sec. 4.2).

    Backward messages ``m_{t}(z_t) = p(y_{t+1:T} | z_t)`` (scaled), then forward sampling
    ``z_t ~ pi_{z_{t-1}} * p(y_t | z_t) * m_t``. Writes feature ids into ``z``.
    """
    T = LL.shape[1]
    P = np.empty((nf, nf))
    _transition(eta, feats, nf, P)
    lik = np.empty((T, nf))
    for t in range(T):
        c = -np.inf
        for a in range(nf):
            v = LL[feats[a], t]
            lik[t, a] = v
            if v > c:
                c = v
        for a in range(nf):
            lik[t, a] = math.exp(lik[t, a] - c)
    is_start = np.zeros(T + 1, np.bool_)
    for i in range(starts.shape[0]):
        is_start[starts[i]] = True
    is_start[T] = True
    beta = np.empty((T, nf))
    for a in range(nf):
        beta[T - 1, a] = 1.0
    for t in range(T - 2, -1, -1):
        if is_start[t + 1]:
            for a in range(nf):
                beta[t, a] = 1.0
            continue
        s_all = 0.0
        for a in range(nf):
            s = 0.0
            for b in range(nf):
                s += P[a, b] * lik[t + 1, b] * beta[t + 1, b]
            beta[t, a] = s
            s_all += s
        if s_all > 0.0:
            for a in range(nf):
                beta[t, a] /= s_all
    p = np.empty(nf)
    prev = 0
    for t in range(T):
        tot = 0.0
        for a in range(nf):
            w = lik[t, a] * beta[t, a]
            if not is_start[t]:
                w *= P[prev, a]
            p[a] = w
            tot += w
        target = u[t] * tot
        acc = 0.0
        pick = nf - 1
        for a in range(nf):
            acc += p[a]
            if target < acc:
                pick = a
                break
        prev = pick
        z[t] = feats[pick]


@nb.njit(**_JIT)
def scatter_statistics(Zxy, z, n_slots, S, n):
    """Per-mode sufficient statistics ``S[k] = sum_{t: z_t = k} [x_t; y_t][x_t; y_t]^T`` and counts."""
    T, q = Zxy.shape
    for k in range(n_slots):
        n[k] = 0
        for i in range(q):
            for j in range(q):
                S[k, i, j] = 0.0
    for t in range(T):
        k = z[t]
        if k < 0:
            continue
        n[k] += 1
        for i in range(q):
            v = Zxy[t, i]
            for j in range(i, q):
                S[k, i, j] += v * Zxy[t, j]
    for k in range(n_slots):
        for i in range(q):
            for j in range(i + 1, q):
                S[k, j, i] = S[k, i, j]


@nb.njit(**_JIT)
def transition_counts(z, starts, n_slots, out):
    """``out[j, k]`` = number of j -> k transitions within chunks."""
    T = z.shape[0]
    for i in range(n_slots):
        for j in range(n_slots):
            out[i, j] = 0
    ci = 0
    ns = starts.shape[0]
    for t in range(T):
        if ci < ns and starts[ci] == t:
            ci += 1
            continue
        out[z[t - 1], z[t]] += 1


@nb.njit(cache=True, nogil=True, fastmath=True)
def gaussian_log_likelihoods(W, Zxy, logdet, d, rows, out):
    """``out[r, t] = log N(y_t; A_k x_t, Sigma_k)`` for the modes ``k = rows[r]``.

    ``W[k] = L_k^{-1} [-A_k, I]`` (d x (m + d)) whitens the residual, ``L_k L_k^T = Sigma_k``; its last
    d columns (L_k^{-1}) are lower triangular, so row i stops at column m + i.
    """
    T, q = Zxy.shape
    m = q - d
    c0 = -0.5 * d * math.log(2.0 * math.pi)
    for ri in range(rows.shape[0]):
        k = rows[ri]
        base = c0 - 0.5 * logdet[k]
        for t in range(T):
            acc = 0.0
            for i in range(d):
                s = 0.0
                for j in range(m + i + 1):
                    s += W[k, i, j] * Zxy[t, j]
                acc += s * s
            out[ri, t] = base - 0.5 * acc


# -- MNIW draws and densities for single modes (the birth / death proposals) -------------------

@nb.njit(**_JIT)
def mniw_posterior_one(Sfull, n, M, K, nu0, S0, Mn, Sxx, Sn):
    """Single-mode MNIW posterior (see :mod:`lfd_segmentation.mniw`); returns nu_n."""
    d, m = M.shape
    MK = M @ K
    for i in range(m):
        for j in range(m):
            Sxx[i, j] = Sfull[i, j] + K[i, j]
    Syx = np.empty((d, m))
    for i in range(d):
        for j in range(m):
            Syx[i, j] = Sfull[m + i, j] + MK[i, j]
    Syy = np.empty((d, d))
    MKM = MK @ M.T
    for i in range(d):
        for j in range(d):
            Syy[i, j] = Sfull[m + i, m + j] + MKM[i, j]
    Mt = np.linalg.solve(Sxx, np.ascontiguousarray(Syx.T))
    for i in range(d):
        for j in range(m):
            Mn[i, j] = Mt[j, i]
    R = Syy - Mn @ Syx.T
    for i in range(d):
        for j in range(d):
            Sn[i, j] = S0[i, j] + 0.5 * (R[i, j] + R[j, i])
    return nu0 + n


@nb.njit(**_JIT)
def mniw_sample_one(Mn, Sxx, nu, Sn, chi2, zB, zA, A, Sigma):
    """(A, Sigma) ~ MNIW: Bartlett draw of Sigma^{-1} ~ W(nu, Sn^{-1}) from the given chi-square
    (dof nu - i) and normal variates, then A = Mn + chol(Sigma) zA chol(Sxx^{-1})^T."""
    d, m = Mn.shape
    C = np.linalg.cholesky(np.linalg.inv(Sn))
    B = np.zeros((d, d))
    c = 0
    for i in range(d):
        B[i, i] = math.sqrt(chi2[i])
        for j in range(i):
            B[i, j] = zB[c]
            c += 1
    CBi = np.linalg.inv(C @ B)
    S = CBi.T @ CBi
    for i in range(d):
        for j in range(d):
            Sigma[i, j] = 0.5 * (S[i, j] + S[j, i])
    Ls = np.linalg.cholesky(Sigma)
    Lx = np.linalg.cholesky(np.linalg.inv(Sxx))
    Anew = Mn + Ls @ zA @ Lx.T
    for i in range(d):
        for j in range(m):
            A[i, j] = Anew[i, j]


@nb.njit(**_JIT)
def _logdet_pd(X):
    L = np.linalg.cholesky(X)
    s = 0.0
    for i in range(X.shape[0]):
        s += math.log(L[i, i])
    return 2.0 * s


@nb.njit(**_JIT)
def mniw_log_density_one(A, Sigma, Mn, Sxx, nu, Sn):
    """log MNIW(A, Sigma; Mn, Sxx^{-1}, nu, Sn)."""
    d, m = Mn.shape
    ld_S = _logdet_pd(Sn)
    ld_Sig = _logdet_pd(Sigma)
    ld_Sxx = _logdet_pd(Sxx)
    Si = np.linalg.inv(Sigma)
    tr = 0.0
    SnSi = Sn @ Si
    for i in range(d):
        tr += SnSi[i, i]
    mg = 0.25 * d * (d - 1) * math.log(math.pi)
    for j in range(d):
        mg += math.lgamma(0.5 * nu - 0.5 * j)
    log_iw = 0.5 * nu * ld_S - 0.5 * nu * d * math.log(2.0) - mg - 0.5 * (nu + d + 1) * ld_Sig - 0.5 * tr
    D = A - Mn
    Q = Si @ D @ Sxx @ D.T
    quad = 0.0
    for i in range(d):
        quad += Q[i, i]
    log_mn = -0.5 * d * m * math.log(2 * math.pi) + 0.5 * d * ld_Sxx - 0.5 * m * ld_Sig - 0.5 * quad
    return log_iw + log_mn


@nb.njit(**_JIT)
def whitening(A, Sigma, rows, W, logdet):
    """``W[k] = L_k^{-1} [-A_k, I]``, ``logdet[k] = log|Sigma_k|`` (``L_k L_k^T = Sigma_k``) for k in rows."""
    d, m = A.shape[1], A.shape[2]
    for r in range(rows.shape[0]):
        k = rows[r]
        L = np.linalg.cholesky(Sigma[k])
        Li = np.linalg.inv(L)
        ld = 0.0
        for i in range(d):
            ld += 2.0 * math.log(L[i, i])
        logdet[k] = ld
        for i in range(d):
            for j in range(m):
                s = 0.0
                for l in range(i + 1):
                    s += Li[i, l] * A[k, l, j]
                W[k, i, j] = -s
            for j in range(d):
                W[k, i, m + j] = Li[i, j] if j <= i else 0.0


@nb.njit(**_JIT)
def local_transition_counts(z, starts, feats, n_slots):
    """Transition counts between the sequence's own features (in the order of ``feats``)."""
    nf = feats.shape[0]
    pos = np.full(n_slots, -1, np.int64)
    for a in range(nf):
        pos[feats[a]] = a
    out = np.zeros((nf, nf))
    ci = 0
    ns = starts.shape[0]
    for t in range(z.shape[0]):
        if ci < ns and starts[ci] == t:
            ci += 1
            continue
        out[pos[z[t - 1]], pos[z[t]]] += 1.0
    return out


# -- split-merge (Hughes, Fox, Sudderth 2012): collapsed MNIW marginals and sequential allocation --

@nb.njit(**_JIT)
def mniw_log_marginal(S, n, M, K, nu, S0, logdet_K, logdet_S0, lmg_nu):
    """log p(Y | X) of the steps with statistics ``S = sum [x; y][x; y]^T`` (n steps), with the VAR
    parameters integrated out under MNIW(M, K^{-1}, nu, S0):
    ``-nd/2 log(pi) + d/2 log|K| - d/2 log|Sxx'| + nu/2 log|S0| - nu'/2 log|S'| + log G_d(nu'/2) - log G_d(nu/2)``."""
    d, m = M.shape
    Sxx = np.empty((m, m))
    Syx = np.empty((d, m))
    Syy = np.empty((d, d))
    MK = M @ K
    MKM = MK @ M.T
    for i in range(m):
        for j in range(m):
            Sxx[i, j] = S[i, j] + K[i, j]
    for i in range(d):
        for j in range(m):
            Syx[i, j] = S[m + i, j] + MK[i, j]
        for j in range(d):
            Syy[i, j] = S[m + i, m + j] + MKM[i, j]
    L = np.linalg.cholesky(Sxx)
    ld_xx = 0.0
    for i in range(m):
        ld_xx += 2.0 * math.log(L[i, i])
    # Syx Sxx^{-1} Syx^T via the Cholesky factor: V = L^{-1} Syx^T
    V = np.linalg.solve(L, np.ascontiguousarray(Syx.T))
    Sn = np.empty((d, d))
    for i in range(d):
        for j in range(d):
            s = 0.0
            for l in range(m):
                s += V[l, i] * V[l, j]
            Sn[i, j] = S0[i, j] + Syy[i, j] - s
    Ln = np.linalg.cholesky(Sn)
    ld_n = 0.0
    for i in range(d):
        ld_n += 2.0 * math.log(Ln[i, i])
    nun = nu + n
    lmg = 0.25 * d * (d - 1) * math.log(math.pi)
    for j in range(d):
        lmg += math.lgamma(0.5 * nun - 0.5 * j)
    return (-0.5 * n * d * math.log(math.pi) + 0.5 * d * logdet_K - 0.5 * d * ld_xx + 0.5 * nu * logdet_S0
            - 0.5 * nun * ld_n + lmg - lmg_nu)


@nb.njit(**_JIT)
def _predictive_init(M, K, S0, logdet_S0, nu, Sxx_inv, Mn, Sn_inv, state):
    """Sufficient state of an empty group for the rank-one predictive: Sxx^{-1} = K^{-1}, Mn = M,
    Sn^{-1} = S0^{-1}; ``state = [log|Sn|, nu_n, n]``."""
    Sxx_inv[:, :] = np.linalg.inv(K)
    Mn[:, :] = M
    Sn_inv[:, :] = np.linalg.inv(S0)
    state[0] = logdet_S0
    state[1] = nu
    state[2] = 0.0


@nb.njit(**_JIT)
def _predictive(zrow, d, m, Sxx_inv, Mn, Sn_inv, state, kx, e, se):
    """log p(y | x, group) under the group's MNIW posterior (a matrix-t), equal to
    ``mniw_log_marginal(group + step) - mniw_log_marginal(group)``: with h = x^T Sxx^{-1} x, e = y - Mn x,
    q = e^T Sn^{-1} e / (1 + h),
    ``-d/2 log(pi (1 + h)) - 1/2 log|Sn| - (nu_n + 1)/2 log(1 + q) + lgamma((nu_n + 1)/2) - lgamma((nu_n + 1 - d)/2)``.
    Leaves Sxx^{-1} x in ``kx``, e in ``e`` and Sn^{-1} e in ``se`` for :func:`_predictive_add`; returns
    (log predictive, h, e^T Sn^{-1} e)."""
    h = 0.0
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += Sxx_inv[i, j] * zrow[j]
        kx[i] = s
        h += s * zrow[i]
    for i in range(d):
        s = zrow[m + i]
        for j in range(m):
            s -= Mn[i, j] * zrow[j]
        e[i] = s
    r = 0.0
    for i in range(d):
        s = 0.0
        for j in range(d):
            s += Sn_inv[i, j] * e[j]
        se[i] = s
        r += s * e[i]
    nun = state[1]
    out = (-0.5 * d * math.log(math.pi * (1.0 + h)) - 0.5 * state[0] - 0.5 * (nun + 1.0) * math.log1p(r / (1.0 + h))
           + math.lgamma(0.5 * (nun + 1.0)) - math.lgamma(0.5 * (nun + 1.0 - d)))
    return out, h, r


@nb.njit(**_JIT)
def _predictive_add(d, m, Sxx_inv, Mn, Sn_inv, state, kx, e, se, h, r):
    """Add the step last scored by :func:`_predictive` to the group (Sherman-Morrison updates):
    Sxx'^{-1} = Sxx^{-1} - kx kx^T / (1 + h), Mn' = Mn + e kx^T / (1 + h),
    Sn' = Sn + e e^T / (1 + h) (so Sn'^{-1} = Sn^{-1} - se se^T / (1 + h + r), log|Sn'| += log(1 + r / (1 + h)))."""
    c = 1.0 / (1.0 + h)
    for i in range(m):
        for j in range(m):
            Sxx_inv[i, j] -= c * kx[i] * kx[j]
    for i in range(d):
        for j in range(m):
            Mn[i, j] += c * e[i] * kx[j]
    c2 = 1.0 / (1.0 + h + r)
    for i in range(d):
        for j in range(d):
            Sn_inv[i, j] -= c2 * se[i] * se[j]
    state[0] += math.log1p(r * c)
    state[1] += 1.0
    state[2] += 1.0


@nb.njit(**_JIT)
def sequential_allocation(Zxy, steps, prev, fixed, u, labels, M, K, nu, S0, logdet_K, logdet_S0, lmg_nu, stick,
                          propose, ignore_likelihood):
    """Allocate the steps of one motion category to two (a = 0, b = 1) in the given order.

    ``steps`` are global step indices (the two anchors first, their labels ``fixed``), ``prev[i]``
    the position in ``steps`` of step i's predecessor in its chunk (-1 if it is not in the set).
    Each step goes to a or b with probability proportional to its collapsed predictive likelihood
    ``p(y_t | x_t, steps already in the group) = ML(group + t) / ML(group)`` (the group's posterior
    is updated after every assignment, by rank-one updates: :func:`_predictive`) times ``stick``
    (or ``1 - stick``) for agreeing (disagreeing) with its predecessor. With ``propose`` the labels
    are drawn (uniforms ``u``) into ``labels``; otherwise the given ``labels`` are scored.
    Returns (log q, log ML_a, log ML_b), the marginals computed afresh from the final groups."""
    q = Zxy.shape[1]
    d, m = M.shape
    Sa = np.zeros((q, q))
    Sb = np.zeros((q, q))
    na = 0
    nb_ = 0
    Xa = np.empty((m, m))
    Xb = np.empty((m, m))
    Ma = np.empty((d, m))
    Mb = np.empty((d, m))
    Pa = np.empty((d, d))
    Pb = np.empty((d, d))
    sta = np.empty(3)
    stb = np.empty(3)
    kxa = np.empty(m)
    kxb = np.empty(m)
    ea = np.empty(d)
    eb = np.empty(d)
    sea = np.empty(d)
    seb = np.empty(d)
    if not ignore_likelihood:
        _predictive_init(M, K, S0, logdet_S0, nu, Xa, Ma, Pa, sta)
        _predictive_init(M, K, S0, logdet_S0, nu, Xb, Mb, Pb, stb)
    log_stick = math.log(stick)
    log_unstick = math.log(1.0 - stick)
    logq = 0.0
    n = steps.shape[0]
    for i in range(n):
        z = Zxy[steps[i]]
        pa = 0.0
        pb = 0.0
        ha = hb = ra = rb = 0.0
        if not ignore_likelihood:
            pa, ha, ra = _predictive(z, d, m, Xa, Ma, Pa, sta, kxa, ea, sea)
            pb, hb, rb = _predictive(z, d, m, Xb, Mb, Pb, stb, kxb, eb, seb)
        if i < 2:
            lab = fixed[i]
        else:
            if prev[i] >= 0:
                if labels[prev[i]] == 0:
                    pa += log_stick
                    pb += log_unstick
                else:
                    pa += log_unstick
                    pb += log_stick
            mx = max(pa, pb)
            wa = math.exp(pa - mx)
            wb = math.exp(pb - mx)
            p_a = wa / (wa + wb)
            if propose:
                lab = 0 if u[i] < p_a else 1
            else:
                lab = labels[i]
            if lab == 0:
                logq += math.log(max(p_a, 1e-300))
            else:
                logq += math.log(max(1.0 - p_a, 1e-300))
        labels[i] = lab
        if lab == 0:
            for r in range(q):
                for c in range(q):
                    Sa[r, c] += z[r] * z[c]
            na += 1
            if not ignore_likelihood:
                _predictive_add(d, m, Xa, Ma, Pa, sta, kxa, ea, sea, ha, ra)
        else:
            for r in range(q):
                for c in range(q):
                    Sb[r, c] += z[r] * z[c]
            nb_ += 1
            if not ignore_likelihood:
                _predictive_add(d, m, Xb, Mb, Pb, stb, kxb, eb, seb, hb, rb)
    mla = 0.0
    mlb = 0.0
    if not ignore_likelihood:
        mla = mniw_log_marginal(Sa, float(na), M, K, nu, S0, logdet_K, logdet_S0, lmg_nu)
        mlb = mniw_log_marginal(Sb, float(nb_), M, K, nu, S0, logdet_K, logdet_S0, lmg_nu)
    return logq, mla, mlb


@nb.njit(**_JIT)
def log_mode_sequence_prior(z, starts, feats, n_slots, gamma, kappa):
    """log p(z_i | F_i, gamma, kappa) with the transition weights integrated out: uniform initial
    mode over the sequence's nf features at each chunk start, and for each row j a Dirichlet-
    multinomial with parameters gamma + kappa [j = k] over the sequence's features."""
    nf = feats.shape[0]
    if nf == 0:
        return -np.inf
    n = local_transition_counts(z, starts, feats, n_slots)
    out = -starts.shape[0] * math.log(nf)
    tot = nf * gamma + kappa
    for j in range(nf):
        rs = 0.0
        for k in range(nf):
            a = gamma + (kappa if j == k else 0.0)
            if n[j, k] > 0:
                out += math.lgamma(a + n[j, k]) - math.lgamma(a)
            rs += n[j, k]
        out += math.lgamma(tot) - math.lgamma(tot + rs)
    return out


# -- small scatter / gather helpers of the transition-weight updates ---------------------------

@nb.njit(**_JIT)
def refresh_inactive(eta, idx, f, G):
    """eta[idx[a], idx[b]] = G[a, b] wherever not both idx[a] and idx[b] are features of the sequence."""
    n = idx.shape[0]
    for a in range(n):
        ka = idx[a]
        for b in range(n):
            kb = idx[b]
            if not (f[ka] and f[kb]):
                eta[ka, kb] = G[a, b]


@nb.njit(**_JIT)
def set_block(eta, feats, block):
    nf = feats.shape[0]
    for a in range(nf):
        for b in range(nf):
            eta[feats[a], feats[b]] = block[a, b]


@nb.njit(**_JIT)
def eta_log_statistics(eta, F):
    """Sums of log eta over the active blocks of every sequence: (off-diagonal sum, count, diagonal sum, count)."""
    N, K = F.shape
    s_off = 0.0
    s_diag = 0.0
    n_off = 0
    n_diag = 0
    for i in range(N):
        for j in range(K):
            if not F[i, j]:
                continue
            for k in range(K):
                if not F[i, k]:
                    continue
                v = math.log(eta[i, j, k])
                if j == k:
                    s_diag += v
                    n_diag += 1
                else:
                    s_off += v
                    n_off += 1
    return s_off, n_off, s_diag, n_diag
