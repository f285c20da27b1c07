"""The strapdown model (``ins``): navigation for a board that turns (algorithms.md §7).

Per sample k (Δt from the timestamps), for every filter of the bank:

1. nominal step (``strapdown.nominal_step``): q ← q ⊗ exp((ω − b_g) Δt),
   a_n = C_m (f − b_a) − g ẑ, v ← v + a_n Δt, p ← p + v Δt + ½ a_n Δt²;
2. the 15-state error model δx = [δp, δv, δθ, δb_a, δb_g] of that step:
   Φ = I + F Δt + F² Δt²/2 (``strapdown.error_transition``) and
   Q_d = G diag(N_a², N_g², K_a², K_g²) Gᵀ Δt (``strapdown.process_noise``);
3. the one recursion (``recursion``) with δx⁻ = Φ δx = 0 (closed loop):
   predict-only while moving; on the samples the stance detector marks still,
   the zero-velocity update y = 0 − v, H = [0, I, 0, 0, 0], R = σ_zupt² I
   (m = 3), with the C0 estimate and the fading factor λ of the filter's
   policy computed from these innovations (Xia's algorithms 1 and 2 differ
   here: M = H Φ P Φᵀ Hᵀ is a full 3×3 matrix);
4. the estimate δx is injected into the nominal state (p, v, q ⊗ δθ, biases)
   and reset to 0 (the reset Jacobian is taken as I: δθ is small);
5. at long rests (``zaru_after_s``), a zero angular-rate update
   y = 0 − (ω − b_g), H = [0, 0, 0, 0, −I], R = σ_zaru² I follows as a second,
   unfaded update, then its own injection; it is skipped when its NIS exceeds
   ``zaru_gate`` (χ²₃ at 0.999 by default): a stance detector also passes slow
   turns (the board at rest on a turning table has v = 0 but ω ≠ 0).

Observability: position and yaw (and the gyro bias about the vertical) are not
observable from zero-velocity updates. A fading factor on them would multiply
their covariance by λ every stance without bound, so λ inflates only the
block the updates correct quickly: δv and the roll/pitch part of δθ
(``FADE``: ``recursion.prior_covariance_masked``). The other states grow only
by Q_d, as in the plain Kalman filter.

Initial alignment (``InsBank``): the filters start on the first rest that the
detector holds for ``align_s``: roll and pitch from the mean specific force,
yaw 0, the gyro bias from the mean rate (``strapdown.alignment``); position 0.
Samples before that are NaN in the output.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from imu_tui.jit import compiled
from imu_tui.units import RAD_PER_DEG, STANDARD_GRAVITY

from . import recursion, strapdown
from .modelbase import ModelKind, ModelMatrices
from .policies import FilterConfig, unique_labels
from .recursion import (
    C0_LAM,
    C0_NUPD,
    c0_update,
    correct_state,
    fading_factor_of,
    gain,
    joseph,
    mn_matrices,
    new_c0_state,
    phi_p_phit,
    prior_covariance,
    prior_covariance_masked,
)
from .strapdown import (
    I_TH,
    I_V,
    PACKED,
    STATE_DIM,
    alignment,
    error_transition,
    inject,
    nominal_step,
    pack_upper,
    process_noise,
    quat_to_euler,
    zaru_measurement,
    zupt_measurement,
)


def _no_matrices(spec: object, dt: float, axis: int) -> ModelMatrices:
    raise ValueError(
        "model ins: its matrices depend on the navigation state at every sample; "
        "it runs in estimation.ins.InsBank, not FilterBank"
    )


INS = ModelKind(
    name="ins",
    summary="strapdown navigation (attitude from the gyro, nav-frame v and p) with "
    "zero-velocity updates at stances",
    per_axis=False,
    min_axes=3,
    state_dim=lambda n_axes: STATE_DIM,
    meas_dim=lambda n_axes: 3,
    matrices=_no_matrices,
)

#: the error states λ inflates: δv (3) and δθ about the level axes x, y
FADE = np.zeros(STATE_DIM)
FADE[I_V : I_V + 3] = 1.0
FADE[I_TH : I_TH + 2] = 1.0

_DEG = RAD_PER_DEG
#: floor of the gyro bias's initial standard deviation taken from the rest, rad/s
SIGMA0_GYRO_BIAS_MIN = 1e-5
#: without a rest to measure it on, rad/s
SIGMA0_GYRO_BIAS_DEFAULT = 0.05 * _DEG


def _vec3(value: float | Sequence[float], name: str, low: float = 0.0) -> tuple[float, ...]:
    """A per-axis value (3,) from one number or three; each finite and > low."""
    values = (
        [value] * 3 if not isinstance(value, Sequence) else list(value)
    )  # one for all axes, or one per body axis
    if len(values) != 3:
        raise ValueError(f"{name}: give one value or three (x, y, z), got {len(values)}")
    out = []
    for v in values:
        v = float(v)
        if not (math.isfinite(v) and v > low):
            raise ValueError(f"{name}: must be finite and > {low:g}, got {v}")
        out.append(v)
    return tuple(out)


@dataclass(frozen=True)
class InsConfig:
    """Noise, updates and alignment of the strapdown filter (SI units).

    Attributes:
        accel_noise: N_a, accelerometer white noise density (velocity random walk),
            m/s²/√Hz; one value or one per body axis. The default is larger than a
            MEMS datasheet's (≈ 1e-3) to cover vibration, impacts and scale errors.
        gyro_noise: N_g, gyro white noise density (angle random walk), rad/s/√Hz.
        accel_bias_walk: K_a, accelerometer bias random walk, m/s³/√Hz.
        gyro_bias_walk: K_g, gyro bias random walk, rad/s²/√Hz.
        zupt_sigma: σ_zupt, standard deviation of the zero velocity at a stance, m/s.
        zaru_sigma: σ_zaru, standard deviation of the zero rate at rest, rad/s.
        zaru_after_s: the zero-rate update runs once a rest has lasted this long, s
            (``inf``: never).
        zaru_gate: the zero-rate update is skipped when its NIS zᵀ S⁻¹ z exceeds this
            (χ² with 3 degrees of freedom; 16.27 is its 0.999 quantile).
        align_s: the rest the initial alignment needs, s.
        gravity_mps2: g, m/s².
        sigma0_att_rad: initial standard deviation of roll and pitch (yaw: 1e-3 of it
            is defined 0 at the start), rad.
        sigma0_accel_bias: initial standard deviation of b_a, m/s².
        sigma0_gyro_bias: initial standard deviation of b_g after the alignment, rad/s;
            None (the default): the standard error of the aligning rest's mean rate,
            std(ω)/√n per axis (at least ``SIGMA0_GYRO_BIAS_MIN``).
    """

    accel_noise: float | tuple[float, ...] = 0.05
    gyro_noise: float | tuple[float, ...] = 1e-3
    accel_bias_walk: float | tuple[float, ...] = 1e-3
    gyro_bias_walk: float | tuple[float, ...] = 1e-5
    zupt_sigma: float = 0.01
    zaru_sigma: float = 2e-3
    zaru_after_s: float = 1.0
    zaru_gate: float = 16.27
    align_s: float = 0.5
    gravity_mps2: float = STANDARD_GRAVITY
    sigma0_att_rad: float = 1.0 * _DEG
    sigma0_accel_bias: float = 0.1
    sigma0_gyro_bias: float | None = None
    noise: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rows = [
            _vec3(getattr(self, name), name)
            for name in ("accel_noise", "gyro_noise", "accel_bias_walk", "gyro_bias_walk")
        ]
        object.__setattr__(self, "noise", np.array(rows) ** 2)  # (4, 3) densities²
        for name in (
            "zupt_sigma",
            "zaru_sigma",
            "zaru_gate",
            "align_s",
            "gravity_mps2",
            "sigma0_att_rad",
            "sigma0_accel_bias",
            "sigma0_gyro_bias",
        ):
            if getattr(self, name) is None:
                continue
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {value}")
        if not (self.zaru_after_s > 0):  # inf allowed: never
            raise ValueError(f"zaru_after_s: must be > 0 (inf: off), got {self.zaru_after_s}")

    def initial_covariance(self, sigma_gyro_bias: np.ndarray | None = None) -> np.ndarray:
        """P0 (15, 15) just after the alignment (diagonal); ``sigma_gyro_bias`` (3,) rad/s:
        the gyro bias's standard deviation when ``sigma0_gyro_bias`` is None."""
        d = np.empty(STATE_DIM)
        d[0:3] = 1e-6  # δp: the start defines the origin (m²)
        d[3:6] = self.zupt_sigma**2  # δv at rest
        d[6:8] = self.sigma0_att_rad**2  # roll, pitch
        d[8] = (1e-3 * self.sigma0_att_rad) ** 2  # yaw: 0 by definition at the start
        d[9:12] = self.sigma0_accel_bias**2
        if self.sigma0_gyro_bias is not None:
            d[12:15] = self.sigma0_gyro_bias**2
        elif sigma_gyro_bias is not None:
            d[12:15] = (
                np.maximum(np.asarray(sigma_gyro_bias, dtype=float), SIGMA0_GYRO_BIAS_MIN) ** 2
            )
        else:
            d[12:15] = SIGMA0_GYRO_BIAS_DEFAULT**2
        return np.diag(d)


def ins_loop(
    dt: np.ndarray,
    f: np.ndarray,
    w: np.ndarray,
    still: np.ndarray,
    zaru: np.ndarray,
    gravity: float,
    noise: np.ndarray,
    r_zupt: float,
    r_zaru: float,
    zaru_gate: float,
    fade: np.ndarray,
    beta: float,
    policy: int,
    fading: float,
    lambda_max: float,
    c0_kind: int,
    c0_b: float,
    warmup: int,
    nom: np.ndarray,
    P: np.ndarray,
    c0: np.ndarray,
    D1: np.ndarray,
    wsum: np.ndarray,
    wbuf: np.ndarray,
    nav_out: np.ndarray,
    lam_out: np.ndarray,
    nis_out: np.ndarray,
    gain_out: np.ndarray,
    rec_dx: np.ndarray,
    rec_P: np.ndarray,
    rec_Pp: np.ndarray,
    rec_phi: np.ndarray,
) -> None:
    """One strapdown filter over N samples (the module doc's steps 1–5).

    dt (N,) s; f (N, 3) specific force, m/s²; w (N, 3) rate, rad/s; still, zaru
    (N,) bool: zero-velocity / zero-rate update on that sample. noise (4, 3):
    N_a², N_g², K_a², K_g² per body axis; r_zupt (m/s)², r_zaru (rad/s)²; the zero-rate
    update is skipped when its NIS exceeds zaru_gate (the board still turns); fade
    (15,) 0/1: the states λ inflates. The state, updated in place: nom (16,) =
    [p (3) m, v (3) m/s, q (4), b_a (3) m/s², b_g (3) rad/s], P (15, 15), and the
    C0 state c0, D1, wsum (3, 3), wbuf (3, 3, W). Writes nav_out (N, 16) = nom
    after each sample, λ (N,), NIS (N,) and the velocity gains K_vv (N, 3) of the
    zero-velocity update (NaN without one).

    Recording for a smoother (``ins_smoother``; an array with 0 rows is not written,
    so the forward numbers never depend on it): rec_dx (N, 15) the error δx injected
    at each sample (zero-velocity plus zero-rate update; 0 on predict-only samples);
    rec_P (N, 120) the posterior P_k and rec_Pp (N, 120) the prior P⁻_k the update
    used (λ included), each as its upper triangle row by row (``PACKED``); rec_phi
    (N, 13) what rebuilds Φ_k: C_m (9, row-major), f_k − b_a (3) m/s², Δt_k s.
    """
    n = STATE_DIM
    rec_dx_on = rec_dx.shape[0] > 0
    rec_cov_on = rec_P.shape[0] > 0
    nan = np.nan
    p = nom[0:3].copy()
    v = nom[3:6].copy()
    q = nom[6:10].copy()
    ba = nom[10:13].copy()
    bg = nom[13:16].copy()
    C = np.zeros((3, 3))
    Phi = np.zeros((n, n))
    Qd = np.zeros((n, n))
    A = np.zeros((n, n))
    T = np.zeros((n, n))
    Pp = np.zeros((n, n))
    H = np.zeros((3, n))
    R = np.zeros((3, 3))
    Rg = np.zeros((3, 3))
    for i in range(3):
        R[i, i] = r_zupt
        Rg[i, i] = r_zaru
    y = np.zeros(3)
    zz = np.zeros((3, 3))
    C0 = np.zeros((3, 3))
    M = np.zeros((3, 3))
    N = np.zeros((3, 3))
    PHt = np.zeros((n, 3))
    S = np.zeros((3, 3))
    K = np.zeros((n, 3))
    L = np.zeros((3, 3))
    w3 = np.zeros(3)
    HP = np.zeros((3, n))
    TH = np.zeros((n, 3))
    zero = np.zeros(n)
    dx = np.zeros(n)
    for k in range(dt.shape[0]):
        h = dt[k]
        nominal_step(p, v, q, f[k], w[k], ba, bg, h, gravity, p, v, q, C)  # step 1
        error_transition(C, f[k], ba, h, Phi)  # Φ = I + F Δt + F² Δt²/2
        process_noise(C, h, noise[0], noise[1], noise[2], noise[3], Qd)  # Q_d
        phi_p_phit(Phi, P, T, A)  # A = Φ P Φᵀ  (δx⁻ = Φ 0 = 0)
        lam = nan
        nis = nan
        for i in range(3):
            gain_out[k, i] = nan
        if rec_cov_on:  # Φ_k = Φ(C_m, f − b_a, Δt): b_a is the one the step used
            for i in range(3):
                for j in range(3):
                    rec_phi[k, 3 * i + j] = C[i, j]
                rec_phi[k, 9 + i] = f[k, i] - ba[i]
            rec_phi[k, 12] = h
        if rec_dx_on:
            for i in range(n):
                rec_dx[k, i] = 0.0
        if not still[k]:  # predict only: P⁻ = Φ P Φᵀ + Q_d, symmetrised
            prior_covariance(1.0, A, Qd, T)
            for i in range(n):
                for j in range(n):
                    P[i, j] = (T[i, j] + T[j, i]) / 2.0
            if rec_cov_on:
                pack_upper(P, rec_Pp[k])  # P⁻_k (= P_k: no update)
        else:
            zupt_measurement(v, H, y)  # (8) z = y − H δx⁻ = 0 − v
            for a in range(3):
                for b in range(3):
                    zz[a, b] = y[a] * y[b]
            c0_update(zz, c0_kind, c0_b, c0, D1, wsum, wbuf, C0)  # (11)-(14)
            mn_matrices(H, A, Qd, C0, R, beta, M, N)  # (16), (17)
            lam = fading_factor_of(policy, fading, lambda_max, warmup, c0, M, N, R)
            prior_covariance_masked(lam, fade, A, Qd, Pp)  # (7) on the faded block
            if rec_cov_on:
                pack_upper(Pp, rec_Pp[k])  # P⁻_k, before joseph uses Pp as scratch
            nis = gain(Pp, H, R, y, PHt, S, K, L, w3)  # (9) S, K = P⁻ Hᵀ S⁻¹
            correct_state(zero, K, y, dx)  # δx = 0 + K z
            joseph(Pp, K, H, R, T, HP, TH, P)  # Joseph form, symmetrised
            inject(p, v, q, ba, bg, dx)  # step 4, then δx = 0
            if rec_dx_on:
                for i in range(n):
                    rec_dx[k, i] = dx[i]
            for i in range(3):
                gain_out[k, i] = K[I_V + i, i]
            c0[C0_LAM] = lam
            c0[C0_NUPD] += 1
            if zaru[k]:  # step 5: zero angular rate, unfaded, gated
                zaru_measurement(w[k], bg, H, y)
                for i in range(n):
                    for j in range(n):
                        Pp[i, j] = P[i, j]
                if gain(Pp, H, Rg, y, PHt, S, K, L, w3) <= zaru_gate:  # NIS: still turning?
                    correct_state(zero, K, y, dx)
                    joseph(Pp, K, H, Rg, T, HP, TH, P)
                    inject(p, v, q, ba, bg, dx)
                    if rec_dx_on:  # δx_inj,k = δx_zupt + δx_zaru (first order in δθ)
                        for i in range(n):
                            rec_dx[k, i] += dx[i]
        if rec_cov_on:
            pack_upper(P, rec_P[k])  # P_k
        lam_out[k] = lam
        nis_out[k] = nis
        for i in range(3):
            nav_out[k, i] = p[i]
            nav_out[k, 3 + i] = v[i]
            nav_out[k, 10 + i] = ba[i]
            nav_out[k, 13 + i] = bg[i]
        for i in range(4):
            nav_out[k, 6 + i] = q[i]
    nom[0:3] = p
    nom[3:6] = v
    nom[6:10] = q
    nom[10:13] = ba
    nom[13:16] = bg


def unaided_loop(
    dt: np.ndarray, f: np.ndarray, w: np.ndarray, gravity: float, nom: np.ndarray, v_out: np.ndarray
) -> None:
    """Strapdown integration alone (step 1, no updates) from nom (16,) (updated in place):
    the velocity (N, 3) m/s that integration without zero-velocity updates gives."""
    p = nom[0:3].copy()
    v = nom[3:6].copy()
    q = nom[6:10].copy()
    ba = nom[10:13].copy()
    bg = nom[13:16].copy()
    C = np.zeros((3, 3))
    for k in range(dt.shape[0]):
        nominal_step(p, v, q, f[k], w[k], ba, bg, dt[k], gravity, p, v, q, C)
        for i in range(3):
            v_out[k, i] = v[i]
    nom[0:3] = p
    nom[3:6] = v
    nom[6:10] = q


def unaided_kernel() -> Callable:
    """The compiled ``unaided_loop`` (numba) if available, else the plain one."""
    return compiled(unaided_loop, strapdown.PER_SAMPLE)


def ins_kernel() -> Callable:
    """The compiled ``ins_loop`` (numba) if available, else the plain one."""
    return compiled(ins_loop, recursion.HELPERS + strapdown.PER_SAMPLE)


#: ``InsBank.record`` values: nothing; the injected δx only (``--smooth linear``);
#: everything the RTS pass needs (``--smooth rts``)
RECORD_NONE, RECORD_INJECTIONS, RECORD_ALL = "none", "injections", "all"


@dataclass(frozen=True)
class InsRecorded:
    """What one filter's forward pass recorded per sample (``ins_loop``'s rec_*), N rows
    (NaN before the alignment). dx (N, 15): δx injected at the sample (0 without an
    update). With ``RECORD_ALL`` also P (N, 120) and P_prior (N, 120): the posterior
    and prior covariances packed (``strapdown.pack_upper``), phi (N, 13): C_m (9),
    f − b_a (3) m/s², Δt s, which rebuild Φ_k (``strapdown.error_transition``);
    with ``RECORD_INJECTIONS`` these have 0 rows."""

    dx: np.ndarray
    P: np.ndarray
    P_prior: np.ndarray
    phi: np.ndarray


@dataclass(frozen=True)
class InsOutput:
    """One filter's per-sample navigation for a chunk of N samples (NaN before alignment).

    The fields of ``bank.FilterOutput`` (so the summary and the estimates writer read
    any model alike): x (N, 3) velocity v, m/s, nav frame; lam (N, 3) and nis (N, 3)
    of the zero-velocity updates (the one λ repeated per axis; NaN without an
    update); gain (N, 3) the velocity gain K_vv of each axis (NaN without an update);
    bias (N, 3) accelerometer bias b_a, m/s², body frame. Then the strapdown's own:
    p (N, 3) position, m, nav frame (level, z up, x the initial heading); q (N, 4)
    attitude b→n; rpy (N, 3) roll, pitch, yaw, rad (ZYX); gyro_bias (N, 3) b_g, rad/s;
    recorded: ``InsRecorded`` when the bank records (``InsBank.record``), else None.
    """

    x: np.ndarray
    lam: np.ndarray
    gain: np.ndarray
    nis: np.ndarray
    bias: np.ndarray
    p: np.ndarray
    q: np.ndarray
    rpy: np.ndarray
    gyro_bias: np.ndarray
    recorded: InsRecorded | None = None

    @property
    def v(self) -> np.ndarray:
        """Velocity (N, 3), m/s, nav frame (= x)."""
        return self.x

    @property
    def accel_bias(self) -> np.ndarray:
        """Accelerometer bias (N, 3), m/s², body frame (= bias)."""
        return self.bias


def euler_loop(q: np.ndarray, out: np.ndarray) -> None:
    """out (N, 3) = roll, pitch, yaw (rad, ``strapdown.quat_to_euler``) of q (N, 4);
    rows whose q is NaN are NaN."""
    e = np.empty(3)
    for k in range(q.shape[0]):
        if np.isfinite(q[k, 0]):
            quat_to_euler(q[k], e)
            for i in range(3):
                out[k, i] = e[i]
        else:
            for i in range(3):
                out[k, i] = np.nan


def rest_loop(
    dt: np.ndarray, still: np.ndarray, start: int, run: float, after_s: float, zaru: np.ndarray
) -> float:
    """The zero-rate update mask: from sample ``start`` on, the rest duration
    run ← run + Δt on still samples (0 otherwise), s; zaru[k] = still[k] and
    run ≥ after_s (N,). ``run``: the rest so far at ``start``; returns it at the end."""
    for k in range(start, dt.shape[0]):
        run = run + dt[k] if still[k] else 0.0
        zaru[k] = still[k] and run >= after_s
    return run


def euler_angles(q: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw, rad, of (N, 4) quaternions (NaN rows stay NaN)."""
    out = np.empty((q.shape[0], 3))
    compiled(euler_loop, strapdown.PER_SAMPLE)(q, out)
    return out


class InsBank:
    """Runs ``filters`` on the strapdown model; streaming, alignment shared by all.

    ``process(dt, f, w, still)`` returns ``{label: InsOutput}`` for the chunk's
    rows. Until the first rest of ``config.align_s`` the rows are NaN
    (``aligned_at`` stays None); then every filter starts from the same
    alignment. ``v_free`` (N, 3) is the chunk's velocity from the same alignment
    by integration alone (no updates): what the updates correct. ``record``
    (``RECORD_*``) makes every output carry ``InsRecorded`` for a smoother.
    """

    def __init__(self, config: InsConfig, filters: Sequence[FilterConfig]) -> None:
        filters = tuple(filters)
        if not filters:
            raise ValueError("filters: at least one filter is needed")
        unique_labels(filters)
        self.config = config
        self.filters = filters
        self._kernel = ins_kernel()
        self._unaided = unaided_kernel()
        self.record = RECORD_NONE
        self.reset()

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(f.label for f in self.filters)

    def reset(self) -> None:
        """Forget everything: not aligned, no rest seen."""
        self.aligned_at: int | None = None  # sample index where navigation started
        self.alignment_gravity: float | None = None  # |mean f| of the aligning rest, m/s²
        self._seen = 0  # samples processed
        self._rest_s = 0.0  # duration of the current rest, s
        self._rest_f: list[np.ndarray] = []
        self._rest_w: list[np.ndarray] = []
        self._state: dict[str, tuple[np.ndarray, ...]] = {}
        self._free = np.zeros(16)  # the unaided integration's nominal state
        self.v_free = np.empty((0, 3))

    def _align(self, f_mean: np.ndarray, w_mean: np.ndarray, w_se: np.ndarray) -> None:
        """Start every filter from the rest's mean specific force and rate; w_se (3,)
        rad/s: the standard error of the mean rate (the gyro bias's uncertainty)."""
        q0, bg0 = alignment(f_mean, w_mean)
        self.alignment_gravity = float(np.linalg.norm(f_mean))
        self._free = np.zeros(16)
        self._free[6:10] = q0
        self._free[13:16] = bg0
        for flt in self.filters:
            nom = np.zeros(16)
            nom[6:10] = q0
            nom[13:16] = bg0
            self._state[flt.label] = (
                nom,
                self.config.initial_covariance(w_se),
                *new_c0_state(3, flt.c0_spec.window),
            )

    def process(
        self, dt: np.ndarray, f: np.ndarray, w: np.ndarray, still: np.ndarray
    ) -> dict[str, InsOutput]:
        """Filter one chunk: dt (N,) s, f (N, 3) m/s², w (N, 3) rad/s, still (N,) bool."""
        dt = np.ascontiguousarray(dt, dtype=np.float64)
        f = np.ascontiguousarray(f, dtype=np.float64)
        w = np.ascontiguousarray(w, dtype=np.float64)
        still = np.ascontiguousarray(still, dtype=np.bool_)
        N = dt.shape[0]
        start = 0 if self.aligned_at is not None else self._find_rest(dt, f, w, still)
        # rest durations per sample (for the zero-rate update at long rests)
        zaru = np.zeros(N, dtype=np.bool_)
        run = self._rest_s if self.aligned_at is not None else 0.0
        run = compiled(rest_loop)(dt, still, start, run, self.config.zaru_after_s, zaru)
        if self.aligned_at is not None:
            self._rest_s = run
        out: dict[str, InsOutput] = {}
        cfg = self.config
        for flt in self.filters:
            nav = np.full((N, 16), np.nan)
            lam = np.full(N, np.nan)
            nis = np.full(N, np.nan)
            gain = np.full((N, 3), np.nan)
            rows_dx = N if self.record != RECORD_NONE else 0
            rows_cov = N if self.record == RECORD_ALL else 0
            rec = InsRecorded(
                dx=np.full((rows_dx, STATE_DIM), np.nan),
                P=np.full((rows_cov, PACKED), np.nan),
                P_prior=np.full((rows_cov, PACKED), np.nan),
                phi=np.full((rows_cov, 13), np.nan),
            )
            if start < N:
                nom, P, c0, D1, wsum, wbuf = self._state[flt.label]
                self._kernel(
                    dt[start:], f[start:], w[start:], still[start:], zaru[start:],
                    cfg.gravity_mps2, cfg.noise, cfg.zupt_sigma**2, cfg.zaru_sigma**2,
                    cfg.zaru_gate, FADE,
                    flt.beta, flt.policy_code, flt.fading, flt.lambda_max, flt.c0_spec.code,
                    flt.c0_spec.b, flt.warmup, nom, P, c0, D1, wsum, wbuf,
                    nav[start:], lam[start:], nis[start:], gain[start:],
                    rec.dx[start:], rec.P[start:], rec.P_prior[start:], rec.phi[start:],
                )  # fmt: skip
            out[flt.label] = InsOutput(
                x=nav[:, 3:6],
                lam=np.repeat(lam[:, None], 3, axis=1),
                gain=gain,
                nis=np.repeat(nis[:, None], 3, axis=1),
                bias=nav[:, 10:13],
                p=nav[:, 0:3],
                q=nav[:, 6:10],
                rpy=euler_angles(nav[:, 6:10]),
                gyro_bias=nav[:, 13:16],
                recorded=rec if self.record != RECORD_NONE else None,
            )
        self.v_free = np.full((N, 3), np.nan)
        if start < N:
            self._unaided(dt[start:], f[start:], w[start:], cfg.gravity_mps2, self._free,
                          self.v_free[start:])  # fmt: skip
        self._seen += N
        return out

    def _find_rest(self, dt: np.ndarray, f: np.ndarray, w: np.ndarray, still: np.ndarray) -> int:
        """Before the alignment: follow the current rest; align once it has lasted
        ``align_s`` and return the index of the first sample to navigate (N if not yet)."""
        N = dt.shape[0]
        for k in range(N):
            if not still[k]:
                self._rest_s = 0.0
                self._rest_f, self._rest_w = [], []
                continue
            self._rest_s += dt[k]
            self._rest_f.append(f[k])
            self._rest_w.append(w[k])
            if self._rest_s >= self.config.align_s:
                w_rest = np.array(self._rest_w)
                w_se = np.std(w_rest, axis=0) / math.sqrt(w_rest.shape[0])  # σ/√n
                self._align(np.mean(self._rest_f, axis=0), w_rest.mean(axis=0), w_se)
                self.aligned_at = self._seen + k + 1
                self._rest_f, self._rest_w = [], []
                return k + 1
        return N
