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

Randomness: one ``numpy.random.SeedSequence(seed)`` spawns independent
generators for the motion (the bench plan, the white acceleration) and for
each sensor noise, so each is drawn in stream order whatever the chunk sizes.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from imu_tui.errors import DataError, UsageError
from imu_tui.io.profiles import STANDARD_GRAVITY, SensorProfile, get_profile

SCENARIOS: dict[str, str] = {
    "bench": "flat on a table: rest, then strokes along x and y separated by stops",
    "thesis-ramp": "steadily increasing acceleration on x and y (velocity is a parabola)",
    "white-accel": "white-noise acceleration on x and y",
    "static": "long rest in one orientation",
    "six-position": "rest with each of +z, +x, +y, -z, -x, -y up in turn, turns between",
}

_AXIS = {"x": 0, "y": 1, "z": 2}
_G_MG = STANDARD_GRAVITY * 1e-3  # m/s^2 per mg
_DPS = math.pi / 180.0  # rad/s per °/s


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
        gyro_true_radps: (n, 3) true angular rate, rad/s.
        still: (n,) bool, the board is at rest (v = 0, a = 0, ω = 0).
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

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @staticmethod
    def concat(chunks: list[SimChunk]) -> SimChunk:
        """One chunk from several consecutive ones."""
        names = [f.name for f in fields(SimChunk)]
        return SimChunk(**{k: np.concatenate([getattr(c, k) for c in chunks]) for k in names})


@dataclass
class _Segment:
    """A planned piece of motion: samples [k0, k0 + n) with per-sample truth arrays.

    ``accel``/``vel``/``omega`` are (n, 3); ``up`` is (n, 3); None means zero
    (accel, vel, omega) or the scenario's constant up vector.
    """

    k0: int
    n: int
    accel: np.ndarray | None = None
    vel: np.ndarray | None = None
    up: np.ndarray | None = None
    omega: np.ndarray | None = None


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


_PLANNERS: dict[str, type[_Planner]] = {
    "bench": _BenchPlanner,
    "thesis-ramp": _RampPlanner,
    "white-accel": _WhitePlanner,
    "static": _StaticPlanner,
    "six-position": _SixPositionPlanner,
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
    """

    def __init__(
        self,
        scenario: str = "bench",
        rate_hz: float = 100.0,
        seed: int = 0,
        sensor: SensorModel | None = None,
        gravity: float = STANDARD_GRAVITY,
        motion: Motion | None = None,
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
        self.gravity = float(gravity)
        self.profile: SensorProfile = get_profile(self.sensor.profile)
        streams = np.random.SeedSequence(self.seed).spawn(6)
        rng = [np.random.default_rng(s) for s in streams]
        self._planner = _PLANNERS[scenario](self.rate_hz, self.motion, rng[0])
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
) -> SimChunk:
    """A whole run as one chunk: ``round(duration_s * rate_hz)`` samples from t = 0."""
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    sim = Simulator(scenario, rate_hz, seed, sensor=sensor, gravity=gravity, motion=motion)
    return sim.next(int(round(duration_s * rate_hz)))


def sidecar_meta(sim: Simulator, duration_s: float | None = None) -> dict:
    """The recording sidecar entries describing a simulated run."""
    return {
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


CHUNK_ROWS = 65536


def run(args: argparse.Namespace) -> int:
    """``imu-tui --simulate SCENARIO --out FILE [--duration S] [--rate HZ] [--seed N]
    [--sensor P]``: write a recording with truth columns (+ FILE.meta.json)."""
    from imu_tui.io.outfile import check_target  # keeps `import simulation` light
    from imu_tui.io.recording import RecordingWriter, sidecar_path

    scenario = args.simulate
    if scenario not in SCENARIOS:
        raise UsageError(
            f"--simulate: unknown scenario {scenario!r}; choose from " + ", ".join(SCENARIOS)
        )
    duration = 60.0 if args.duration is None else float(args.duration)
    rate = 100.0 if args.rate is None else float(args.rate)
    try:
        sensor = SensorModel(profile=args.sensor or "minimu9v5")
    except ValueError as exc:
        raise UsageError(f"--sensor: {exc}") from None
    gravity = float(getattr(args, "gravity", STANDARD_GRAVITY))
    sim = Simulator(scenario, rate, args.seed, sensor=sensor, gravity=gravity)
    total = int(round(duration * rate))
    if total < 1:
        raise UsageError(f"--duration {duration:g} s at --rate {rate:g} Hz gives no samples")
    out = Path(args.out)
    for path in (out, sidecar_path(out)):  # a refused --out fails before any work
        check_target(path)
    meta = sidecar_meta(sim, duration)
    try:
        with RecordingWriter(out, meta, truth=True, flush_interval_s=None, atomic=True) as w:
            done = 0
            while done < total:
                c = sim.next(min(CHUNK_ROWS, total - done))
                truth = np.hstack([c.accel_true_mps2, c.vel_true_mps])
                w.write(c.t_s, c.seq, c.accel_raw, c.gyro_raw, c.accel_mps2, c.gyro_radps, truth)
                done += len(c)
    except OSError as exc:  # disk full: name the user's file, not the temporary
        raise DataError.at(str(out), None, f"cannot write: {exc.strerror}") from None
    if not getattr(args, "quiet", False):
        print(
            f"imu-tui: wrote {out} ({total} samples, {duration:g} s at {rate:g} Hz, "
            f"scenario {scenario}, seed {args.seed}, sensor {sim.profile.name}) "
            f"and {out}.meta.json",
            file=sys.stderr,
        )
    return 0


__all__ = ["SCENARIOS", "Motion", "SensorModel", "SimChunk", "Simulator", "run", "simulate"]
