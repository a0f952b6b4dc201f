"""Light-Chain agents (thesis Sec. 3.5.2): a top-level epsilon-greedy SARSA(lambda) over the
problem-space with the third-order Fourier basis, and options whose policies live in the
agent-space (fifth-order decoupled Fourier basis) and are learned off-policy by Watkins' Q(lambda)
with an option reward of 1000 on reaching the termination set (-1 per step otherwise).

Options are temporally extended actions of the top level (SMDP SARSA(lambda): an option that ran
k steps is backed up with its discounted reward sum and ``gamma^k``; its trace decays by
``gamma^k lambda``). An option can be invoked in any state, runs at least one step, and stops when
its termination set is reached, after 50 steps, or when the episode ends. While an option runs it
acts greedily in its own Q (ties broken at random). During the 100-episode gestation period
(Sec. 3.4.1) the options cannot be invoked but every option learns from every primitive step.

Everything that runs per step is compiled with numba; one call runs a whole task (its episodes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lfd_segmentation.subgoals import fourier, lightchain
from lfd_segmentation.subgoals.options import in_set

N_PRIMITIVE = 4


@dataclass(frozen=True)
class AgentParameters:
    """Step sizes etc. (thesis Sec. 3.5.2; found there by grid search per agent type)."""
    alpha: float
    gamma: float
    lam: float
    epsilon: float


NO_OPTIONS = AgentParameters(alpha=0.001, gamma=0.99, lam=0.7, epsilon=0.1)
WITH_OPTIONS = AgentParameters(alpha=0.0005, gamma=0.99, lam=0.9, epsilon=0.1)
OPTION_LEARNING = AgentParameters(alpha=0.000025, gamma=0.99, lam=0.9, epsilon=0.0)
OPTION_REWARD = 1000.0
TOP_ORDER = 3
OPTION_ORDER = 5
MAX_OPTION_STEPS = 50
MAX_EPISODE_STEPS = 5000

TOP_C = fourier.full_coefficients(TOP_ORDER, lightchain.PROBLEM_SPACE_DIM)
TOP_SCALE = fourier.learning_rate_scaling(TOP_C)
OPT_C = fourier.decoupled_coefficients(OPTION_ORDER, lightchain.AGENT_SPACE_DIM)
OPT_SCALE = fourier.learning_rate_scaling(OPT_C)


@njit(cache=True)
def _seed(seed):
    np.random.seed(seed)


@njit(cache=True)
def _argmax_random(q, n):
    best = q[0]
    for i in range(1, n):
        if q[i] > best:
            best = q[i]
    cnt = 0
    for i in range(n):
        if q[i] == best:
            cnt += 1
    r = np.random.randint(cnt)
    for i in range(n):
        if q[i] == best:
            if r == 0:
                return i
            r -= 1
    return 0


@njit(cache=True)
def _q_all(w, phi, n, out):
    F = phi.shape[0]
    for a in range(n):
        s = 0.0
        for f in range(F):
            s += w[a, f] * phi[f]
        out[a] = s


@njit(cache=True)
def _learn_options(psi, a, r_step, psi2, x2, w_opt, e_opt, opt_scale, o_alpha, o_gamma, o_lam, o_reward,
                   t_means, t_prec, t_rad, q, q2):
    """One off-policy Watkins Q(lambda) step of every option on the transition (psi, a, psi2)."""
    K = w_opt.shape[0]
    F = psi.shape[0]
    for o in range(K):
        _q_all(w_opt[o], psi, N_PRIMITIVE, q)
        qmax = q[0]
        for b in range(1, N_PRIMITIVE):
            if q[b] > qmax:
                qmax = q[b]
        if q[a] < qmax:
            for b in range(N_PRIMITIVE):
                for f in range(F):
                    e_opt[o, b, f] = 0.0
        else:
            g = o_gamma * o_lam
            for b in range(N_PRIMITIVE):
                for f in range(F):
                    e_opt[o, b, f] *= g
        for f in range(F):
            e_opt[o, a, f] += psi[f]
        term = in_set(o, x2, t_means, t_prec, t_rad)
        if term:
            target = o_reward
        else:
            _q_all(w_opt[o], psi2, N_PRIMITIVE, q2)
            m2 = q2[0]
            for b in range(1, N_PRIMITIVE):
                if q2[b] > m2:
                    m2 = q2[b]
            target = r_step + o_gamma * m2
        delta = target - q[a]
        for b in range(N_PRIMITIVE):
            for f in range(F):
                if e_opt[o, b, f] != 0.0:
                    w_opt[o, b, f] += o_alpha * opt_scale[f] * delta * e_opt[o, b, f]
        if term:
            for b in range(N_PRIMITIVE):
                for f in range(F):
                    e_opt[o, b, f] = 0.0


@njit(cache=True)
def run_task(beacons, colours, lights, n_episodes, seed,
             w_top, top_c, top_scale, alpha, gamma, lam, epsilon,
             invoke_options, learn_options, w_opt, opt_c, opt_scale, o_alpha, o_gamma, o_lam, o_reward,
             t_means, t_prec, t_rad, max_steps, max_option_steps,
             steps_out, salient_out, n_salient):
    """Run ``n_episodes`` episodes of one task, learning the top level (``w_top``, (4 + K, 256)) and,
    if ``learn_options``, the options (``w_opt``, (K, 4, 31)). ``steps_out[e]`` receives the primitive
    steps of episode e. Salient agent-space states are appended to ``salient_out`` from row
    ``n_salient`` while there is room (columns 0-5: agent-space, 6: the colour of the light of
    the beacon that became active: the ground truth of the latent option); returns the new count (which may exceed the room: the count of
    salient events). Options are invocable iff ``invoke_options``."""
    np.random.seed(seed)
    K = w_opt.shape[0]
    n_act = N_PRIMITIVE + K if invoke_options else N_PRIMITIVE
    F = top_c.shape[0]
    G = opt_c.shape[0]
    state = np.zeros(4)
    first = np.zeros(3, np.int64)
    s_top = np.zeros(4)
    phi = np.zeros(F)
    phi2 = np.zeros(F)
    e_top = np.zeros((w_top.shape[0], F))
    e_opt = np.zeros((max(K, 1), N_PRIMITIVE, G))
    x_as2 = np.zeros(6)
    s_as = np.zeros(6)
    psi = np.zeros(G)
    psi2 = np.zeros(G)
    q = np.zeros(n_act)
    qo = np.zeros(N_PRIMITIVE)
    qo2 = np.zeros(N_PRIMITIVE)
    cap = salient_out.shape[0]
    for ep in range(n_episodes):
        lightchain.reset(state, first)
        e_top[:, :] = 0.0
        e_opt[:, :, :] = 0.0
        lightchain.problem_space_scaled(state, s_top)
        fourier.features_xy_flags(TOP_ORDER, s_top, phi)
        # choose
        if np.random.random() < epsilon:
            a = np.random.randint(n_act)
        else:
            _q_all(w_top, phi, n_act, q)
            a = _argmax_random(q, n_act)
        steps = 0
        while True:
            # execute a (primitive or option) -> R, k, done
            R = 0.0
            disc = 1.0
            k = 0
            done = False
            while True:
                if a < N_PRIMITIVE:
                    prim = a
                else:
                    lightchain.agent_space_scaled(state[0], state[1], lights, s_as)
                    fourier.features(opt_c, s_as, psi)
                    _q_all(w_opt[a - N_PRIMITIVE], psi, N_PRIMITIVE, qo)
                    prim = _argmax_random(qo, N_PRIMITIVE)
                if learn_options and K > 0:
                    lightchain.agent_space_scaled(state[0], state[1], lights, s_as)
                    fourier.features(opt_c, s_as, psi)
                r, done, salient = lightchain.step(state, prim, beacons, first)
                steps += 1
                k += 1
                R += disc * r
                disc *= gamma
                lightchain.agent_space(state[0], state[1], lights, x_as2)
                if salient >= 0:
                    if n_salient < cap:
                        for j in range(6):
                            salient_out[n_salient, j] = x_as2[j]
                        salient_out[n_salient, 6] = colours[salient]
                    n_salient += 1
                if learn_options and K > 0:
                    lightchain.agent_space_scaled(state[0], state[1], lights, s_as)
                    fourier.features(opt_c, s_as, psi2)
                    _learn_options(psi, prim, lightchain.STEP_REWARD, psi2, x_as2, w_opt, e_opt, opt_scale,
                                   o_alpha, o_gamma, o_lam, o_reward, t_means, t_prec, t_rad, qo, qo2)
                if a < N_PRIMITIVE or done or steps >= max_steps or k >= max_option_steps:
                    break
                if in_set(a - N_PRIMITIVE, x_as2, t_means, t_prec, t_rad):
                    break
            # SMDP SARSA(lambda) backup
            for f in range(F):
                e_top[a, f] += phi[f]
            _q_all(w_top, phi, n_act, q)
            q_sa = q[a]
            if done or steps >= max_steps:
                delta = R - q_sa
                if not done:  # truncated: bootstrap from the state reached
                    lightchain.problem_space_scaled(state, s_top)
                    fourier.features_xy_flags(TOP_ORDER, s_top, phi2)
                    _q_all(w_top, phi2, n_act, q)
                    delta = R + disc * q[_argmax_random(q, n_act)] - q_sa
                for b in range(n_act):
                    for f in range(F):
                        if e_top[b, f] != 0.0:
                            w_top[b, f] += alpha * top_scale[f] * delta * e_top[b, f]
                break
            lightchain.problem_space_scaled(state, s_top)
            fourier.features_xy_flags(TOP_ORDER, s_top, phi2)
            _q_all(w_top, phi2, n_act, q)
            if np.random.random() < epsilon:
                a2 = np.random.randint(n_act)
            else:
                a2 = _argmax_random(q, n_act)
            delta = R + disc * q[a2] - q_sa
            g = disc * lam
            for b in range(n_act):
                for f in range(F):
                    if e_top[b, f] != 0.0:
                        w_top[b, f] += alpha * top_scale[f] * delta * e_top[b, f]
                        e_top[b, f] *= g
            for f in range(F):
                phi[f] = phi2[f]
            a = a2
        steps_out[ep] = steps
    return n_salient


def new_top_weights(n_options: int) -> np.ndarray:
    return np.zeros((N_PRIMITIVE + n_options, TOP_C.shape[0]))


def new_option_weights(n_options: int) -> np.ndarray:
    return np.zeros((n_options, N_PRIMITIVE, OPT_C.shape[0]))


_EMPTY_SETS = (np.zeros((0, 6)), np.zeros((0, 6, 6)), np.zeros(0))


def run(task: lightchain.LightChainTask, episodes: int, seed: int, params: AgentParameters, w_top: np.ndarray,
        w_opt: np.ndarray | None = None, sets=None, invoke_options: bool = False, learn_options: bool = False,
        salient_out: np.ndarray | None = None, n_salient: int = 0, max_steps: int = MAX_EPISODE_STEPS,
        max_option_steps: int = MAX_OPTION_STEPS, option_params: AgentParameters = OPTION_LEARNING,
        option_reward: float = OPTION_REWARD):
    """Python entry to :func:`run_task`. Returns (steps per episode, salient count)."""
    if w_opt is None:
        w_opt = new_option_weights(0)
    K = w_opt.shape[0]
    if sets is None:
        means, prec, rad = _EMPTY_SETS
    else:
        means, prec, rad = sets.means, sets.precisions, sets.radii
    if means.shape[0] != K:
        raise ValueError(f"{K} option policies but {means.shape[0]} termination sets")
    if invoke_options and w_top.shape[0] != N_PRIMITIVE + K:
        raise ValueError(f"top-level weights have {w_top.shape[0]} actions, need {N_PRIMITIVE + K}")
    if salient_out is None:
        salient_out = np.zeros((0, 7))
    steps = np.zeros(episodes, np.int64)
    n = run_task(task.beacons, task.colours, task.lights, int(episodes), int(seed) % (2 ** 31),
                 w_top, TOP_C, TOP_SCALE, params.alpha, params.gamma, params.lam, params.epsilon,
                 bool(invoke_options), bool(learn_options), w_opt, OPT_C, OPT_SCALE,
                 option_params.alpha, option_params.gamma, option_params.lam, float(option_reward),
                 np.ascontiguousarray(means, float), np.ascontiguousarray(prec, float), np.ascontiguousarray(rad, float),
                 int(max_steps), int(max_option_steps), steps, salient_out, int(n_salient))
    return steps, int(n)


@njit(cache=True)
def _option_success(w_opt, opt_c, t_means, t_prec, t_rad, n_trials, max_option_steps, seed, out):
    """For every option: the fraction of trials (a random task and start) in which its greedy
    policy reaches its own termination set within ``max_option_steps`` steps."""
    np.random.seed(seed)
    K = w_opt.shape[0]
    G = opt_c.shape[0]
    state = np.zeros(4)
    first = np.zeros(3, np.int64)
    beacons = np.zeros((3, 2))
    lights = np.zeros((3, 2))
    x = np.zeros(6)
    s = np.zeros(6)
    psi = np.zeros(G)
    q = np.zeros(N_PRIMITIVE)
    for o in range(K):
        ok = 0
        for t in range(n_trials):
            for j in range(3):
                beacons[j, 0] = np.random.random() * lightchain.ROOM
                beacons[j, 1] = np.random.random() * lightchain.ROOM
            perm = np.random.permutation(3)
            for j in range(3):
                lights[perm[j], 0] = beacons[j, 0]
                lights[perm[j], 1] = beacons[j, 1]
            lightchain.reset(state, first)
            for k in range(max_option_steps):
                lightchain.agent_space_scaled(state[0], state[1], lights, s)
                fourier.features(opt_c, s, psi)
                _q_all(w_opt[o], psi, N_PRIMITIVE, q)
                lightchain.step(state, _argmax_random(q, N_PRIMITIVE), beacons, first)
                lightchain.agent_space(state[0], state[1], lights, x)
                if in_set(o, x, t_means, t_prec, t_rad):
                    ok += 1
                    break
        out[o] = ok / n_trials


def option_success(w_opt: np.ndarray, sets, trials: int = 500, seed: int = 0,
                   max_option_steps: int = MAX_OPTION_STEPS) -> np.ndarray:
    """Per option, the fraction of random (task, start) trials its frozen policy terminates in time."""
    out = np.zeros(w_opt.shape[0])
    _option_success(w_opt, OPT_C, np.ascontiguousarray(sets.means, float), np.ascontiguousarray(sets.precisions, float),
                    np.ascontiguousarray(sets.radii, float), int(trials), int(max_option_steps), int(seed) % (2 ** 31), out)
    return out
