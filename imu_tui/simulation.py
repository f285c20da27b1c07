"""The one seeded simulated IMU behind ``--demo``, ``--emulate`` and ``--simulate``.

A :class:`Simulator` is an endless stream: ``sim.next(n)`` returns the next
``n`` samples as a :class:`SimChunk`, and the stream does not depend on how it
is cut into chunks (``next(3)`` then ``next(5)`` gives exactly the numbers of
``next(8)``). Sample ``k`` is taken at ``t_k = k / rate_hz`` seconds.

Truth (what the board really did), per sample, sensor frame (x, y, z)::

    a_k          kinematic acceleration, m/s^2 (point value at t_k)
    v_k          velocity, m/s; the exact integral of the piecewise-linear a(t):
                 v_k = v_{k-1} + ½ (a_{k-1} + a_k) Δt,   v_0 = 0        (trapezoid)
    u_k          unit vector pointing up, seen in the sensor frame
    f_k = a_k + g u_k     specific force, what an ideal accelerometer reads (+1 g up)
    ω_k          angular rate, rad/s (non-zero only in six-position turns)

The trapezoid is the integral the pipeline uses for "measured velocity", so an
error-free sensor gives a measured velocity equal to ``vel_true_mps`` up to
rounding. The flat scenarios (bench, thesis-ramp, white-accel) keep z up.

Sensor model (per axis, :class:`SensorModel`), accelerometer::

    b_k     = b_{k-1} + σ_b √Δt n'_k,  b_0 = bias + σ_b √Δt n'_0      (bias random walk)
    f_meas  = K f_k + b_k + σ n_k,   σ = noise_density √rate_hz       (white noise)
    K       = diag(1 + scale_error) · A,  A = [[1, m0, m1], [0, 1, m2], [0, 0, 1]]
    raw     = profile.accel_from_si(f_meas)      (rounded to counts, clipped to range)
    accel_mps2 = profile.accel_to_si(raw)

with n, n' independent N(0, 1); the gyro likewise (its own bias, scale error,
misalignment, density and bias random walk). A calibration that inverts the
model is ``a = K⁻¹ (a_raw_si − bias)`` (:meth:`SensorModel.accel_matrix`).

Scenarios (``SCENARIOS``; parameters in :class:`Motion`):

- ``bench``: flat on a table; rest, then strokes +x, −x, +y, −y (each back
  stroke mirrors its forward stroke), separated by stops of a few seconds,
  repeating. A stroke of duration T = N/rate has
  a(t) = ±v_pk (π/T) sin(2π t/T), so v ≈ ±v_pk sin²(π t/T) and v returns to
  exactly 0 at the end (N whole samples, and v is set to 0.0 in every stop).
- ``thesis-ramp``: a = j t on x and y (steadily increasing; v = j t²/2, a parabola;
  with the default j = 0.02 m/s³ the ±2 g range clips the x axis after ~16 min).
- ``white-accel``: a_k ~ N(0, σ_w²) per sample on x and y (σ_w = 1 m/s²). The
  trapezoid makes the velocity steps ½ (a_{k-1} + a_k) Δt (MA(1)), whose
  long-run variance is σ_w² Δt² per step: the default ``--q 1.0`` is the
  "right model" of the thesis's comparison.
- ``static``: rest in one orientation (``Motion.up``), for Allan deviation.
- ``six-position``: rest with +z, +x, +y, −z, −x, −y up in turn (each a quarter
  turn from the last), turning smoothly between them (θ(τ) = (π/4)(1 − cos πτ)),
  then back to +z and round again. During a turn from up-vector u_a to u_b the
  gyro truth is ω = −θ'(t) n with n = u_a × u_b.

Scenarios that turn (``NAV_SCENARIOS``; parameters in :class:`NavMotion`) carry
full navigation truth, in the nav frame of ``imu_tui.estimation.strapdown`` (local
level, z up, x = the board's initial x axis projected on the horizontal, so the
initial yaw is 0):

- ``walk``: a foot-mounted IMU: stances of 0.15–0.35 s with the foot flat, swings of
  0.75–0.95 s with the pitch going to ±40° (toe down, then toe up) and a little roll,
  strides of 1.2–1.5 m, a closed rectangular loop (long sides of 5–8 strides, short
  sides of 2–4, 90° turns done during a swing), a rest, then the next loop. The loop
  closes exactly (the far sides mirror the near ones), so p returns to the start.
  The board sits on the foot with a small fixed tilt (``walk_mount_rad``).
- ``carry``: hand-held: stops of 1–3 s, then moves of 1–2.5 s of 0.3–1.2 m (and a
  little up or down) while turning by up to ±90° in yaw and tilting by up to ±25°.
- ``turntable``: rotation only (about body x, y, z, then random axes, by ±90°,
  ±180° or 360°), rests between; v ≡ 0 and p ≡ 0.

Their truth is a piecewise motion sampled exactly: over each interval
(t_{k−1}, t_k] the body turns at the constant rate ω_k and the nav-frame
acceleration is the constant a_n,k; the poses q_k (designed smooth, then
ω_k = log(q_{k−1}* ⊗ q_k)/Δt) and velocities v_k are the designed ones, and::

    a_n,k = (v_k − v_{k−1}) / Δt,      p_k = p_{k−1} + v_{k−1} Δt + ½ a_n,k Δt²
    f_k   = C_mᵀ (a_n,k + g ẑ),        C_m = C(q_{k−1} ⊗ exp(½ ω_k Δt))

i.e. the accelerometer sample is the body-frame specific force at the interval's
midpoint and the gyro sample the interval's rate: the rules of
``strapdown.nominal_step``, so a strapdown run on error-free samples reproduces
p, v, q to rounding. ``vel_true_mps`` is then the nav-frame velocity;
``pos_true_m``, ``quat_true`` (body → nav, [w, x, y, z]) and ``rpy_true_rad`` (ZYX)
are set (they are NaN for the other scenarios, whose truth is in the sensor
frame). Foot rates reach ~520 °/s, beyond a real ±245 °/s gyro (the profiles
clip only the accelerometer, so the default profile passes them on), and the specific
force stays under 1.8 g; for realism simulate ``walk`` with a wide profile, e.g.
``SensorModel(profile="minimu9v5:accel=4g,gyro=1000dps")``.

Randomness: one ``numpy.random.SeedSequence(seed)`` spawns independent
generators for the motion (the bench plan, the white acceleration) and for
each sensor noise, so each is drawn in stream order whatever the chunk sizes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from imu_tui.estimation import strapdown as sd
from imu_tui.io.profiles import STANDARD_GRAVITY, SensorProfile, get_profile
from imu_tui.units import RAD_PER_DEG

SCENARIOS: dict[str, str] = {
    "bench": "flat on a table: rest, then strokes along x and y separated by stops",
    "thesis-ramp": "steadily increasing acceleration on x and y (velocity is a parabola)",
    "white-accel": "white-noise acceleration on x and y",
    "static": "long rest in one orientation",
    "six-position": "rest with each of +z, +x, +y, -z, -x, -y up in turn, turns between",
    "walk": "foot-mounted gait: short stances, pitching swings, a closed rectangular loop",
    "carry": "hand-held: moves of about a metre while turning and tilting, stops between",
    "turntable": "rotation only about various axes, rests between; the board stays put",
}

#: scenarios with nav-frame truth (position, attitude) from a turning board
NAV_SCENARIOS = ("walk", "carry", "turntable")

#: recording columns of ``SimChunk.nav_truth()`` (after the writer's six truth columns)
NAV_TRUTH_COLUMNS: tuple[str, ...] = (
    "gx_true_radps",
    "gy_true_radps",
    "gz_true_radps",
    "px_true_m",
    "py_true_m",
    "pz_true_m",
    "roll_true_rad",
    "pitch_true_rad",
    "yaw_true_rad",
)

_AXIS = {"x": 0, "y": 1, "z": 2}
_G_MG = STANDARD_GRAVITY * 1e-3  # m/s^2 per mg
_DPS = RAD_PER_DEG  # rad/s per °/s


def _axis_vector(spec: str, name: str = "up") -> np.ndarray:
    """``"+z"`` / ``"-x"`` -> unit vector (3,)."""
    text = spec.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    axis = text.lstrip("+-")
    if axis not in _AXIS or len(text) - len(axis) > 1:
        raise ValueError(f"{name} must be one of +x, -x, +y, -y, +z, -z, got {spec!r}")
    vec = np.zeros(3)
    vec[_AXIS[axis]] = sign
    return vec


def _vec3(value: float | tuple[float, ...], name: str) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (ValueError, TypeError):
        raise ValueError(f"{name} must be a number or 3 numbers (x, y, z), got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


@dataclass(frozen=True)
class SensorModel:
    """Errors of a simulated 3-axis accelerometer + gyro (per axis; scalars broadcast).

    Defaults resemble a Pololu MinIMU-9 v5 (LSM6DS33 at ±2 g, ±245 °/s) before
    calibration: accelerometer noise density 90 µg/√Hz (datasheet, "normal
    mode"), zero-g offsets of tens of mg (datasheet: ±40 mg typical), a few
    0.1 % of scale error and a few mrad of cross-axis misalignment (datasheet
    sensitivity tolerance and cross-axis sensitivity of order 1 %), a slow
    bias random walk of 50 µ(m/s^2)/√s; gyro rate noise density 7 mdps/√Hz
    (datasheet), zero-rate offsets of about 1 °/s.

    Attributes:
        bias_mps2: accelerometer bias at t = 0, m/s^2, (3,).
        scale_error: relative scale error per axis (0.01 = 1 %), (3,).
        misalignment_rad: cross-axis terms (m0, m1, m2) of A (module docstring), rad.
        noise_density: white noise density, m/s^2/√Hz (std per sample = density·√rate).
        bias_rw: bias random-walk density, m/s^3/√Hz (bias std grows as bias_rw·√t).
        gyro_bias_radps, gyro_scale_error, gyro_misalignment_rad, gyro_noise_density
            (rad/s/√Hz), gyro_bias_rw (rad/s^2/√Hz): the gyro's counterparts.
        profile: sensor profile spec the counts are quantised to (``get_profile``).
    """

    bias_mps2: tuple[float, ...] | float = (25 * _G_MG, -18 * _G_MG, 36 * _G_MG)
    scale_error: tuple[float, ...] | float = (0.006, -0.004, 0.008)
    misalignment_rad: tuple[float, ...] | float = (0.002, -0.003, 0.0015)
    noise_density: tuple[float, ...] | float = 90e-6 * STANDARD_GRAVITY
    bias_rw: tuple[float, ...] | float = 5e-5
    gyro_bias_radps: tuple[float, ...] | float = (0.9 * _DPS, -0.6 * _DPS, 1.2 * _DPS)
    gyro_scale_error: tuple[float, ...] | float = (0.003, -0.002, 0.004)
    gyro_misalignment_rad: tuple[float, ...] | float = (0.001, 0.002, -0.001)
    gyro_noise_density: tuple[float, ...] | float = 7e-3 * _DPS
    gyro_bias_rw: tuple[float, ...] | float = 1e-5
    profile: str = "minimu9v5"

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "profile":
                continue
            arr = _vec3(getattr(self, f.name), f.name)
            if f.name.endswith(("noise_density", "bias_rw")) and np.any(arr < 0):
                raise ValueError(f"{f.name} must be >= 0, got {getattr(self, f.name)!r}")
            if "scale_error" in f.name and np.any(arr <= -1):
                raise ValueError(f"{f.name} must be > -1, got {getattr(self, f.name)!r}")
        get_profile(self.profile)  # ValueError naming an unknown profile

    @classmethod
    def ideal(cls, profile: str = "si") -> SensorModel:
        """No errors at all (with ``profile="si"`` not even quantisation)."""
        zero = (0.0, 0.0, 0.0)
        return cls(
            bias_mps2=zero,
            scale_error=zero,
            misalignment_rad=zero,
            noise_density=0.0,
            bias_rw=0.0,
            gyro_bias_radps=zero,
            gyro_scale_error=zero,
            gyro_misalignment_rad=zero,
            gyro_noise_density=0.0,
            gyro_bias_rw=0.0,
            profile=profile,
        )

    @classmethod
    def calibrated(cls, profile: str = "minimu9v5:accel=4g,gyro=1000dps") -> SensorModel:
        """A board after calibration: small residual biases (≈ 1 mg, 0.6 °/s), no scale
        or misalignment errors, the default noise; wide ranges, since foot rates reach
        ≈ 500 °/s."""
        zero = (0.0, 0.0, 0.0)
        return cls(
            bias_mps2=(0.01, -0.01, 0.005),
            gyro_bias_radps=(0.01, 0.005, -0.01),
            scale_error=zero,
            misalignment_rad=zero,
            gyro_scale_error=zero,
            gyro_misalignment_rad=zero,
            profile=profile,
        )

    def with_(self, **changes: object) -> SensorModel:
        """A copy with some fields changed, e.g. ``SensorModel().with_(bias_mps2=0.05)``."""
        return replace(self, **changes)

    def vec(self, name: str) -> np.ndarray:
        """Field ``name`` as a float array (3,)."""
        return _vec3(getattr(self, name), name)

    @staticmethod
    def _matrix(scale: np.ndarray, mis: np.ndarray) -> np.ndarray:
        A = np.array([[1.0, mis[0], mis[1]], [0.0, 1.0, mis[2]], [0.0, 0.0, 1.0]])
        return np.diag(1.0 + scale) @ A

    def accel_matrix(self) -> np.ndarray:
        """K = diag(1 + scale_error) · A (3, 3): f_meas = K f + b + noise."""
        return self._matrix(self.vec("scale_error"), self.vec("misalignment_rad"))

    def gyro_matrix(self) -> np.ndarray:
        """The gyro's K (3, 3)."""
        return self._matrix(self.vec("gyro_scale_error"), self.vec("gyro_misalignment_rad"))

    def to_dict(self) -> dict:
        """Plain JSON-able dict (for the recording sidecar)."""
        out = {}
        for key, value in asdict(self).items():
            out[key] = value if isinstance(value, str) else self.vec(key).tolist()
        return out


def _pair(value: tuple[float, float], name: str, low: float = 0.0) -> None:
    if len(value) != 2 or not (low < value[0] <= value[1] < math.inf):
        raise ValueError(f"{name} must be (lo, hi) with {low} < lo <= hi, got {value!r}")


@dataclass(frozen=True)
class Motion:
    """Parameters of the scenarios' motion (truth); every default is a bench-like figure.

    Attributes:
        rest_s: bench: rest before the first stroke, s.
        stop_s: bench: (lo, hi) duration of each stop, s, drawn uniformly.
        stroke_speed_mps: bench: (lo, hi) peak speed of a stroke, m/s.
        stroke_accel_mps2: bench: (lo, hi) peak acceleration of a stroke, m/s^2.
        ramp_jerk_mps3: thesis-ramp: a = jerk·t per axis (x, y, z), m/s^3.
        white_std_mps2: white-accel: std of the acceleration per sample, m/s^2.
        white_axes: white-accel: axes that move, e.g. ``"xy"``.
        up: static: the axis pointing up (``"+z"``, ``"-x"``, ...).
        pose_s: six-position: rest in each pose, s.
        turn_s: six-position: duration of each quarter turn, s.
    """

    rest_s: float = 3.0
    stop_s: tuple[float, float] = (2.0, 4.0)
    stroke_speed_mps: tuple[float, float] = (0.3, 1.0)
    stroke_accel_mps2: tuple[float, float] = (0.5, 2.0)
    ramp_jerk_mps3: tuple[float, float, float] = (0.02, 0.01, 0.0)
    white_std_mps2: float = 1.0
    white_axes: str = "xy"
    up: str = "+z"
    pose_s: float = 8.0
    turn_s: float = 2.0

    def __post_init__(self) -> None:
        if not self.rest_s >= 0:
            raise ValueError(f"rest_s must be >= 0 s, got {self.rest_s!r}")
        _pair(self.stop_s, "stop_s", low=-1e-300)
        _pair(self.stroke_speed_mps, "stroke_speed_mps")
        _pair(self.stroke_accel_mps2, "stroke_accel_mps2")
        _vec3(self.ramp_jerk_mps3, "ramp_jerk_mps3")
        if not self.white_std_mps2 >= 0:
            raise ValueError(f"white_std_mps2 must be >= 0, got {self.white_std_mps2!r}")
        if not self.white_axes or any(c not in _AXIS for c in self.white_axes):
            raise ValueError(f"white_axes must be letters of 'xyz', got {self.white_axes!r}")
        _axis_vector(self.up)
        if not (self.pose_s > 0 and self.turn_s > 0):
            raise ValueError("pose_s and turn_s must be > 0 s")

    def with_(self, **changes: object) -> Motion:
        """A copy with some fields changed, e.g. ``Motion().with_(stop_s=(2.0, 3.0))``."""
        return replace(self, **changes)


@dataclass(frozen=True)
class NavMotion:
    """Parameters of the turning scenarios (``NAV_SCENARIOS``); (lo, hi) pairs are drawn
    uniformly per stride / move.

    Attributes:
        rest_s: rest at the start (and, for walk, after each loop), s.
        walk_stance_s: duration of a stance (foot flat, v = 0, ω = 0), s.
        walk_swing_s: duration of a swing, s.
        walk_stride_m: stride length (displacement of the foot per stride), m.
        walk_pitch_deg: peak foot pitch in a swing (toe down, then toe up), °.
        walk_roll_deg: peak foot roll in a swing, °.
        walk_clearance_m: peak height of the foot in a swing, m.
        walk_long_side: (lo, hi) strides on the long sides of the loop (integers).
        walk_short_side: (lo, hi) strides on the short sides (integers).
        walk_mount_rad: (roll, pitch) of the board on the foot, rad (yaw 0).
        carry_stop_s: duration of a stop, s.
        carry_move_s: duration of a move, s.
        carry_dist_m: horizontal distance of a move, m.
        carry_tilt_deg: largest roll and pitch of the hand-held board, °.
        carry_turn_deg: largest yaw change in a move, °.
        turntable_hold_s: rest between rotations, s.
        turntable_turn_s: duration of a rotation, s.
    """

    rest_s: float = 2.0
    walk_stance_s: tuple[float, float] = (0.15, 0.35)
    walk_swing_s: tuple[float, float] = (0.75, 0.95)
    walk_stride_m: tuple[float, float] = (1.2, 1.5)
    walk_pitch_deg: float = 40.0
    walk_roll_deg: float = 5.0
    walk_clearance_m: float = 0.12
    walk_long_side: tuple[int, int] = (5, 8)
    walk_short_side: tuple[int, int] = (2, 4)
    walk_mount_rad: tuple[float, float] = (0.05, -0.08)
    carry_stop_s: tuple[float, float] = (1.0, 3.0)
    carry_move_s: tuple[float, float] = (1.0, 2.5)
    carry_dist_m: tuple[float, float] = (0.3, 1.2)
    carry_tilt_deg: float = 25.0
    carry_turn_deg: float = 90.0
    turntable_hold_s: float = 2.0
    turntable_turn_s: tuple[float, float] = (2.0, 4.0)

    def __post_init__(self) -> None:
        if not self.rest_s >= 0:
            raise ValueError(f"rest_s must be >= 0 s, got {self.rest_s!r}")
        for name in (
            "walk_stance_s",
            "walk_swing_s",
            "walk_stride_m",
            "carry_stop_s",
            "carry_move_s",
            "carry_dist_m",
            "turntable_turn_s",
        ):
            _pair(getattr(self, name), name)
        for name in ("walk_long_side", "walk_short_side"):
            lo, hi = getattr(self, name)
            if not (int(lo) == lo and int(hi) == hi and 1 <= lo <= hi):
                raise ValueError(f"{name} must be integers (lo, hi), 1 <= lo <= hi")
        if not self.turntable_hold_s >= 0:
            raise ValueError("turntable_hold_s must be >= 0 s")
        if len(self.walk_mount_rad) != 2:
            raise ValueError("walk_mount_rad must be (roll, pitch) in rad")

    def with_(self, **changes: object) -> NavMotion:
        """A copy with some fields changed."""
        return replace(self, **changes)


@dataclass
class SimChunk:
    """``n`` consecutive samples of the simulated IMU (all numpy arrays, n rows).

    Attributes:
        t_s: (n,) time, s (k / rate_hz).
        seq: (n,) int sample index k.
        accel_raw: (n, 3) accelerometer counts as the board prints them (int64;
            float for the ``si`` profile).
        gyro_raw: (n, 3) gyro counts.
        accel_mps2: (n, 3) = profile.accel_to_si(accel_raw), m/s^2.
        gyro_radps: (n, 3) = profile.gyro_to_si(gyro_raw), rad/s (NaN without a gyro).
        accel_true_mps2: (n, 3) specific force free of sensor errors, m/s^2 (+g up).
        vel_true_mps: (n, 3) true velocity, m/s.
        gyro_true_radps: (n, 3) true angular rate, rad/s (body frame; for the
            ``NAV_SCENARIOS`` the constant rate over (t_{k−1}, t_k]).
        still: (n,) bool, the board is at rest (v = 0, a = 0, ω = 0).
        pos_true_m: (n, 3) nav-frame position, m, from 0 at t = 0 (``NAV_SCENARIOS``;
            NaN for the others).
        quat_true: (n, 4) attitude q = [w, x, y, z], body → nav, w >= 0 (NaN where
            there is no nav truth).
        rpy_true_rad: (n, 3) the same attitude as ZYX roll, pitch, yaw, rad (NaN where
            there is no nav truth).
    """

    t_s: np.ndarray
    seq: np.ndarray
    accel_raw: np.ndarray
    gyro_raw: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray
    accel_true_mps2: np.ndarray
    vel_true_mps: np.ndarray
    gyro_true_radps: np.ndarray
    still: np.ndarray
    pos_true_m: np.ndarray
    quat_true: np.ndarray
    rpy_true_rad: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def nav_truth(self) -> np.ndarray:
        """(n, 9) the columns ``NAV_TRUTH_COLUMNS``: true body rate (rad/s), nav
        position (m) and ZYX roll, pitch, yaw (rad); NaN where there is no nav truth."""
        return np.hstack([self.gyro_true_radps, self.pos_true_m, self.rpy_true_rad])

    @staticmethod
    def concat(chunks: list[SimChunk]) -> SimChunk:
        """One chunk from several consecutive ones."""
        names = [f.name for f in fields(SimChunk)]
        return SimChunk(**{k: np.concatenate([getattr(c, k) for c in chunks]) for k in names})


@dataclass
class _Segment:
    """A planned piece of motion: samples [k0, k0 + n) with per-sample truth arrays.

    ``accel``/``vel``/``omega`` are (n, 3); ``up`` is (n, 3); None means zero
    (accel, vel, omega) or the scenario's constant up vector. ``pos`` (n, 3),
    ``quat`` (n, 4) and ``rpy`` (n, 3) are the nav truth (None: NaN).
    """

    k0: int
    n: int
    accel: np.ndarray | None = None
    vel: np.ndarray | None = None
    up: np.ndarray | None = None
    omega: np.ndarray | None = None
    pos: np.ndarray | None = None
    quat: np.ndarray | None = None
    rpy: np.ndarray | None = None


class _Planner:
    """Base of the scenario planners: truth for samples [k, k + n) in stream order."""

    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        self.rate_hz = rate_hz
        self.dt = 1.0 / rate_hz
        self.motion = motion
        self.rng = rng
        self.up0 = np.array([0.0, 0.0, 1.0])

    def truth(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(a (n,3) m/s^2, v (n,3) m/s, up (n,3), omega (n,3) rad/s) for samples k..k+n-1."""
        z = np.zeros((n, 3))
        return z, z.copy(), np.broadcast_to(self.up0, (n, 3)).copy(), z.copy()

    def nav_pose(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p (n,3) m, q (n,4), rpy (n,3) rad) nav truth for samples k..k+n-1 (after
        ``truth`` for the same samples); NaN where the scenario has none."""
        return np.full((n, 3), np.nan), np.full((n, 4), np.nan), np.full((n, 3), np.nan)


class _StaticPlanner(_Planner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        super().__init__(rate_hz, motion, rng)
        self.up0 = _axis_vector(motion.up)


class _SegmentPlanner(_Planner):
    """Scenarios made of planned segments (bench, six-position); segments are
    planned lazily in order, so the plan does not depend on the chunk sizes."""

    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        super().__init__(rate_hz, motion, rng)
        self.segments: list[_Segment] = []
        self.end = 0  # first sample not yet planned

    def _plan_next(self) -> list[_Segment]:
        raise NotImplementedError

    def truth(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        while self.end < k + n:
            for seg in self._plan_next():
                self.segments.append(seg)
                self.end = seg.k0 + seg.n
        self.segments = [s for s in self.segments if s.k0 + s.n > k]  # drop the past
        a, v, up, w = super().truth(k, n)
        for seg in self.segments:
            lo, hi = max(seg.k0, k), min(seg.k0 + seg.n, k + n)
            if lo >= hi:
                continue
            src, dst = slice(lo - seg.k0, hi - seg.k0), slice(lo - k, hi - k)
            for out, arr in ((a, seg.accel), (v, seg.vel), (up, seg.up), (w, seg.omega)):
                if arr is not None:
                    out[dst] = arr[src]
        return a, v, up, w

    def nav_pose(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, q, rpy = super().nav_pose(k, n)
        for seg in self.segments:
            lo, hi = max(seg.k0, k), min(seg.k0 + seg.n, k + n)
            if lo >= hi:
                continue
            src, dst = slice(lo - seg.k0, hi - seg.k0), slice(lo - k, hi - k)
            for out, arr in ((p, seg.pos), (q, seg.quat), (rpy, seg.rpy)):
                if arr is not None:
                    out[dst] = arr[src]
        return p, q, rpy


class _BenchPlanner(_SegmentPlanner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        super().__init__(rate_hz, motion, rng)
        self.next_axis = 0
        self.started = False

    def _samples(self, seconds: float) -> int:
        return max(1, int(round(seconds * self.rate_hz)))

    def _stroke(self, k0: int, axis: int, sign: float, v_pk: float, n: int) -> _Segment:
        T = n * self.dt
        j = np.arange(n)
        acc = sign * v_pk * (math.pi / T) * np.sin(2.0 * math.pi * j / n)
        acc[0] = 0.0
        # v_j = Σ ½ (a_{i-1} + a_i) Δt, from v_0 = 0; the sum over the whole period is 0
        inc = np.concatenate([[0.0], 0.5 * (acc[:-1] + acc[1:]) * self.dt])
        vel = np.cumsum(inc)
        a3, v3 = np.zeros((n, 3)), np.zeros((n, 3))
        a3[:, axis], v3[:, axis] = acc, vel
        return _Segment(k0, n, accel=a3, vel=v3)

    def _plan_next(self) -> list[_Segment]:
        m = self.motion
        k0 = self.end
        if not self.started:
            self.started = True
            if m.rest_s > 0:
                return [_Segment(k0, self._samples(m.rest_s))]
        axis = self.next_axis
        self.next_axis = 1 - axis
        v_pk = float(self.rng.uniform(*m.stroke_speed_mps))
        a_pk = float(self.rng.uniform(*m.stroke_accel_mps2))
        n = max(4, int(round(math.pi * v_pk / a_pk * self.rate_hz)))
        stops = [self._samples(float(self.rng.uniform(*m.stop_s))) for _ in range(2)]
        out = []
        for sign, stop in ((1.0, stops[0]), (-1.0, stops[1])):
            out.append(self._stroke(k0, axis, sign, v_pk, n))
            out.append(_Segment(k0 + n, stop))
            k0 += n + stop
        return out


_POSES = ("+z", "+x", "+y", "-z", "-x", "-y")


class _SixPositionPlanner(_SegmentPlanner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        super().__init__(rate_hz, motion, rng)
        self.pose = 0

    def _plan_next(self) -> list[_Segment]:
        m = self.motion
        k0 = self.end
        ua = _axis_vector(_POSES[self.pose])
        self.pose = (self.pose + 1) % len(_POSES)
        ub = _axis_vector(_POSES[self.pose])
        n_hold = max(1, int(round(m.pose_s * self.rate_hz)))
        n_turn = max(2, int(round(m.turn_s * self.rate_hz)))
        hold = _Segment(k0, n_hold, up=np.broadcast_to(ua, (n_hold, 3)).copy())
        T = n_turn * self.dt
        tau = np.arange(n_turn) / n_turn
        theta = (math.pi / 4.0) * (1.0 - np.cos(math.pi * tau))  # 0 -> π/2
        theta_dot = (math.pi / 4.0) * (math.pi / T) * np.sin(math.pi * tau)  # rad/s
        up = np.cos(theta)[:, None] * ua + np.sin(theta)[:, None] * ub
        axis = np.cross(ua, ub)  # the up vector turns about +axis in the sensor frame,
        omega = -theta_dot[:, None] * axis  # so the board turns about -axis
        turn = _Segment(k0 + n_hold, n_turn, up=up, omega=omega)
        return [hold, turn]


class _RampPlanner(_Planner):
    def truth(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, v, up, w = super().truth(k, n)
        t = (np.arange(k, k + n) / self.rate_hz)[:, None]
        jerk = _vec3(self.motion.ramp_jerk_mps3, "ramp_jerk_mps3")
        a[:] = jerk * t  # a = j t
        v[:] = 0.5 * jerk * t * t  # v = j t²/2 (the trapezoid is exact on a linear a)
        return a, v, up, w


class _WhitePlanner(_Planner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator):
        super().__init__(rate_hz, motion, rng)
        self.cols = [_AXIS[c] for c in dict.fromkeys(motion.white_axes)]
        self.a_prev = np.zeros(3)
        self.v_prev = np.zeros(3)

    def truth(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, v, up, w = super().truth(k, n)
        if n == 0:
            return a, v, up, w
        a[:, self.cols] = self.motion.white_std_mps2 * self.rng.standard_normal((n, len(self.cols)))
        prev = self.a_prev if k > 0 else a[0]
        inc = 0.5 * (np.vstack([prev, a[:-1]]) + a) * self.dt  # ½ (a_{k-1} + a_k) Δt
        if k == 0:
            inc[0] = 0.0  # v_0 = 0
        # sequential sum from the carried velocity: the same additions whatever the chunking
        v[:] = np.cumsum(np.vstack([self.v_prev, inc]), axis=0)[1:]
        self.a_prev, self.v_prev = a[-1].copy(), v[-1].copy()
        return a, v, up, w


class _NavPlanner(_SegmentPlanner):
    """Base of the turning scenarios: segments built from designed poses q_k and nav
    velocities v_k (module docstring), carrying p, v, q from one segment to the next."""

    def __init__(
        self,
        rate_hz: float,
        motion: Motion,
        rng: np.random.Generator,
        nav: NavMotion,
        q0: np.ndarray,
    ):
        super().__init__(rate_hz, motion, rng)
        self.nav = nav
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.q = sd.quat_normalize(q0, np.empty(4))
        self.started = False

    def _samples(self, seconds: float) -> int:
        return max(1, int(round(seconds * self.rate_hz)))

    def _start(self) -> list[_Segment]:
        """The initial rest (once), else nothing."""
        if self.started:
            return []
        self.started = True
        return [self._hold(self.end, self._samples(self.nav.rest_s))] if self.nav.rest_s > 0 else []

    def _hold(self, k0: int, n: int) -> _Segment:
        """n samples at rest in the current pose: v = 0, ω = 0, f = Cᵀ g ẑ."""
        c = sd.quat_to_dcm(self.q, np.empty((3, 3)))
        rpy = sd.quat_to_euler(self.q, np.empty(3))

        def rows(x: np.ndarray) -> np.ndarray:
            return np.tile(x, (n, 1))

        return _Segment(k0, n, up=rows(c[2]), pos=rows(self.p), quat=rows(self.q), rpy=rows(rpy))

    def _move(self, k0: int, quats: np.ndarray, vels: np.ndarray) -> _Segment:
        """Samples k0.. through the designed poses quats (n, 4) with the nav-frame
        velocities vels (n, 3) (the last row 0 when the move ends at rest)."""
        n, dt = quats.shape[0], self.dt
        accel, up, omega, pos, rpy = (np.empty((n, 3)) for _ in range(5))
        quat = np.empty((n, 4))
        qc, qm, h, phi = np.empty(4), np.empty(4), np.empty(4), np.empty(3)
        c = np.empty((3, 3))
        q_prev, v_prev, p_prev = self.q, self.v, self.p
        for j in range(n):
            q = sd.quat_normalize(quats[j], np.empty(4))
            sd.quat_log(sd.quat_mul(sd.quat_conj(q_prev, qc), q, qm), phi)  # ω Δt = log(q⁻* ⊗ q)
            omega[j] = phi / dt
            sd.quat_exp(0.5 * phi, h)
            sd.quat_to_dcm(sd.quat_mul(q_prev, h, qm), c)  # C_m = C(q⁻ ⊗ exp(½ ω Δt))
            a_n = (vels[j] - v_prev) / dt  # a_n = (v_k − v_{k−1}) / Δt
            p_prev = p_prev + v_prev * dt + 0.5 * a_n * dt * dt  # p_k = p + v Δt + ½ a_n Δt²
            accel[j] = a_n[0] * c[0] + a_n[1] * c[1] + a_n[2] * c[2]  # C_mᵀ a_n
            up[j] = c[2]  # C_mᵀ ẑ: f = C_mᵀ (a_n + g ẑ)
            pos[j], quat[j] = p_prev, q
            sd.quat_to_euler(q, rpy[j])
            q_prev, v_prev = q, vels[j].copy()
        self.q, self.v, self.p = q_prev, v_prev, p_prev
        return _Segment(
            k0, n, accel=accel, vel=vels.copy(), up=up, omega=omega, pos=pos, quat=quat, rpy=rpy
        )

    def _ramp(self, seconds: float) -> tuple[int, np.ndarray]:
        """(n, τ_j = j/n for j = 1..n) of a move lasting about ``seconds``."""
        n = max(4, int(round(seconds * self.rate_hz)))
        return n, np.arange(1, n + 1) / n

    @staticmethod
    def _euler_rows(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        out = np.empty((len(roll), 4))
        for j in range(len(roll)):
            sd.euler_to_quat(float(roll[j]), float(pitch[j]), float(yaw[j]), out[j])
        return out


_S_MAX = 3.0 * math.sqrt(3.0) / 8.0  # max of sin(2πτ) sin²(πτ), at τ = 1/3


class _WalkPlanner(_NavPlanner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator, nav: NavMotion):
        roll, pitch = nav.walk_mount_rad
        self.mount = sd.euler_to_quat(float(roll), float(pitch), 0.0, np.empty(4))
        super().__init__(rate_hz, motion, rng, nav, self.mount)
        self.yaw = 0.0  # heading of the foot, rad

    def _stride(self, k0: int, length: float, turn: float, seconds: float) -> _Segment:
        """One swing: length m along the heading yaw + turn/2, the foot yawing by turn
        rad, pitching to ±walk_pitch_deg and lifting by walk_clearance_m."""
        nav = self.nav
        n, tau = self._ramp(seconds)
        T = n * self.dt
        bump = np.sin(math.pi * tau) ** 2
        pitch = math.radians(nav.walk_pitch_deg) * np.sin(2 * math.pi * tau) * bump / _S_MAX
        roll = math.radians(nav.walk_roll_deg) * bump
        yaw = self.yaw + turn * 0.5 * (1.0 - np.cos(math.pi * tau))
        pitch[-1], roll[-1], yaw[-1] = 0.0, 0.0, self.yaw + turn  # the foot lands flat
        foot = self._euler_rows(roll, pitch, yaw)
        quats = np.empty_like(foot)
        for j in range(n):
            sd.quat_mul(foot[j], self.mount, quats[j])  # board = foot ⊗ mount
        heading = self.yaw + 0.5 * turn
        speed = (2.0 * length / T) * bump  # Σ Δt v = length (Σ_j sin²(πj/n) = n/2)
        vels = np.stack(
            [
                speed * math.cos(heading),
                speed * math.sin(heading),
                (math.pi * nav.walk_clearance_m / T) * np.sin(2 * math.pi * tau),
            ],
            axis=1,
        )
        vels[-1] = 0.0
        self.yaw += turn
        return self._move(k0, quats, vels)

    def _plan_next(self) -> list[_Segment]:
        out = self._start()
        if out:
            return out
        nav, rng = self.nav, self.rng
        k0 = self.end
        sign = 1.0 if rng.random() < 0.5 else -1.0  # left or right turns this loop
        long = rng.uniform(
            *nav.walk_stride_m, int(rng.integers(*nav.walk_long_side, endpoint=True))
        )
        short = rng.uniform(
            *nav.walk_stride_m, int(rng.integers(*nav.walk_short_side, endpoint=True))
        )
        turn_len = float(rng.uniform(*nav.walk_stride_m))
        # the far sides mirror the near ones and every turn stride has the same length,
        # so the four sides and the four diagonal turn strides sum to exactly zero
        for side in (long, short, long[::-1], short[::-1]):
            strides = [(float(length), 0.0) for length in side] + [(turn_len, sign * math.pi / 2)]
            for length, turn in strides:
                stance = self._samples(float(rng.uniform(*nav.walk_stance_s)))
                out.append(self._hold(k0, stance))
                k0 += stance
                out.append(self._stride(k0, length, turn, float(rng.uniform(*nav.walk_swing_s))))
                k0 += out[-1].n
        out.append(self._hold(k0, self._samples(nav.rest_s)))
        return out


class _CarryPlanner(_NavPlanner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator, nav: NavMotion):
        tilt = math.radians(nav.carry_tilt_deg)
        roll, pitch = (float(x) for x in rng.uniform(-0.4 * tilt, 0.4 * tilt, 2))
        self.rpy = np.array([roll, pitch, 0.0])  # yaw 0 at the start: the nav x axis
        super().__init__(rate_hz, motion, rng, nav, sd.euler_to_quat(roll, pitch, 0.0, np.empty(4)))

    def _plan_next(self) -> list[_Segment]:
        out = self._start()
        if out:
            return out
        nav, rng = self.nav, self.rng
        k0 = self.end
        stop = self._hold(k0, self._samples(float(rng.uniform(*nav.carry_stop_s))))
        n, tau = self._ramp(float(rng.uniform(*nav.carry_move_s)))
        T = n * self.dt
        dist = float(rng.uniform(*nav.carry_dist_m))
        ang = float(rng.uniform(-math.pi, math.pi))
        if math.hypot(self.p[0], self.p[1]) > 2.0:  # stay within a few metres of the start
            ang = math.atan2(-self.p[1], -self.p[0]) + float(rng.uniform(-0.8, 0.8))
        dz = float(rng.uniform(-0.2, 0.2)) - 0.5 * self.p[2]
        dp = np.array([dist * math.cos(ang), dist * math.sin(ang), dz])
        tilt, turn = math.radians(nav.carry_tilt_deg), math.radians(nav.carry_turn_deg)
        end = np.array(
            [
                rng.uniform(-tilt, tilt),
                rng.uniform(-tilt, tilt),
                self.rpy[2] + rng.uniform(-turn, turn),
            ]
        )
        blend = 0.5 * (1.0 - np.cos(math.pi * tau))
        ang3 = self.rpy + (end - self.rpy) * blend[:, None]
        ang3[-1] = end
        quats = self._euler_rows(ang3[:, 0], ang3[:, 1], ang3[:, 2])
        vels = dp * ((2.0 / T) * np.sin(math.pi * tau) ** 2)[:, None]  # Σ Δt v = dp
        vels[-1] = 0.0
        self.rpy = end
        return [stop, self._move(k0 + stop.n, quats, vels)]


class _TurntablePlanner(_NavPlanner):
    def __init__(self, rate_hz: float, motion: Motion, rng: np.random.Generator, nav: NavMotion):
        super().__init__(rate_hz, motion, rng, nav, np.array([1.0, 0.0, 0.0, 0.0]))
        self.turns = 0

    def _plan_next(self) -> list[_Segment]:
        out = self._start()
        if out:
            return out
        nav, rng = self.nav, self.rng
        k0 = self.end
        hold = self._hold(k0, self._samples(nav.turntable_hold_s))
        if self.turns < 3:
            axis = np.eye(3)[self.turns]  # body x, y, z first
        else:
            axis = rng.standard_normal(3)
            axis /= np.linalg.norm(axis)
        self.turns += 1
        angle = float(rng.choice([math.pi / 2, -math.pi / 2, math.pi, -math.pi, 2 * math.pi]))
        n, tau = self._ramp(float(rng.uniform(*nav.turntable_turn_s)))
        blend = 0.5 * (1.0 - np.cos(math.pi * tau))
        blend[-1] = 1.0
        quats = np.empty((n, 4))
        h = np.empty(4)
        for j in range(n):
            sd.quat_mul(self.q, sd.quat_exp(axis * (angle * blend[j]), h), quats[j])
        return [hold, self._move(k0 + hold.n, quats, np.zeros((n, 3)))]


_PLANNERS: dict[str, type[_Planner]] = {
    "bench": _BenchPlanner,
    "thesis-ramp": _RampPlanner,
    "white-accel": _WhitePlanner,
    "static": _StaticPlanner,
    "six-position": _SixPositionPlanner,
    "walk": _WalkPlanner,
    "carry": _CarryPlanner,
    "turntable": _TurntablePlanner,
}


class Simulator:
    """Seeded endless stream of simulated IMU samples (see the module docstring).

    Args:
        scenario: one of ``SCENARIOS``.
        rate_hz: sample rate, Hz (> 0).
        seed: seed of every random draw (plan, motion, sensor noise).
        sensor: the sensor's error model and profile.
        gravity: gravity magnitude, m/s^2.
        motion: scenario parameters.
        nav_motion: parameters of the turning scenarios (``NAV_SCENARIOS``).
    """

    def __init__(
        self,
        scenario: str = "bench",
        rate_hz: float = 100.0,
        seed: int = 0,
        sensor: SensorModel | None = None,
        gravity: float = STANDARD_GRAVITY,
        motion: Motion | None = None,
        nav_motion: NavMotion | None = None,
    ):
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        if not (gravity >= 0 and math.isfinite(gravity)):
            raise ValueError(f"gravity must be >= 0 m/s^2, got {gravity!r}")
        self.scenario = scenario
        self.rate_hz = float(rate_hz)
        self.seed = int(seed)
        self.sensor = sensor if sensor is not None else SensorModel()
        self.motion = motion if motion is not None else Motion()
        self.nav_motion = nav_motion if nav_motion is not None else NavMotion()
        self.gravity = float(gravity)
        self.profile: SensorProfile = get_profile(self.sensor.profile)
        streams = np.random.SeedSequence(self.seed).spawn(6)
        rng = [np.random.default_rng(s) for s in streams]
        planner = _PLANNERS[scenario]
        if issubclass(planner, _NavPlanner):
            self._planner: _Planner = planner(self.rate_hz, self.motion, rng[0], self.nav_motion)
        else:
            self._planner = planner(self.rate_hz, self.motion, rng[0])
        # rng[1] is spare (kept so that the sensor streams stay where they are)
        self._accel_noise, self._accel_rw, self._gyro_noise, self._gyro_rw = rng[2:]
        s = self.sensor
        self._K = s.accel_matrix()
        self._Kg = s.gyro_matrix()
        self._bias = s.vec("bias_mps2")
        self._gbias = s.vec("gyro_bias_radps")
        self._k = 0

    @property
    def samples_done(self) -> int:
        """Samples produced so far (the index of the next one)."""
        return self._k

    def _bias_walk(self, start: np.ndarray, density: np.ndarray, rng, n: int) -> np.ndarray:
        # b_k = b_{k-1} + σ_b √Δt n'_k (sequential cumsum from the carried value)
        steps = density * math.sqrt(1.0 / self.rate_hz) * rng.standard_normal((n, 3))
        return np.cumsum(np.vstack([start, steps]), axis=0)[1:]

    def next(self, n: int) -> SimChunk:
        """The next ``n`` samples (n >= 0) of the stream."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        k = self._k
        s = self.sensor
        a, v, up, w = self._planner.truth(k, n)
        pos, quat, rpy = self._planner.nav_pose(k, n)
        f_true = a + self.gravity * up  # specific force, m/s^2
        sq_rate = math.sqrt(self.rate_hz)
        b = self._bias_walk(self._bias, s.vec("bias_rw"), self._accel_rw, n)
        f_meas = (
            _apply(self._K, f_true)
            + b
            + s.vec("noise_density") * sq_rate * self._accel_noise.standard_normal((n, 3))
        )
        bg = self._bias_walk(self._gbias, s.vec("gyro_bias_rw"), self._gyro_rw, n)
        w_meas = (
            _apply(self._Kg, w)
            + bg
            + s.vec("gyro_noise_density") * sq_rate * self._gyro_noise.standard_normal((n, 3))
        )
        if n:
            self._bias, self._gbias = b[-1].copy(), bg[-1].copy()
        accel_raw = self.profile.accel_from_si(f_meas)
        gyro_raw = self.profile.gyro_from_si(w_meas)
        seq = np.arange(k, k + n, dtype=np.int64)
        still = np.all(v == 0, axis=1) & np.all(a == 0, axis=1) & np.all(w == 0, axis=1)
        self._k += n
        return SimChunk(
            t_s=seq / self.rate_hz,
            seq=seq,
            accel_raw=accel_raw,
            gyro_raw=gyro_raw,
            accel_mps2=self.profile.accel_to_si(accel_raw),
            gyro_radps=self.profile.gyro_to_si(gyro_raw),
            accel_true_mps2=f_true,
            vel_true_mps=v,
            gyro_true_radps=w,
            still=still,
            pos_true_m=pos,
            quat_true=quat,
            rpy_true_rad=rpy,
        )


def _apply(K: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rows of x (n, 3) times Kᵀ, elementwise (no BLAS: bitwise the same for any n)."""
    return x[:, 0:1] * K[:, 0] + x[:, 1:2] * K[:, 1] + x[:, 2:3] * K[:, 2]


def simulate(
    scenario: str = "bench",
    duration_s: float = 60.0,
    rate_hz: float = 100.0,
    seed: int = 0,
    sensor: SensorModel | None = None,
    gravity: float = STANDARD_GRAVITY,
    motion: Motion | None = None,
    nav_motion: NavMotion | None = None,
) -> SimChunk:
    """A whole run as one chunk: ``round(duration_s * rate_hz)`` samples from t = 0."""
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    sim = Simulator(
        scenario,
        rate_hz,
        seed,
        sensor=sensor,
        gravity=gravity,
        motion=motion,
        nav_motion=nav_motion,
    )
    return sim.next(int(round(duration_s * rate_hz)))


def sidecar_meta(sim: Simulator, duration_s: float | None = None) -> dict:
    """The recording sidecar entries describing a simulated run (the turning scenarios
    add ``simulated.nav_motion``)."""
    meta = {
        "sensor": sim.profile.name,
        "port": None,
        "baud": None,
        "calibration": None,
        "simulated": {
            "scenario": sim.scenario,
            "seed": sim.seed,
            "rate_hz": sim.rate_hz,
            "duration_s": duration_s,
            "gravity_mps2": sim.gravity,
            "sensor_model": sim.sensor.to_dict(),
            "motion": asdict(sim.motion),
        },
    }
    if sim.scenario in NAV_SCENARIOS:
        meta["simulated"]["nav_motion"] = asdict(sim.nav_motion)
    return meta


__all__ = [
    "NAV_SCENARIOS",
    "NAV_TRUTH_COLUMNS",
    "SCENARIOS",
    "Motion",
    "NavMotion",
    "SensorModel",
    "SimChunk",
    "Simulator",
    "simulate",
]
