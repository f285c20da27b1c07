"""Strapdown navigation: the nominal mechanisation and the 15-state error model.

Everything here is a plain function on float64 numpy arrays, written with
explicit small loops and scalar arithmetic only (no ``@``, ``np.dot``,
``np.linalg``, ``np.cross``, no Python objects), so that a ``numba.njit`` loop
can call the per-sample ones: compile the loop with
``imu_tui.jit.compiled(loop, helpers=strapdown.PER_SAMPLE)``, which registers them
with numba while the plain Python functions stay usable as they are. Outputs that matter per
sample are written into preallocated arrays (``*_out``) and also returned.

Conventions (algorithms.md section 7):

- Quaternion q = [w, x, y, z] (Hamilton, scalar first), body → nav:
  v_n = C(q) v_b, q ⊗ p the Hamilton product.
- Nav frame n: local level, z up, x = the board's initial x axis projected on
  the horizontal (heading is relative). Earth rate (7.3e-5 rad/s) and transport
  rate are neglected: below a MEMS gyro's bias, and the frame is a flat,
  non-rotating local level.
- f: specific force as the accelerometer reads it, m/s² (+g on the axis
  pointing up at rest); ω: angular rate as the gyro reads it, rad/s. Sensor
  models: f = f_true + b_a (+ noise), ω = ω_true + b_g (+ noise).
- Gravity g ẑ is removed in the nav frame: a_n = C (f − b_a) − [0, 0, g].
- Euler angles ZYX (yaw ψ about z, then pitch θ about the new y, then roll φ
  about the new x): C = R_z(ψ) R_y(θ) R_x(φ), radians.

Nominal step over one interval Δt = t_k − t_{k−1} with the sample (f_k, ω_k)
(``nominal_step``):

    φ_k   = (ω_k − b_g) Δt                           rotation vector of the interval
    q_k   = q_{k−1} ⊗ exp(φ_k)                       exact for a constant rate
    C_m   = C(q_{k−1} ⊗ exp(½ φ_k))                  rotation at the interval midpoint
    a_n   = C_m (f_k − b_a) − g ẑ
    v_k   = v_{k−1} + a_n Δt
    p_k   = p_{k−1} + v_{k−1} Δt + ½ a_n Δt²         (exact for a constant a_n)

exp(φ) = [cos(|φ|/2), sin(|φ|/2) φ/|φ|] (small-angle series below 1e-4 rad).
The optional second-order coning term (``coning_rotation_vector``, not the
default) replaces φ_k by φ_k + (1/12) φ_{k−1} × φ_k: on a 2 Hz, 0.1 rad coning
motion sampled as exact interval increments at 100 Hz it cuts the 10 s attitude
error from 1.6e-3 rad (the classic one-sample coning drift) to 6.8e-6 rad.

Error state (15, closed loop), δx = [δp, δv, δθ, δb_a, δb_g] (indices 0:3,
3:6, 6:9, 9:12, 12:15). δθ is the nav-frame (global, left) attitude error:

    q_true = exp(δθ) ⊗ q,   C_true ≈ (I + [δθ]×) C,   p_true = p + δp, ...

so that with a = C (f − b_a) (specific force, nav frame) and C the rotation the
nominal step used (C_m):

    F = [[0, I,  0,     0,  0],
         [0, 0, −[a]×, −C,  0],
         [0, 0,  0,     0, −C],
         [0, 0,  0,     0,  0],
         [0, 0,  0,     0,  0]]            Φ = I + F Δt + F² Δt²/2

F⁴ = 0 and F³ is non-zero only in the (p, b_g) block, so this Φ leaves out just
[a]× C Δt³/6 there (and the turning of C within the interval, which evaluating F
at the midpoint rotation keeps to O(Δt³)); against finite differences of
``nominal_step`` its off-identity entries agree to ~1e-3 relative at 100 Hz and
~1e-5 at 1 kHz (tests/test_strapdown.py).
with the noise w = [w_a, w_g, w_ba, w_bg] (12) entering through
G = [[0, 0, 0, 0], [−C, 0, 0, 0], [0, −C, 0, 0], [0, 0, I, 0], [0, 0, 0, I]] and
Q_d = G diag(N_a², N_g², K_a², K_g²) Gᵀ Δt (first order in Δt), i.e.
Q_vv = C diag(N_a²) Cᵀ Δt, Q_θθ = C diag(N_g²) Cᵀ Δt, Q_ba = diag(K_a²) Δt,
Q_bg = diag(K_g²) Δt, all other blocks 0. N_a in m/s²/√Hz, N_g in rad/s/√Hz,
K_a in m/s³/√Hz, K_g in rad/s²/√Hz (per axis, (3,)).

Measurements (y = H δx + noise, before the update δx = 0):

- ZUPT: true v = 0, so δv = −v:  y = 0 − v, H = [0, I, 0, 0, 0] (3, 15).
- ZARU: true ω = 0, so ω = b_g_true = b_g + δb_g:  y = 0 − (ω − b_g) = −δb_g,
  H = [0, 0, 0, 0, −I] (3, 15).

Injection (``inject``): p += δp, v += δv, q ← normalise(exp(δθ) ⊗ q),
b_a += δb_a, b_g += δb_g; the caller then resets δx = 0 (the reset Jacobian
is ≈ I for small δθ).
"""

from __future__ import annotations

import math

import numpy as np

#: below this rotation angle (rad) exp/log use their series
SMALL_ANGLE = 1e-4

STATE_DIM = 15
NOISE_DIM = 12
I_P, I_V, I_TH, I_BA, I_BG = 0, 3, 6, 9, 12  # first index of each error block


# --- quaternions ---------------------------------------------------------------


def quat_mul(p: np.ndarray, q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Hamilton product out = p ⊗ q; p, q, out (4,) [w, x, y, z] (out may alias p or q)."""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def quat_conj(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out = q* = [w, −x, −y, −z] (4,); the inverse of a unit quaternion."""
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


def quat_normalize(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out = q / ‖q‖ (4,), with the sign chosen so that w ≥ 0 (same rotation)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    for i in range(4):
        out[i] = q[i] / n
    return out


def quat_to_dcm(q: np.ndarray, c_out: np.ndarray) -> np.ndarray:
    """Rotation matrix C(q) (3, 3), body → nav (v_n = C v_b), of a unit q (4,)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    c_out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    c_out[0, 1] = 2.0 * (x * y - w * z)
    c_out[0, 2] = 2.0 * (x * z + w * y)
    c_out[1, 0] = 2.0 * (x * y + w * z)
    c_out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    c_out[1, 2] = 2.0 * (y * z - w * x)
    c_out[2, 0] = 2.0 * (x * z - w * y)
    c_out[2, 1] = 2.0 * (y * z + w * x)
    c_out[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return c_out


def quat_exp(phi: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rotation vector φ (3,), rad → unit quaternion (4,):
    exp(φ) = [cos(θ/2), sin(θ/2) φ/θ], θ = ‖φ‖ (the rotation by θ about φ/θ).

    Below θ = 1e-4 rad the series cos(θ/2) ≈ 1 − θ²/8 + θ⁴/384 and
    sin(θ/2)/θ ≈ ½ − θ²/48 + θ⁴/3840 are used (truncation < 1e-25)."""
    t2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    theta = math.sqrt(t2)
    if theta < SMALL_ANGLE:
        c = 1.0 - t2 / 8.0 + t2 * t2 / 384.0
        s = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0
    else:
        c = math.cos(0.5 * theta)
        s = math.sin(0.5 * theta) / theta
    out[0] = c
    out[1] = s * phi[0]
    out[2] = s * phi[1]
    out[3] = s * phi[2]
    return out


def quat_log(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) → rotation vector φ (3,), rad, with ‖φ‖ ≤ π
    (the inverse of ``quat_exp``: q and −q give the same φ)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 0.5 * SMALL_ANGLE:
        k = 2.0 / w * (1.0 - s * s / (3.0 * w * w))  # 2 atan(s/w)/s, series in s/w
    else:
        k = 2.0 * math.atan2(s, w) / s
    out[0] = k * x
    out[1] = k * y
    out[2] = k * z
    return out


def quat_to_euler(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Unit q (4,) → [roll φ, pitch θ, yaw ψ] (3,), rad, ZYX (C = R_z(ψ) R_y(θ) R_x(φ));
    φ, ψ in [−π, π], θ in [−π/2, π/2]. From C: θ = atan2(−C₂₀, √(C₂₁² + C₂₂²))
    (accurate near ±90°), φ = atan2(C₂₁, C₂₂), ψ = atan2(C₁₀, C₀₀); within 1e-9 rad
    of θ = ±90° (gimbal lock: only ψ ∓ φ is defined) φ = 0 and ψ = 2 atan2(z, w)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    c20 = 2.0 * (x * z - w * y)
    c21 = 2.0 * (y * z + w * x)
    c22 = 1.0 - 2.0 * (x * x + y * y)
    cp = math.sqrt(c21 * c21 + c22 * c22)
    out[1] = math.atan2(-c20, cp)
    if cp < 1e-9:
        out[0] = 0.0
        yaw = 2.0 * math.atan2(z, w)
        out[2] = math.atan2(math.sin(yaw), math.cos(yaw))
    else:
        out[0] = math.atan2(c21, c22)
        out[2] = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    return out


def euler_to_quat(roll: float, pitch: float, yaw: float, out: np.ndarray) -> np.ndarray:
    """ZYX Euler angles, rad → unit q (4,) = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    out[0] = cr * cp * cy + sr * sp * sy
    out[1] = sr * cp * cy - cr * sp * sy
    out[2] = cr * sp * cy + sr * cp * sy
    out[3] = cr * cp * sy - sr * sp * cy
    return out


# --- attitude ------------------------------------------------------------------


def rotation_vector(w: np.ndarray, b_g: np.ndarray, dt: float, phi_out: np.ndarray) -> np.ndarray:
    """φ = (ω − b_g) Δt (3,), rad: the interval's rotation for a constant rate
    (ω, b_g rad/s (3,), Δt s)."""
    for i in range(3):
        phi_out[i] = (w[i] - b_g[i]) * dt
    return phi_out


def coning_rotation_vector(
    w: np.ndarray,
    w_prev: np.ndarray,
    b_g: np.ndarray,
    dt: float,
    dt_prev: float,
    phi_out: np.ndarray,
) -> np.ndarray:
    """Second-order (two-interval) coning: φ = α + (1/12) α_prev × α (3,), rad, with
    α = (ω − b_g) Δt this interval's and α_prev = (ω_prev − b_g) Δt_prev the previous
    interval's increment (ω, ω_prev, b_g rad/s (3,); Δt, Δt_prev s). Not the default:
    it helps when the samples are interval means of a rate whose axis moves (coning);
    with ω_prev = ω it reduces to ``rotation_vector``."""
    a0 = (w[0] - b_g[0]) * dt
    a1 = (w[1] - b_g[1]) * dt
    a2 = (w[2] - b_g[2]) * dt
    p0 = (w_prev[0] - b_g[0]) * dt_prev
    p1 = (w_prev[1] - b_g[1]) * dt_prev
    p2 = (w_prev[2] - b_g[2]) * dt_prev
    phi_out[0] = a0 + (p1 * a2 - p2 * a1) / 12.0
    phi_out[1] = a1 + (p2 * a0 - p0 * a2) / 12.0
    phi_out[2] = a2 + (p0 * a1 - p1 * a0) / 12.0
    return phi_out


def rotate_body(q: np.ndarray, phi: np.ndarray, q_out: np.ndarray) -> np.ndarray:
    """q_out = normalise(q ⊗ exp(φ)) (4,): q (4,) turned by the body-frame rotation
    vector φ (3,), rad."""
    h = np.empty(4)
    quat_exp(phi, h)
    quat_mul(q, h, q_out)
    return quat_normalize(q_out, q_out)


def attitude_step(
    q: np.ndarray, w: np.ndarray, b_g: np.ndarray, dt: float, q_out: np.ndarray
) -> np.ndarray:
    """q_out = q ⊗ exp((ω − b_g) Δt) (4,), renormalised: the exact rotation for a constant
    rate over the interval (q (4,), ω, b_g rad/s (3,), Δt s, any Δt ≥ 0). q_out may be q."""
    phi = np.empty(3)
    rotation_vector(w, b_g, dt, phi)
    return rotate_body(q, phi, q_out)


# --- nominal navigation step --------------------------------------------------------


def nominal_step_phi(
    p: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    f: np.ndarray,
    phi: np.ndarray,
    b_a: np.ndarray,
    dt: float,
    gravity: float,
    p_out: np.ndarray,
    v_out: np.ndarray,
    q_out: np.ndarray,
    c_out: np.ndarray,
) -> None:
    """``nominal_step`` with the interval's rotation vector φ (3,), rad, given (e.g. from
    ``coning_rotation_vector``). Writes p_out, v_out (3,), q_out (4,) and c_out (3, 3) =
    C_m, the midpoint rotation the step used (for ``error_transition``); outputs may
    alias the inputs p, v, q."""
    h = np.empty(4)
    half = np.empty(3)
    for i in range(3):
        half[i] = 0.5 * phi[i]
    quat_exp(half, h)  # exp(½ φ)
    qm = np.empty(4)
    quat_mul(q, h, qm)  # q_mid = q ⊗ exp(½ φ)
    quat_to_dcm(qm, c_out)  # C_m = C(q_mid)
    quat_mul(qm, h, q_out)  # q_k = q_mid ⊗ exp(½ φ) = q ⊗ exp(φ)
    quat_normalize(q_out, q_out)
    half_dt2 = 0.5 * dt * dt
    for i in range(3):
        a_i = (
            c_out[i, 0] * (f[0] - b_a[0])
            + c_out[i, 1] * (f[1] - b_a[1])
            + c_out[i, 2] * (f[2] - b_a[2])
        )  # a_n = C_m (f − b_a) − g ẑ
        if i == 2:
            a_i -= gravity
        v_old = v[i]
        p_out[i] = p[i] + v_old * dt + a_i * half_dt2  # p_k = p + v Δt + ½ a_n Δt²
        v_out[i] = v_old + a_i * dt  # v_k = v + a_n Δt


def nominal_step(
    p: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    f: np.ndarray,
    w: np.ndarray,
    b_a: np.ndarray,
    b_g: np.ndarray,
    dt: float,
    gravity: float,
    p_out: np.ndarray,
    v_out: np.ndarray,
    q_out: np.ndarray,
    c_out: np.ndarray,
) -> None:
    """One strapdown step over Δt (s) with the sample f (m/s², (3,)) and ω (rad/s, (3,)):
    φ = (ω − b_g) Δt, q_k = q ⊗ exp(φ), a_n = C(q ⊗ exp(½φ)) (f − b_a) − g ẑ,
    v_k = v + a_n Δt, p_k = p + v Δt + ½ a_n Δt² (module docstring). p, v (m, m/s (3,)),
    q (4,), b_a (m/s² (3,)), b_g (rad/s (3,)), gravity g (m/s²). Writes p_out, v_out,
    q_out and c_out = C_m (3, 3); outputs may alias the inputs."""
    phi = np.empty(3)
    rotation_vector(w, b_g, dt, phi)
    nominal_step_phi(p, v, q, f, phi, b_a, dt, gravity, p_out, v_out, q_out, c_out)


def alignment(f_mean: np.ndarray, w_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Initial attitude and gyro bias from a rest: (q0 (4,), b_g0 (3,) rad/s).

    Roll φ = atan2(f_y, f_z) and pitch θ = atan2(−f_x, √(f_y² + f_z²)) from the mean
    specific force f_mean (m/s², (3,); at rest f = Cᵀ g ẑ = g [−sin θ, sin φ cos θ,
    cos φ cos θ]), yaw ψ = 0 (the nav x axis is the board's x projected on the
    horizontal); b_g0 = w_mean, the mean rate over the rest (rad/s, (3,)). The
    accelerometer bias is not separable from tilt here: it stays a filter state."""
    fx, fy, fz = float(f_mean[0]), float(f_mean[1]), float(f_mean[2])
    roll = math.atan2(fy, fz)
    pitch = math.atan2(-fx, math.sqrt(fy * fy + fz * fz))
    q0 = np.empty(4)
    euler_to_quat(roll, pitch, 0.0, q0)
    return q0, np.array(w_mean, dtype=np.float64).copy()


# --- error-state model --------------------------------------------------------------


def error_transition(
    c: np.ndarray, f: np.ndarray, b_a: np.ndarray, dt: float, phi_out: np.ndarray
) -> np.ndarray:
    """Φ = I + F Δt + F² Δt²/2 (15, 15) for one interval (module docstring), written in
    full into phi_out. c: the rotation C_m (3, 3) that ``nominal_step`` wrote; f (m/s²)
    and b_a (m/s²) (3,) the sample and the accelerometer bias; Δt s. With a = C (f − b_a):
    Φ_pv = I Δt, Φ_pθ = −[a]× Δt²/2, Φ_pba = −C Δt²/2, Φ_vθ = −[a]× Δt, Φ_vba = −C Δt,
    Φ_vbg = [a]× C Δt²/2, Φ_θbg = −C Δt, identity on the diagonal, zero elsewhere."""
    a = np.empty(3)
    for i in range(3):
        a[i] = c[i, 0] * (f[0] - b_a[0]) + c[i, 1] * (f[1] - b_a[1]) + c[i, 2] * (f[2] - b_a[2])
    ax = np.zeros((3, 3))  # [a]×
    ax[0, 1], ax[0, 2] = -a[2], a[1]
    ax[1, 0], ax[1, 2] = a[2], -a[0]
    ax[2, 0], ax[2, 1] = -a[1], a[0]
    for i in range(STATE_DIM):
        for j in range(STATE_DIM):
            phi_out[i, j] = 0.0
        phi_out[i, i] = 1.0
    h2 = 0.5 * dt * dt
    for i in range(3):
        phi_out[I_P + i, I_V + i] = dt
        for j in range(3):
            axc = ax[i, 0] * c[0, j] + ax[i, 1] * c[1, j] + ax[i, 2] * c[2, j]  # ([a]× C)_ij
            phi_out[I_P + i, I_TH + j] = -ax[i, j] * h2
            phi_out[I_P + i, I_BA + j] = -c[i, j] * h2
            phi_out[I_V + i, I_TH + j] = -ax[i, j] * dt
            phi_out[I_V + i, I_BA + j] = -c[i, j] * dt
            phi_out[I_V + i, I_BG + j] = axc * h2
            phi_out[I_TH + i, I_BG + j] = -c[i, j] * dt
    return phi_out


def noise_input(c: np.ndarray, g_out: np.ndarray) -> np.ndarray:
    """G (15, 12) for the noise w = [w_a, w_g, w_ba, w_bg]: δv̇ ∋ −C w_a, δθ̇ ∋ −C w_g,
    δḃ_a = w_ba, δḃ_g = w_bg (c: C_m (3, 3))."""
    for i in range(STATE_DIM):
        for j in range(NOISE_DIM):
            g_out[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            g_out[I_V + i, j] = -c[i, j]
            g_out[I_TH + i, 3 + j] = -c[i, j]
        g_out[I_BA + i, 6 + i] = 1.0
        g_out[I_BG + i, 9 + i] = 1.0
    return g_out


def process_noise(
    c: np.ndarray,
    dt: float,
    na2: np.ndarray,
    ng2: np.ndarray,
    ka2: np.ndarray,
    kg2: np.ndarray,
    q_out: np.ndarray,
) -> np.ndarray:
    """Q_d = G diag(N_a², N_g², K_a², K_g²) Gᵀ Δt (15, 15), written in full:
    Q_vv = C diag(N_a²) Cᵀ Δt, Q_θθ = C diag(N_g²) Cᵀ Δt, Q_ba = diag(K_a²) Δt,
    Q_bg = diag(K_g²) Δt. na2 (m/s²)²/Hz, ng2 (rad/s)²/Hz, ka2 (m/s³)²/Hz,
    kg2 (rad/s²)²/Hz, each (3,) per body axis; c: C_m (3, 3); Δt s."""
    for i in range(STATE_DIM):
        for j in range(STATE_DIM):
            q_out[i, j] = 0.0
    for i in range(3):
        for j in range(i, 3):  # upper triangle, mirrored: Q_d exactly symmetric
            sa = 0.0
            sg = 0.0
            for k in range(3):
                sa += c[i, k] * na2[k] * c[j, k]
                sg += c[i, k] * ng2[k] * c[j, k]
            q_out[I_V + i, I_V + j] = q_out[I_V + j, I_V + i] = sa * dt
            q_out[I_TH + i, I_TH + j] = q_out[I_TH + j, I_TH + i] = sg * dt
        q_out[I_BA + i, I_BA + i] = ka2[i] * dt
        q_out[I_BG + i, I_BG + i] = kg2[i] * dt
    return q_out


def inject(
    p: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    b_a: np.ndarray,
    b_g: np.ndarray,
    dx: np.ndarray,
) -> None:
    """Apply the error estimate δx (15,) to the nominal state in place: p += δp,
    v += δv, q ← normalise(exp(δθ) ⊗ q) (δθ nav-frame), b_a += δb_a, b_g += δb_g.
    The caller resets δx = 0 afterwards."""
    for i in range(3):
        p[i] += dx[I_P + i]
        v[i] += dx[I_V + i]
        b_a[i] += dx[I_BA + i]
        b_g[i] += dx[I_BG + i]
    dq = np.empty(4)
    quat_exp(dx[I_TH : I_TH + 3], dq)
    quat_mul(dq, q, q)
    quat_normalize(q, q)


def zupt_measurement(v: np.ndarray, h_out: np.ndarray, y_out: np.ndarray) -> None:
    """Zero-velocity update: y = 0 − v (3,), m/s; H = [0, I, 0, 0, 0] (3, 15)."""
    for i in range(3):
        for j in range(STATE_DIM):
            h_out[i, j] = 0.0
        h_out[i, I_V + i] = 1.0
        y_out[i] = -v[i]


def zaru_measurement(w: np.ndarray, b_g: np.ndarray, h_out: np.ndarray, y_out: np.ndarray) -> None:
    """Zero angular-rate update at rest (ω = ω_true + b_g, ω_true = 0):
    y = 0 − (ω − b_g) (3,), rad/s; H = [0, 0, 0, 0, −I] (3, 15)."""
    for i in range(3):
        for j in range(STATE_DIM):
            h_out[i, j] = 0.0
        h_out[i, I_BG + i] = -1.0
        y_out[i] = -(w[i] - b_g[i])


#: length of a packed symmetric 15×15 matrix (its upper triangle, row by row)
PACKED = STATE_DIM * (STATE_DIM + 1) // 2


def pack_upper(a: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The upper triangle of a (15, 15), row by row, into out (120,):
    out = [a₀₀, a₀₁, …, a₀,₁₄, a₁₁, …, a₁₄,₁₄]."""
    m = 0
    for i in range(STATE_DIM):
        for j in range(i, STATE_DIM):
            out[m] = a[i, j]
            m += 1
    return out


def unpack_upper(packed: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The symmetric (15, 15) matrix of ``pack_upper``'s (120,) into out."""
    m = 0
    for i in range(STATE_DIM):
        for j in range(i, STATE_DIM):
            out[i, j] = packed[m]
            out[j, i] = packed[m]
            m += 1
    return out


#: the functions a compiled filter loop may call per sample (its ``helpers``)
PER_SAMPLE = (
    quat_mul,
    quat_conj,
    quat_normalize,
    quat_to_dcm,
    quat_exp,
    quat_log,
    quat_to_euler,
    euler_to_quat,
    rotation_vector,
    coning_rotation_vector,
    rotate_body,
    attitude_step,
    nominal_step_phi,
    nominal_step,
    error_transition,
    noise_input,
    process_noise,
    inject,
    zupt_measurement,
    zaru_measurement,
    pack_upper,
    unpack_upper,
)

__all__ = [
    "I_BA",
    "I_BG",
    "I_P",
    "I_TH",
    "I_V",
    "NOISE_DIM",
    "PACKED",
    "PER_SAMPLE",
    "STATE_DIM",
    "alignment",
] + [fn.__name__ for fn in PER_SAMPLE]


def rotation_angles(
    dt: np.ndarray, w: np.ndarray, b_g: np.ndarray, q: np.ndarray, angle_out: np.ndarray
) -> None:
    """Attitude alone over N samples: q ← q ⊗ exp((ω − b_g) Δt) (q (4,) updated in
    place), and the angle of the rotation from the start after each sample,
    2 acos(|q_w|) (N,), rad. dt (N,) s, w (N, 3) and b_g (3,) rad/s.

    ``attitude_step``'s operations in its order (the same numbers), with its two
    scratch vectors allocated once here rather than at every sample."""
    phi = np.empty(3)
    h = np.empty(4)
    for k in range(dt.shape[0]):
        rotation_vector(w[k], b_g, dt[k], phi)  # φ = (ω − b_g) Δt
        quat_exp(phi, h)
        quat_mul(q, h, q)  # q ⊗ exp(φ)
        quat_normalize(q, q)
        c = abs(q[0])
        angle_out[k] = 2.0 * math.acos(c if c < 1.0 else 1.0)


def _quat_mul_rows(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product p ⊗ q of (N, 4) arrays [w, x, y, z] (a new array)."""
    pw, px, py, pz = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    qw, qx, qy, qz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty_like(p)
    out[:, 0] = pw * qw - px * qx - py * qy - pz * qz
    out[:, 1] = pw * qx + px * qw + py * qz - pz * qy
    out[:, 2] = pw * qy - px * qz + py * qw + pz * qx
    out[:, 3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def rotation_angles_scan(
    dt: np.ndarray, w: np.ndarray, b_g: np.ndarray, q: np.ndarray, angle_out: np.ndarray
) -> None:
    """``rotation_angles`` in numpy for the uncompiled path: the products
    P_k = q ⊗ exp(φ_0) ⊗ … ⊗ exp(φ_k), φ_k = (ω_k − b_g) Δt_k, by a parallel prefix
    (Hillis–Steele: pass s sets P_i ← P_{i−s} ⊗ P_i for i ≥ s, s = 1, 2, 4, …;
    O(N log N) flops in ⌈log₂ N⌉ array passes instead of N Python steps), then
    renormalised. The angles equal the sequential ones to rounding (about 1e-14 rad,
    1e-7 rad within 1e-14 of no rotation, where acos is steep). Same arguments and
    in-place outputs as ``rotation_angles``: q (4,) is left at P_{N−1}."""
    n = dt.shape[0]
    if n == 0:
        return
    phi = (w - b_g) * dt[:, None]
    t2 = np.einsum("ij,ij->i", phi, phi)
    theta = np.sqrt(t2)
    small = theta < SMALL_ANGLE
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(small, 1.0 - t2 / 8.0 + t2 * t2 / 384.0, np.cos(0.5 * theta))
        s = np.where(small, 0.5 - t2 / 48.0 + t2 * t2 / 3840.0, np.sin(0.5 * theta) / theta)
    p = np.empty((n, 4))
    p[:, 0] = c  # exp(φ_k) (quat_exp, row-wise)
    p[:, 1:] = s[:, None] * phi
    p[:1] = _quat_mul_rows(q[None, :], p[:1])  # the attitude carried from before
    shift = 1
    while shift < n:
        p[shift:] = _quat_mul_rows(p[:-shift], p[shift:])  # both sides: the last pass's
        shift *= 2
    norm = np.sqrt(np.einsum("ij,ij->i", p, p))
    c_w = np.minimum(np.abs(p[:, 0]) / norm, 1.0)
    angle_out[:] = 2.0 * np.arccos(c_w)  # 2 acos(|q_w|)
    quat_normalize(p[-1], q)
