"""Discrete Cartesian DMPs: position, unit-quaternion orientation and gripper (thesis Ch. 4.2.2).

Transformation and canonical systems (thesis eqs. 4.1-4.3), per position / gripper dimension::

    tau * dv/dt = K (g - x) - D v - K (g - x0) s + K f(s)          (4.1)
    tau * dx/dt = v                                                 (4.2)
    tau * ds/dt = -alpha s,   s(0) = 1                              (4.3)
    f(s) = sum_i w_i psi_i(s) s                                     (4.4)

Orientation follows the same system on the unit-quaternion manifold (Ude, Nemec, Petric,
Morimoto 2014), with the rotation vector ``e(q) = 2 log(g * conj(q))`` in place of ``g - x``,
angular velocity ``omega = eta / tau``::

    tau * deta/dt = K e(q) - D eta - K e(q0) s + K f_q(s),    tau * dq/dt = 1/2 eta * q

integrated as ``q <- exp(dt/(2 tau) eta) * q``: the product of unit quaternions stays a unit
quaternion, and every step is a rotation of less than 90 degrees, so consecutive samples never
change hemisphere (their dot product is ``cos(|omega| dt / 2) > 0``).

Learning (LfD, thesis Ch. 4.2.2). Rearranging 4.1 with ``v = tau dx/dt`` gives the forcing-term
target consistently (the printed 4.5 divides by ``g - x0``, which is undefined for a dimension
that does not move and is not the form 4.1 integrates)::

    f_target(s(t)) = (tau^2 x''(t) + D tau x'(t)) / K - (g - x(t)) + (g - x0) s(t)

and likewise with ``omega, omega'`` and ``e(q(t))`` for orientation. ``g`` is the demonstration's
final state and ``tau`` is chosen so that the phase has decayed to 5% (95% convergence) at the
demonstration's end ``T``: ``s(T) = exp(-alpha T / tau) = 0.05``, i.e. ``tau = alpha T / ln 20``
(with the default ``alpha = ln 20``, ``tau = T``). The weights are the linear least-squares
solution (normal equations) over a dense grid of target samples.

Derivatives of 10 Hz exemplars (typically 15-60 samples). Recorded demonstrations arrive
smoothed: the demo recorder (lfd_sim_bridge.recording) applies a Savitzky-Golay filter
(quadratic, 5 samples) to the 10 Hz series. The fit therefore, by default, does not smooth again
(a second pass rounds off short features such as the corners of drawn strokes; on the shipped
recordings it raised the worst reproduction error of 2.5 s windows from 0.6% to 2.6% of their
extent). For raw data, ``smoothing_window=5`` applies the same filter (quadratic, 5-sample
window = 0.5 s at 10 Hz, skipped below 5 samples), pinned back to the recorded start and end
(a linear correction). The samples are then interpolated by a C2 cubic spline (not-a-knot; the
quadratic through them for three samples) onto a 100 Hz grid, and velocities and accelerations
are taken by second-order central finite differences on that grid (``numpy.gradient``).
Orientation is handled in the rotation-vector chart at the goal, ``e(t) = 2 log(g * conj(q(t)))``
(continuous for a sign-continuous sequence): smoothed and interpolated there, mapped back to
quaternions, and the angular velocity is the central finite difference
``2 log(q_{k+1} * conj(q_{k-1})) / (2 h)``. The initial velocity of the dense trajectory is kept
as ``demo_start_velocity`` (linear, angular) and ``demo_start_gripper_velocity`` (the gripper
opening's rate, m/s): the start state that reproduces the exemplar. The gripper is one of the
transformation systems like any position dimension (eq. 4.1), so an exemplar cut while the gripper
still closes (a carry that begins as the grasp's last sample is taken) and planned with the gripper
at rest differs from it by the same damped transient: the planned opening first rises by about
``0.37 v0 tau / sqrt(K)`` over the exemplar's, i.e. the gripper opens. After the demonstration's
end the exemplar is continued at rest at its goal for another ``T / 2`` (the phase decays from
5% to about 1%), so the forcing term is fitted, not extrapolated, while the system settles.

Basis functions are functions of the phase through the normalized log-phase
``u(s) = -ln(s) / ln(20)`` (0 at the start, 1 at the demonstration's end, 1.5 at the end of the
rest continuation): Fourier (thesis, after Konidaris et al. 2011) ``psi_i = cos(pi i u / 1.5)``,
``i = 0..N-1``, as in the thesis' own dmp package, which evaluates its Fourier basis at scaled
time for the same reason (the phase crowds the end of the motion into a small interval of s);
or normalized Gaussian radial basis functions with centres equally spaced in u (equivalently,
exponentially spaced in s). Since u is proportional to time, a fixed number of bases spreads
thinner over a longer demonstration; by default the number is ``max(30, 6 per second of the
demonstration)``, so the basis resolves the same detail in every exemplar (Fourier: the highest
frequency ``(N - 1) / (3 T)`` is then about 2 Hz, under the 10 Hz recording's 5 Hz Nyquist limit).
Measured on a 8.8 s whiteboard exemplar (a transfer, then an X of 1 s strokes): 30 bases left 2.4
mm of error in the strokes' height, 53 bases 1.0 mm.

Multi-turn rotations (the twist chart). The goal chart above holds a rotation of less than a
full turn, and a plan takes the shortest way to a new goal (``|e(q0)| <= pi``): a demonstration
that turns the wrist by more than a quarter turn in one segment (a half turn's new goal may lie
past 180 deg; screwing a leg in with the grasp
held, thesis Ch. 5.4.1: "the continuous twisting required to screw a piece in") would be replayed
turning the short way, or not at all. Such a demonstration (its summed body-frame rotation
``sum_k 2 log(conj(q_{k-1}) q_k)`` longer than pi / 2) is learned in a chart relative to its start
instead: with the twist axis ``a`` (that sum's direction, in the start's body frame), the
relative rotation ``r(t) = conj(q0) q(t)`` is split into swing and twist, ``r = s * exp(phi a / 2)``
with the swing's axis perpendicular to ``a`` (the swing-twist decomposition), the twist angle
``phi(t)`` unwrapped continuously along time (so it may exceed pi: four turns are
``phi = 8 pi``) and the swing log-mapped, ``sigma = 2 log(s)`` (``|sigma| < pi``, small for a turn
about a steady axis). The chart coordinate ``c = sigma + phi a`` (in R^3, 0 at the start) then
follows eqs. 4.1-4.4 as a position does. Unlike the rotation vector alone, unwrapped, whose
direction is undetermined at every full turn, this chart is regular at every twist angle. At
planning, the new goal's twist angle is taken from the coordinate frame's goal orientation and
the number of turns from the demonstration: of the angles ``phi' + 2 pi k`` that give the goal's
twist relative to the new start, the one nearest the demonstrated twist. A demonstration whose
rotation is shorter than pi / 2 keeps the goal chart and is unchanged. Orientation DMPs with a
quaternion error and their goal charts: Ude, Nemec, Petric, Morimoto 2014 (ICRA, "Orientation
in Cartesian space dynamic movement primitives"); Pastor, Righetti, Kalakrishnan, Schaal 2011
(Humanoids, "Online movement adaptation based on previous sensor experiences"); the chart
relative to the start and the unwrapped twist are this module's, for the screwing.

Planning: from a start state (pose, velocity, gripper) towards a goal, at ``dt`` (0.1 s) output
resolution with 1 ms integration steps (semi-implicit Euler), until the state is within the
goal thresholds (position, orientation angle, gripper) once the nominal duration has passed, or
a time limit; ``at_goal`` says which.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lfd_data.geometry import (quat_angle, quat_conjugate, quat_exp, quat_log, quat_make_continuous, quat_multiply,
                               quat_rotate)
from lfd_data.model import DataError
from numba import njit
from scipy.interpolate import CubicSpline
from scipy.signal import savgol_filter

DMP_FORMAT = "lfd.cartesian_dmp"
DMP_VERSION = 2                  # 2: adds the twist chart (written only for multi-turn DMPs)
LN20 = math.log(20.0)
DEFAULT_ALPHA = LN20             # with this alpha, tau equals the demonstration's duration
DEFAULT_K = 100.0                # spring constant; D = 2 sqrt(K) (critical damping)
DEFAULT_NUM_BASES = {"fourier": 30, "rbf": 30}   # at least this many ...
BASES_PER_SECOND = 6.0                           # ... and this many per second of demonstration
BASES = ("fourier", "rbf")
U_END = 1.5                      # normalized log-phase at the end of the rest continuation
FORCING_DIMENSIONS = 7           # x y z, rotation vector (3), gripper
DENSE_RATE_HZ = 100.0
INTEGRATION_STEP = 0.001         # seconds
SMOOTHING_WINDOW = 0             # samples; 0: none (recordings arrive smoothed), 5 for raw 10 Hz data
MIN_SAMPLES = 3
DEFAULT_ANGLE_THRESHOLD = math.radians(2.0)
DEFAULT_GRIPPER_THRESHOLD = 0.002
# rad: a longer demonstrated rotation is learned in the twist chart and keeps its direction: a
# half turn (the screwing's, ~180 deg) from another demonstration's goal lands either side of
# 180 deg, and the goal chart took the short way, unscrewing, in 42 % of the table assembly's
# half turns (benchmarks/table_assembly_screw_loop.py, issue 13)
MULTI_TURN_ANGLE = math.pi / 2


@dataclass
class DmpPlanResult:
    """A DMP plan. ``times`` start at 0 (the start state); poses are unit quaternions, sign-continuous."""

    times: np.ndarray               # (N,) seconds from the plan's start
    poses: np.ndarray               # (N, 7) x y z qx qy qz qw (torso frame)
    velocities: np.ndarray          # (N, 6) linear (m/s) and angular (rad/s, torso frame) velocity
    grippers: np.ndarray            # (N,) gripper opening (m)
    at_goal: bool                   # within the goal thresholds at the last point
    gripper_velocities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    position_error: float = float("nan")     # at the last point (m)
    orientation_error: float = float("nan")  # at the last point (rad)
    gripper_error: float = float("nan")      # at the last point (m)
    tau: float = float("nan")
    dt: float = float("nan")


def basis_functions(basis: str, num_bases: int, u: np.ndarray) -> np.ndarray:
    """psi_i(u) for the normalized log-phase ``u`` (M,) -> (M, num_bases); u is clamped to [0, U_END]."""
    u = np.clip(np.asarray(u, float), 0.0, U_END)[:, None]
    i = np.arange(num_bases)[None, :]
    if basis == "fourier":
        return np.cos(np.pi * i * u / U_END)
    if basis == "rbf":
        centres = np.linspace(0.0, U_END, num_bases)[None, :]
        width = U_END / max(num_bases - 1, 1)
        phi = np.exp(-0.5 * ((u - centres) / width) ** 2)
        return phi / np.sum(phi, axis=1, keepdims=True)
    raise DataError(f"unknown basis {basis!r} (expected one of {BASES})")


def phase(t: np.ndarray, tau: float, alpha: float) -> np.ndarray:
    """Canonical system (4.3) integrated: s(t) = exp(-alpha t / tau)."""
    return np.exp(-alpha * np.asarray(t, float) / tau)


def log_phase(s: np.ndarray) -> np.ndarray:
    """Normalized log-phase u(s) = -ln(s) / ln(20): 0 at the start, 1 when s = 0.05."""
    return -np.log(np.asarray(s, float)) / LN20


def _rotvec_to_goal(goal_q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """e = 2 log(g * conj(q)) (rotation vector taking q to g), continuous along a sign-continuous q."""
    r = quat_multiply(goal_q, quat_conjugate(q))
    r = quat_make_continuous(np.atleast_2d(r))
    if r[-1, 3] < 0:  # the chart is centred at the goal: r = identity there
        r = -r
    return 2.0 * quat_log(r)


def _summed_rotation(quats: np.ndarray) -> np.ndarray:
    """sum_k 2 log(conj(q_{k-1}) q_k): the demonstration's rotation, summed in the body frame (3,)."""
    if len(quats) < 2:
        return np.zeros(3)
    rel = quat_multiply(quat_conjugate(quats[:-1]), quats[1:])
    rel = np.where(rel[:, 3:4] < 0, -rel, rel)
    return np.sum(2.0 * quat_log(rel), axis=0)


def _twist_angle(r: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The twist angle of rotation(s) r about ``axis`` (swing-twist), in (-pi, pi] (rotation, not quaternion)."""
    r = np.atleast_2d(r)
    phi = 2.0 * np.arctan2(r[:, :3] @ axis, r[:, 3])
    return np.mod(phi + np.pi, 2.0 * np.pi) - np.pi


def _swing(r: np.ndarray, axis: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """sigma = 2 log(s) of the swing s = r * conj(exp(phi axis / 2)), hemisphere w >= 0: (N, 3), perpendicular to axis."""
    r = np.atleast_2d(r)
    twist = quat_exp(0.5 * np.asarray(phi, float).reshape(-1, 1) * axis[None, :])
    sw = quat_multiply(r, quat_conjugate(twist))
    sw = np.where(sw[:, 3:4] < 0, -sw, sw)
    sigma = 2.0 * quat_log(sw)
    return sigma - (sigma @ axis)[:, None] * axis[None, :]   # remove rounding along the axis


def _twist_chart(q0: np.ndarray, quats: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Twist-chart coordinates c = sigma + phi a of a sign-continuous quaternion sequence relative to q0 (N, 3).

    The twist angle is unwrapped along the sequence (consecutive samples less than pi apart in twist)."""
    r = quat_multiply(quat_conjugate(q0)[None, :], quats)
    phi = np.unwrap(_twist_angle(r, axis))
    phi -= 2.0 * np.pi * np.round(phi[0] / (2.0 * np.pi))     # 0 at q0
    return _swing(r, axis, phi) + phi[:, None] * axis[None, :]


def _twist_chart_inverse(q0: np.ndarray, c: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """q = q0 * exp(sigma / 2) * exp(phi a / 2) for chart coordinates c (N, 3) -> (N, 4), sign-continuous."""
    c = np.atleast_2d(c)
    phi = c @ axis
    sigma = c - phi[:, None] * axis[None, :]
    q = quat_multiply(quat_multiply(np.broadcast_to(q0, (len(c), 4)), quat_exp(0.5 * sigma)),
                      quat_exp(0.5 * phi[:, None] * axis[None, :]))
    return quat_make_continuous(q)


def _right_jacobian(sigma: np.ndarray) -> np.ndarray:
    """Right Jacobian of SO(3)'s exponential map at rotation vectors sigma (N, 3) -> (N, 3, 3)."""
    th = np.linalg.norm(sigma, axis=1)
    k = np.zeros((len(sigma), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -sigma[:, 2], sigma[:, 1], -sigma[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = sigma[:, 2], -sigma[:, 1], sigma[:, 0]
    small = th < 1e-6
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0, (ts - np.sin(ts)) / ts**3)
    return np.eye(3)[None] - a[:, None, None] * k + b[:, None, None] * (k @ k)


def _twist_angular_velocity(q: np.ndarray, c: np.ndarray, c_dot: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """World-frame angular velocity (N, 3) of q = q0 exp(sigma/2) exp(phi a/2) moving with dc/dt."""
    phi = c @ axis
    sigma = c - phi[:, None] * axis[None, :]
    phi_dot = c_dot @ axis
    sigma_dot = c_dot - phi_dot[:, None] * axis[None, :]
    w_swing = np.einsum("nij,nj->ni", _right_jacobian(sigma), sigma_dot)      # body frame of q0 * s
    twist = quat_exp(0.5 * phi[:, None] * axis[None, :])
    w_body = quat_rotate(quat_conjugate(twist), w_swing) + phi_dot[:, None] * axis[None, :]
    return quat_rotate(q, w_body)


def _check_pose_array(poses: np.ndarray, what: str) -> np.ndarray:
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise DataError(f"{what}: poses must be (T, 7) x y z qx qy qz qw, got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        bad = int(np.argwhere(~np.isfinite(poses))[0][0])
        raise DataError(f"{what}: poses have NaN or inf (first at sample {bad})")
    n = np.linalg.norm(poses[:, 3:], axis=1)
    if np.any(np.abs(n - 1.0) > 0.05):
        k = int(np.argmax(np.abs(n - 1.0)))
        raise DataError(f"{what}: quaternion at sample {k} is not unit (norm {n[k]:.4f})")
    out = poses.copy()
    out[:, 3:] /= n[:, None]
    return out


def _check_pose(p, what: str) -> np.ndarray:
    p = np.asarray(p, float)
    if p.shape != (7,):
        raise DataError(f"{what} must be 7 numbers (x y z qx qy qz qw), got shape {p.shape}")
    return _check_pose_array(p[None], what)[0]


def _least_squares(design: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Linear least squares ``argmin_w |design w - targets|^2`` via the normal equations.

    The Gram matrix is formed with einsum (no multithreaded BLAS: on a busy machine OpenBLAS'
    threads made ``lstsq`` 10-50x slower than this) and solved with a negligible ridge
    (1e-10 of its mean diagonal) that only guards against exactly collinear bases.
    """
    gram = np.einsum("ki,kj->ij", design, design)
    rhs = np.einsum("ki,kj->ij", design, targets)
    ridge = 1e-10 * float(np.trace(gram)) / len(gram)
    return np.linalg.solve(gram + ridge * np.eye(len(gram)), rhs)


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay smoothing (quadratic) per column, pinned to the first and last samples."""
    T = len(y)
    w = min(window, T if T % 2 else T - 1)
    if w < 5:
        return y.copy()
    ys = savgol_filter(y, w, 2, axis=0, mode="interp")
    a = np.linspace(0.0, 1.0, T)[:, None]
    return ys + (1 - a) * (y[0] - ys[0]) + a * (y[-1] - ys[-1])


class CartesianDmp:
    """A learned discrete DMP over end-effector position, orientation (unit quaternion) and gripper."""

    def __init__(self, basis: str, num_bases: int, k_gain: float, d_gain: float, alpha: float, tau: float,
                 weights: np.ndarray, start_pose: np.ndarray, goal_pose: np.ndarray, start_gripper: float,
                 goal_gripper: float, demo_duration: float, demo_start_velocity=None, twist_axis=None,
                 twist_angle: float = 0.0, demo_start_gripper_velocity: float = 0.0) -> None:
        if basis not in BASES:
            raise DataError(f"unknown basis {basis!r} (expected one of {BASES})")
        self.basis = basis
        self.num_bases = int(num_bases)
        self.k_gain, self.d_gain, self.alpha, self.tau = float(k_gain), float(d_gain), float(alpha), float(tau)
        self.weights = np.asarray(weights, float).reshape(FORCING_DIMENSIONS, self.num_bases)
        self.start_pose = np.asarray(start_pose, float).reshape(7)
        self.goal_pose = np.asarray(goal_pose, float).reshape(7)
        self.start_gripper, self.goal_gripper = float(start_gripper), float(goal_gripper)
        self.demo_duration = float(demo_duration)
        # The demonstration's initial velocity (linear, angular) as the fit estimated it from the
        # smoothed data, and the gripper opening's (m/s): the start state that reproduces the exemplar
        # (DmpParameters.demo_start_velocity, .demo_start_gripper_velocity).
        self.demo_start_velocity = np.zeros(6) if demo_start_velocity is None else \
            np.asarray(demo_start_velocity, float).reshape(6)
        self.demo_start_gripper_velocity = float(demo_start_gripper_velocity or 0.0)
        # The twist chart (module docstring): None for the goal chart; else the unit twist axis in
        # the start's body frame and the demonstrated twist angle phi_T (rad, may exceed pi).
        self.twist_axis = None
        self.twist_angle = 0.0
        if twist_axis is not None:
            a = np.asarray(twist_axis, float).reshape(3)
            na = float(np.linalg.norm(a))
            if not (math.isfinite(na) and abs(na - 1.0) < 1e-6 and math.isfinite(float(twist_angle))):
                raise DataError(f"DMP twist axis must be a unit vector and its angle finite, got {a.tolist()}, {twist_angle}")
            self.twist_axis, self.twist_angle = a / na, float(twist_angle)
        for name, v in (("k_gain", self.k_gain), ("d_gain", self.d_gain), ("alpha", self.alpha), ("tau", self.tau)):
            if not (math.isfinite(v) and v > 0):
                raise DataError(f"DMP parameter {name} must be positive, got {v}")
        if not (np.all(np.isfinite(self.weights)) and np.all(np.isfinite(self.start_pose))
                and np.all(np.isfinite(self.goal_pose)) and np.all(np.isfinite(self.demo_start_velocity))
                and math.isfinite(self.demo_start_gripper_velocity)):
            raise DataError("DMP parameters contain NaN or inf")

    # -- learning -------------------------------------------------------------------------------
    @classmethod
    def fit(cls, times, poses, grippers=None, basis: str = "fourier", num_bases: int | None = None,
            k_gain: float = DEFAULT_K, d_gain: float | None = None, alpha: float = DEFAULT_ALPHA,
            smoothing_window: int = SMOOTHING_WINDOW, name: str = "demonstration") -> "CartesianDmp":
        """Learn from one demonstrated trajectory (thesis Ch. 4.2.2); see the module docstring.

        ``times`` (T,) strictly increasing seconds, ``poses`` (T, 7), ``grippers`` (T,) or None
        (held at 0). Raises :class:`lfd_data.DataError` (naming ``name``) on bad input.
        """
        if basis not in BASES:
            raise DataError(f"{name}: unknown basis {basis!r} (expected one of {BASES})")
        if not num_bases:
            span = np.asarray(times, float).reshape(-1)
            duration = float(span[-1] - span[0]) if span.size > 1 and np.all(np.isfinite(span[[0, -1]])) else 0.0
            num_bases = max(DEFAULT_NUM_BASES[basis], int(math.ceil(BASES_PER_SECOND * duration)))
        num_bases = int(num_bases)
        if num_bases < 1:
            raise DataError(f"{name}: num_bases must be at least 1")
        k_gain = float(k_gain)
        if not (math.isfinite(k_gain) and k_gain > 0):
            raise DataError(f"{name}: k_gain must be positive, got {k_gain}")
        d_gain = 2.0 * math.sqrt(k_gain) if d_gain is None else float(d_gain)
        times = np.asarray(times, float).reshape(-1)
        T = len(times)
        if T < MIN_SAMPLES:
            raise DataError(f"{name}: {T} samples; a DMP needs at least {MIN_SAMPLES}")
        poses = _check_pose_array(poses, name)
        if len(poses) != T:
            raise DataError(f"{name}: {len(poses)} poses for {T} times")
        grippers = np.zeros(T) if grippers is None or len(grippers) == 0 else np.asarray(grippers, float).reshape(-1)
        if len(grippers) != T:
            raise DataError(f"{name}: {len(grippers)} gripper values for {T} times")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(grippers))):
            raise DataError(f"{name}: times or grippers have NaN or inf")
        if not np.all(np.diff(times) > 0):
            raise DataError(f"{name}: times are not strictly increasing")
        t = times - times[0]
        duration = float(t[-1])
        tau = alpha * duration / LN20

        quats = quat_make_continuous(poses[:, 3:])
        goal_q = quats[-1]
        summed = _summed_rotation(quats)
        twist_axis = None
        if float(np.linalg.norm(summed)) > MULTI_TURN_ANGLE:   # the twist chart (module docstring)
            twist_axis = summed / float(np.linalg.norm(summed))
            e_raw = _twist_chart(quats[0], quats, twist_axis)
        else:
            e_raw = _rotvec_to_goal(goal_q, quats)
        dt_med = float(np.median(np.diff(t)))
        uniform = np.max(np.abs(np.diff(t) - dt_med)) <= 0.25 * dt_med
        raw = np.hstack([poses[:, :3], e_raw, grippers[:, None]])       # (T, 7)
        smooth = _smooth(raw, smoothing_window) if uniform else raw.copy()

        # Dense grid over the demonstration plus the rest continuation at the goal.
        h = 1.0 / DENSE_RATE_HZ
        n_demo = max(int(round(duration / h)), 2)
        td = np.linspace(0.0, duration, n_demo + 1)
        if T >= 4:
            yd = CubicSpline(t, smooth, axis=0, bc_type="not-a-knot")(td)
        else:  # three samples: the quadratic through them
            yd = np.stack([np.polyval(np.polyfit(t, smooth[:, j], 2), td) for j in range(7)], 1)
        n_rest = int(round((U_END - 1.0) * duration / h))
        t_all = np.concatenate([td, duration + h * np.arange(1, n_rest + 1)])
        y_all = np.vstack([yd, np.tile(raw[-1], (n_rest, 1))])
        y_all[n_demo] = raw[-1]

        # Velocities / accelerations by central finite differences on the dense grid.
        vel = np.gradient(y_all, t_all, axis=0, edge_order=2)
        acc = np.gradient(vel, t_all, axis=0, edge_order=2)
        if twist_axis is None:
            q_all = quat_multiply(quat_exp(-0.5 * y_all[:, 3:6]), goal_q)   # q = exp(-e/2) * g
            q_all = quat_make_continuous(q_all)
            omega = np.zeros((len(q_all), 3))
            rel = quat_make_continuous(quat_multiply(q_all[2:], quat_conjugate(q_all[:-2])))
            omega[1:-1] = 2.0 * quat_log(rel) / (t_all[2:] - t_all[:-2])[:, None]
            omega[0] = 2.0 * quat_log(quat_multiply(q_all[1], quat_conjugate(q_all[0]))) / (t_all[1] - t_all[0])
            omega[-1] = 2.0 * quat_log(quat_multiply(q_all[-1], quat_conjugate(q_all[-2]))) / (t_all[-1] - t_all[-2])
            vel[:, 3:6] = omega
            acc[:, 3:6] = np.gradient(omega, t_all, axis=0, edge_order=2)
        else:  # the twist chart's coordinates move like a position; the start's angular velocity in the torso frame
            omega = _twist_angular_velocity(quats[:1], y_all[:1, 3:6], vel[:1, 3:6], twist_axis)
        vel[n_demo + 1:] = 0.0
        acc[n_demo + 2:] = 0.0

        s = phase(t_all, tau, alpha)
        # "g - x" per dimension: the goal minus the state for position, gripper and the twist chart;
        # in the goal chart the rotation vector e(q) = 2 log(g * conj(q)), the chart coordinate itself.
        err = raw[-1] - y_all
        err0 = raw[-1] - raw[0]
        if twist_axis is None:
            err[:, 3:6] = y_all[:, 3:6]
            err0[3:6] = e_raw[0]
        f_target = (tau**2 * acc + d_gain * tau * vel) / k_gain - err + err0 * s[:, None]
        design = basis_functions(basis, num_bases, log_phase(s)) * s[:, None]
        weights = _least_squares(design, f_target)
        start_pose = np.concatenate([poses[0, :3], quats[0]])
        goal_pose = np.concatenate([poses[-1, :3], goal_q])
        return cls(basis, num_bases, k_gain, d_gain, alpha, tau, weights.T, start_pose, goal_pose,
                   float(grippers[0]), float(grippers[-1]), duration, np.concatenate([vel[0, :3], omega[0]]),
                   twist_axis=twist_axis, twist_angle=float(raw[-1, 3:6] @ twist_axis) if twist_axis is not None else 0.0,
                   demo_start_gripper_velocity=float(vel[0, 6]))

    # -- forcing term -----------------------------------------------------------------------------
    def forcing(self, s: np.ndarray) -> np.ndarray:
        """f(s) = sum_i w_i psi_i(s) s (4.4), (M, 7) for phases s (M,)."""
        s = np.asarray(s, float).reshape(-1)
        return (basis_functions(self.basis, self.num_bases, log_phase(np.maximum(s, 1e-300))) * s[:, None]) @ self.weights.T

    @property
    def nominal_duration_factor(self) -> float:
        """Nominal duration / tau: the time at which the phase reaches 5%."""
        return LN20 / self.alpha

    # -- planning ---------------------------------------------------------------------------------
    def plan(self, start_pose, start_gripper, goal_pose, goal_gripper, start_velocity=None, tau: float | None = None,
             dt: float = 0.1, goal_threshold: float = 0.01, max_time: float | None = None, t0: float = 0.0,
             goal_angle_threshold: float = DEFAULT_ANGLE_THRESHOLD,
             goal_gripper_threshold: float = DEFAULT_GRIPPER_THRESHOLD,
             start_gripper_velocity: float = 0.0) -> DmpPlanResult:
        """Plan from the start state to the goal (thesis Ch. 4.4.4): timed points every ``dt`` seconds.

        ``start_velocity`` (6,): linear and angular (torso frame) velocity, default zero;
        ``start_gripper_velocity``: the gripper opening's rate (m/s, negative while closing), default zero.
        ``tau``: temporal scaling (default the learned one; larger is slower). ``t0``: time already
        elapsed in the movement (the phase starts at ``s(t0)``). Planning continues until the
        nominal duration has passed and the position is within ``goal_threshold`` (m), the
        orientation within ``goal_angle_threshold`` (rad) and the gripper within
        ``goal_gripper_threshold`` (m) of the goal, or until ``max_time`` seconds of plan (default
        ``3 tau``); ``at_goal`` is true only in the first case.
        """
        x0 = _check_pose(start_pose, "start pose")
        g = _check_pose(goal_pose, "goal pose")
        y0, gy = float(start_gripper), float(goal_gripper)
        v0 = np.zeros(6) if start_velocity is None else np.asarray(start_velocity, float).reshape(-1)
        yv0 = 0.0 if start_gripper_velocity is None else float(start_gripper_velocity)
        tau = self.tau if tau is None or tau <= 0 else float(tau)
        max_time = 3.0 * tau if max_time is None or max_time <= 0 else float(max_time)
        for what, val in (("start gripper", y0), ("start gripper velocity", yv0), ("goal gripper", gy), ("tau", tau), ("dt", dt), ("t0", t0),
                          ("goal threshold", goal_threshold), ("max time", max_time),
                          ("goal angle threshold", goal_angle_threshold), ("goal gripper threshold", goal_gripper_threshold)):
            if not math.isfinite(float(val)):
                raise DataError(f"{what} is NaN or inf")
        if v0.shape != (6,) or not np.all(np.isfinite(v0)):
            raise DataError(f"start velocity must be 6 finite numbers (linear, angular), got {v0.tolist()}")
        if goal_threshold <= 0:
            raise DataError(f"goal threshold must be > 0 m, got {goal_threshold}")
        if goal_angle_threshold <= 0 or goal_gripper_threshold <= 0:
            raise DataError("goal angle and gripper thresholds must be > 0")
        if dt <= 0 or dt > 1.0:
            raise DataError(f"dt must be in (0, 1] s, got {dt}")
        if t0 < 0:
            raise DataError(f"t0 must be >= 0, got {t0}")
        # 1 ms steps, finer for very fast movements (h <= 0.05 tau / sqrt(K) keeps Euler accurate and stable).
        h_max = min(INTEGRATION_STEP, 0.05 * tau / math.sqrt(self.k_gain))
        n_sub = max(1, int(math.ceil(dt / h_max - 1e-9)))
        h = dt / n_sub
        n_out = int(math.ceil(max_time / dt - 1e-9))
        if n_out > 100_000 or n_out * n_sub > 20_000_000:
            raise DataError(f"plan of {max_time} s at dt={dt} s with tau={tau} s is too long ({n_out} points)")

        check_from = int(math.ceil(max(0.0, tau * self.nominal_duration_factor - t0) / dt - 1e-9))
        if self.twist_axis is not None:
            return self._plan_twist(x0, v0, y0, yv0, g, gy, tau, dt, h, n_sub, n_out, check_from, t0, goal_threshold,
                                    goal_angle_threshold, goal_gripper_threshold)
        # The quaternion goal's sign: the one nearest the start (shortest rotation).
        gq = g[3:] if np.dot(g[3:], x0[3:]) >= 0 else -g[3:]
        out, n, at_goal = _integrate(
            x0[:3].copy(), v0[:3] * tau, x0[3:].copy(), v0[3:] * tau, y0, yv0 * tau, g[:3].copy(), gq.copy(), gy,
            np.ascontiguousarray(self.weights), BASES.index(self.basis), self.alpha, float(t0),
            self.k_gain, self.d_gain, tau, h, n_sub, n_out, check_from,
            float(goal_threshold), float(goal_angle_threshold), float(goal_gripper_threshold))
        out = out[: n + 1]
        if not np.all(np.isfinite(out)):
            raise DataError("the DMP plan diverged (NaN or inf); check the DMP parameters and tau")
        poses = out[:, 0:7]
        vel = np.hstack([out[:, 7:10], out[:, 10:13]]) / tau
        res = DmpPlanResult(
            times=dt * np.arange(n + 1), poses=poses, velocities=vel, grippers=out[:, 13].copy(), at_goal=bool(at_goal),
            gripper_velocities=out[:, 14] / tau, position_error=float(np.linalg.norm(poses[-1, :3] - g[:3])),
            orientation_error=float(quat_angle(poses[-1, 3:], g[3:])), gripper_error=abs(float(out[-1, 13]) - gy),
            tau=tau, dt=float(dt))
        return res

    def goal_twist_chart(self, start_q, goal_q) -> np.ndarray:
        """The goal's twist-chart coordinates relative to a start (module docstring), (3,).

        The twist angle is the goal's, relative to the start, plus the number of whole turns that
        brings it nearest the demonstrated twist angle; the swing is the goal's own."""
        a = self.twist_axis
        r = quat_multiply(quat_conjugate(np.asarray(start_q, float)), np.asarray(goal_q, float))
        phi = float(_twist_angle(r, a)[0])
        phi += 2.0 * math.pi * round((self.twist_angle - phi) / (2.0 * math.pi))
        return _swing(r, a, np.array([phi]))[0] + phi * a

    def _plan_twist(self, x0, v0, y0, yv0, g, gy, tau, dt, h, n_sub, n_out, check_from, t0, thr_x, thr_a, thr_y):
        """plan() in the twist chart: eqs. 4.1-4.3 on (position, chart coordinate, gripper), then back to quaternions."""
        a = self.twist_axis
        c_goal = self.goal_twist_chart(x0[3:], g[3:])
        state0 = np.concatenate([x0[:3], np.zeros(3), [y0]])
        goal = np.concatenate([g[:3], c_goal, [gy]])
        vel0 = np.zeros(7)
        vel0[:3] = v0[:3] * tau
        vel0[3:6] = quat_rotate(quat_conjugate(x0[3:]), v0[3:]) * tau   # body rate = dc/dt at c = 0
        vel0[6] = yv0 * tau
        out, n, at_goal = _integrate_linear(state0, vel0, goal, np.ascontiguousarray(self.weights),
                                            BASES.index(self.basis), self.alpha, float(t0), self.k_gain, self.d_gain,
                                            tau, h, n_sub, n_out, check_from, float(thr_x), float(thr_a), float(thr_y))
        out = out[: n + 1]
        if not np.all(np.isfinite(out)):
            raise DataError("the DMP plan diverged (NaN or inf); check the DMP parameters and tau")
        c, c_dot = out[:, 3:6], out[:, 10:13] / tau
        quats = _twist_chart_inverse(x0[3:], c, a)
        poses = np.hstack([out[:, 0:3], quats])
        vel = np.hstack([out[:, 7:10] / tau, _twist_angular_velocity(quats, c, c_dot, a)])
        return DmpPlanResult(
            times=dt * np.arange(n + 1), poses=poses, velocities=vel, grippers=out[:, 6].copy(), at_goal=bool(at_goal),
            gripper_velocities=out[:, 13] / tau, position_error=float(np.linalg.norm(poses[-1, :3] - g[:3])),
            orientation_error=float(quat_angle(poses[-1, 3:], g[3:])), gripper_error=abs(float(out[-1, 6]) - gy),
            tau=tau, dt=float(dt))

    # -- serialization ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict; version 1 (readable by older versions) unless the DMP uses the twist chart."""
        d = self._base_dict()
        if self.twist_axis is not None:
            d.update(version=DMP_VERSION, orientation_chart="twist", twist_axis=self.twist_axis.tolist(),
                     twist_angle=self.twist_angle)
        return d

    def _base_dict(self) -> dict[str, Any]:
        return {"format": DMP_FORMAT, "version": 1, "basis": self.basis, "num_bases": self.num_bases,
                "k_gain": self.k_gain, "d_gain": self.d_gain, "alpha": self.alpha, "tau": self.tau,
                "u_end": U_END, "forcing_dimensions": FORCING_DIMENSIONS,
                "weights": self.weights.tolist(), "start_pose": self.start_pose.tolist(),
                "goal_pose": self.goal_pose.tolist(), "start_gripper": self.start_gripper,
                "goal_gripper": self.goal_gripper, "demo_duration": self.demo_duration,
                "demo_start_velocity": self.demo_start_velocity.tolist(),
                "demo_start_gripper_velocity": self.demo_start_gripper_velocity}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "CartesianDmp":
        try:
            if d.get("format") != DMP_FORMAT:
                raise DataError(f"not a Cartesian DMP (format {d.get('format')!r})")
            if int(d.get("version", 0)) > DMP_VERSION or int(d.get("version", 0)) < 1:
                raise DataError(f"Cartesian DMP version {d.get('version')} is not supported (<= {DMP_VERSION})")
            if float(d.get("u_end", U_END)) != U_END:
                raise DataError(f"Cartesian DMP basis domain {d.get('u_end')} differs from this version's {U_END}")
            chart = d.get("orientation_chart", "goal")
            if chart not in ("goal", "twist"):
                raise DataError(f"unknown orientation chart {chart!r} (expected 'goal' or 'twist')")
            return cls(d["basis"], int(d["num_bases"]), d["k_gain"], d["d_gain"], d["alpha"], d["tau"],
                       np.asarray(d["weights"], float), np.asarray(d["start_pose"], float),
                       np.asarray(d["goal_pose"], float), d["start_gripper"], d["goal_gripper"], d["demo_duration"],
                       d.get("demo_start_velocity"),
                       twist_axis=d["twist_axis"] if chart == "twist" else None,
                       twist_angle=float(d["twist_angle"]) if chart == "twist" else 0.0,
                       demo_start_gripper_velocity=float(d.get("demo_start_gripper_velocity") or 0.0))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"malformed Cartesian DMP: {exc}") from exc


@njit(cache=True)
def _qmul(a, b):
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


@njit(cache=True)
def _rotvec(r):
    """2 log(r) for a unit quaternion r (continuous for w < 0: angles up to 2 pi)."""
    nv = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if nv < 1e-12:
        return np.array([2.0 * r[0], 2.0 * r[1], 2.0 * r[2]])
    a = 2.0 * math.atan2(nv, r[3]) / nv
    return np.array([a * r[0], a * r[1], a * r[2]])


@njit(cache=True)
def _forcing_at(weights, basis_code, s, f):
    """f(s) = sum_i w_i psi_i(u(s)) s into ``f`` (7,): same bases as :func:`basis_functions`."""
    nb = weights.shape[1]
    u = min(max(-math.log(s) / LN20, 0.0), U_END)
    psi = np.empty(nb)
    if basis_code == 0:  # Fourier: cos(i theta) by the Chebyshev recurrence
        theta = math.pi * u / U_END
        c1 = math.cos(theta)
        for i in range(nb):
            if i == 0:
                psi[i] = 1.0
            elif i == 1:
                psi[i] = c1
            else:
                psi[i] = 2.0 * c1 * psi[i - 1] - psi[i - 2]
    else:
        width = U_END / max(nb - 1, 1)
        total = 0.0
        for i in range(nb):
            c = U_END * i / max(nb - 1, 1)
            psi[i] = math.exp(-0.5 * ((u - c) / width) ** 2)
            total += psi[i]
        for i in range(nb):
            psi[i] /= total
    for j in range(weights.shape[0]):
        acc = 0.0
        for i in range(nb):
            acc += weights[j, i] * psi[i]
        f[j] = acc * s


@njit(cache=True)
def _integrate(x, v, q, eta, y, yv, goal_x, goal_q, goal_y, weights, basis_code, alpha, t0, K, D, tau, h, n_sub, n_out,
               check_from, thr_x, thr_a, thr_y):
    """Semi-implicit Euler integration of eqs. 4.1-4.3 (and the quaternion system); see the module docstring."""
    out = np.zeros((n_out + 1, 15))
    f = np.zeros(weights.shape[0])
    x0 = x.copy()
    y0 = y
    qc = np.array([-q[0], -q[1], -q[2], q[3]])
    r = _qmul(goal_q, qc)
    e0 = _rotvec(r)
    r_prev = r
    at_goal = False
    out[0, 0:3] = x
    out[0, 3:7] = q
    out[0, 7:10] = v
    out[0, 10:13] = eta
    out[0, 13] = y
    out[0, 14] = yv
    k = 0
    n = 0
    for step in range(1, n_out + 1):
        for _ in range(n_sub):
            sk = math.exp(-alpha * (t0 + k * h) / tau)
            _forcing_at(weights, basis_code, sk, f)
            qc = np.array([-q[0], -q[1], -q[2], q[3]])
            r = _qmul(goal_q, qc)
            if r[0] * r_prev[0] + r[1] * r_prev[1] + r[2] * r_prev[2] + r[3] * r_prev[3] < 0.0:
                r = -r
            r_prev = r
            e = _rotvec(r)
            for j in range(3):
                v[j] += h / tau * (K * (goal_x[j] - x[j]) - D * v[j] - K * (goal_x[j] - x0[j]) * sk + K * f[j])
                x[j] += h / tau * v[j]
                eta[j] += h / tau * (K * e[j] - D * eta[j] - K * e0[j] * sk + K * f[3 + j])
            yv += h / tau * (K * (goal_y - y) - D * yv - K * (goal_y - y0) * sk + K * f[6])
            y += h / tau * yv
            half = 0.5 * h / tau
            wx, wy, wz = half * eta[0], half * eta[1], half * eta[2]
            nw = math.sqrt(wx * wx + wy * wy + wz * wz)
            sc = math.sin(nw) / nw if nw > 1e-12 else 1.0
            dq = np.array([sc * wx, sc * wy, sc * wz, math.cos(nw)])
            q = _qmul(dq, q)
            q = q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            k += 1
        out[step, 0:3] = x
        out[step, 3:7] = q
        out[step, 7:10] = v
        out[step, 10:13] = eta
        out[step, 13] = y
        out[step, 14] = yv
        n = step
        if step >= check_from:
            dx = math.sqrt((x[0] - goal_x[0]) ** 2 + (x[1] - goal_x[1]) ** 2 + (x[2] - goal_x[2]) ** 2)
            d = abs(q[0] * goal_q[0] + q[1] * goal_q[1] + q[2] * goal_q[2] + q[3] * goal_q[3])
            ang = 2.0 * math.acos(min(1.0, d))
            if dx <= thr_x and ang <= thr_a and abs(y - goal_y) <= thr_y:
                at_goal = True
                break
    return out, n, at_goal


@njit(cache=True)
def _integrate_linear(x, v, goal, weights, basis_code, alpha, t0, K, D, tau, h, n_sub, n_out, check_from,
                      thr_x, thr_a, thr_y):
    """Semi-implicit Euler integration of eqs. 4.1-4.3 on 7 coordinates (position, twist chart, gripper).

    Rows of the output: state (7), scaled velocity (7). Goal check: position distance, chart distance
    (no smaller than the rotation angle to the goal), gripper distance."""
    out = np.zeros((n_out + 1, 14))
    f = np.zeros(weights.shape[0])
    x0 = x.copy()
    at_goal = False
    out[0, 0:7] = x
    out[0, 7:14] = v
    k = 0
    n = 0
    for step in range(1, n_out + 1):
        for _ in range(n_sub):
            sk = math.exp(-alpha * (t0 + k * h) / tau)
            _forcing_at(weights, basis_code, sk, f)
            for j in range(7):
                v[j] += h / tau * (K * (goal[j] - x[j]) - D * v[j] - K * (goal[j] - x0[j]) * sk + K * f[j])
                x[j] += h / tau * v[j]
            k += 1
        out[step, 0:7] = x
        out[step, 7:14] = v
        n = step
        if step >= check_from:
            dx = math.sqrt((x[0] - goal[0]) ** 2 + (x[1] - goal[1]) ** 2 + (x[2] - goal[2]) ** 2)
            dc = math.sqrt((x[3] - goal[3]) ** 2 + (x[4] - goal[4]) ** 2 + (x[5] - goal[5]) ** 2)
            if dx <= thr_x and dc <= thr_a and abs(x[6] - goal[6]) <= thr_y:
                at_goal = True
                break
    return out, n, at_goal
