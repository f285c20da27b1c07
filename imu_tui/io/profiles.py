"""Sensor profiles: how a board's printed counts become SI units.

A profile is a frozen value; ``get_profile("minimu9v5:accel=8g,gyro=500dps")``
builds one from its name. Conversion (per axis, numpy arrays of any shape)::

    a [m/s^2]  = (raw >> accel_shift) * accel_scale + accel_offset
    w [rad/s]  = raw * gyro_scale

Scale factors come from the datasheets (mg and mdps per count, with the
datasheet's g = 9.80665 m/s^2); the default ranges are the Pololu Arduino
libraries' defaults (±2 g; ±245 °/s on the LSM6, ±250 °/s on the L3G).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imu_tui.errors import UsageError

STANDARD_GRAVITY = 9.80665  # m/s^2, the datasheets' "g"
_MG = STANDARD_GRAVITY / 1000.0  # m/s^2 per mg
_MDPS = math.pi / 180.0 / 1000.0  # rad/s per mdps

# range -> scale, from the contract's table (interfaces.md, "Sensor profiles")
_LSM303_ACCEL_MG = {2: 1.0, 4: 2.0, 8: 4.0, 16: 12.0}  # mg per count after >> 4
_L3GD20_GYRO_MDPS = {250: 8.75, 500: 17.5, 2000: 70.0}
_LSM6_ACCEL_MG = {2: 0.061, 4: 0.122, 8: 0.244, 16: 0.488}
_LSM6_GYRO_MDPS = {125: 4.375, 245: 8.75, 500: 17.5, 1000: 35.0, 2000: 70.0}

PROFILE_NAMES = ("minimu9v2", "minimu9v5", "minimu9-ahrs", "analog", "si")


@dataclass(frozen=True)
class SensorProfile:
    """Counts -> SI conversion for one board.

    Attributes:
        name: canonical spec, e.g. ``"minimu9v5:accel=2g,gyro=245dps"``.
        accel_scale: m/s^2 per count (after the shift).
        accel_offset: m/s^2 added after scaling (the analog zero-g level; 0 for digital).
        accel_shift: right shift applied to the printed value (4 for the LSM303's
            left-aligned 12-bit registers).
        gyro_scale: rad/s per count, or None when the profile has no gyro.
        accel_range_mps2: full-scale range (±), m/s^2; None when unbounded (``si``).
        raw_is_float: True when the "counts" are already real numbers (``si``).
        count_min, count_max: what the register or ADC can hold (after the shift),
            e.g. -32768..32767 for a 16-bit register; None when unbounded.
    """

    name: str
    accel_scale: float
    accel_offset: float = 0.0
    accel_shift: int = 0
    gyro_scale: float | None = None
    accel_range_mps2: float | None = None
    raw_is_float: bool = False
    count_min: int | None = None
    count_max: int | None = None

    def accel_to_si(self, raw: np.ndarray) -> np.ndarray:
        """Printed accelerometer values (any shape) -> m/s^2 (float64, same shape)."""
        raw = np.asarray(raw)
        if self.accel_shift:
            raw = np.floor_divide(raw, 1 << self.accel_shift)  # arithmetic >> on signed counts
        return raw * self.accel_scale + self.accel_offset

    def gyro_to_si(self, raw: np.ndarray) -> np.ndarray:
        """Printed gyro values (any shape) -> rad/s; NaN when the profile has no gyro."""
        raw = np.asarray(raw, dtype=float)
        if self.gyro_scale is None:
            return np.full(raw.shape, np.nan)
        return raw * self.gyro_scale

    def accel_from_si(self, a: np.ndarray) -> np.ndarray:
        """m/s^2 -> the values the board would print (rounded, clipped to range, shifted)."""
        counts = (np.asarray(a, dtype=float) - self.accel_offset) / self.accel_scale
        if self.raw_is_float:
            return counts
        counts = np.rint(counts)
        if self.accel_range_mps2 is not None:
            top = math.floor((self.accel_range_mps2 - self.accel_offset) / self.accel_scale)
            counts = np.clip(counts, -top - 1, top)
        if self.count_min is not None:
            counts = np.clip(counts, self.count_min, self.count_max)
        return counts.astype(np.int64) * (1 << self.accel_shift)

    def gyro_from_si(self, w: np.ndarray) -> np.ndarray:
        """rad/s -> the values the board would print (rounded counts); zeros without a gyro."""
        w = np.asarray(w, dtype=float)
        if self.gyro_scale is None:
            return np.zeros(w.shape, dtype=np.int64)
        if self.raw_is_float:
            return w / self.gyro_scale
        return np.rint(w / self.gyro_scale).astype(np.int64)


def _options(spec: str, rest: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value:
            raise ValueError(f"sensor profile {spec!r}: option {item!r} is not key=value")
        out[key.strip()] = value.strip()
    return out


def _pick(spec: str, opts: dict[str, str], key: str, unit: str, table: dict, default: int):
    text = opts.pop(key, f"{default}{unit}")
    number = text[: -len(unit)] if text.endswith(unit) else text
    try:
        value = int(float(number))
    except ValueError:
        value = None
    if value not in table:
        choices = ", ".join(f"{k}{unit}" for k in table)
        raise ValueError(f"sensor profile {spec!r}: {key}={text} is not one of {choices}")
    return value, table[value]


def get_profile(spec: str) -> SensorProfile:
    """Build a profile from its name, e.g. ``minimu9v2:accel=4g`` or
    ``analog:vref=3.3,zero_g=1.65,sens=0.33``. Raises ValueError naming the fault."""
    base, _, rest = spec.strip().partition(":")
    base = base.lower()
    opts = _options(spec, rest)
    if base == "minimu9v2":
        g, mg = _pick(spec, opts, "accel", "g", _LSM303_ACCEL_MG, 2)
        d, mdps = _pick(spec, opts, "gyro", "dps", _L3GD20_GYRO_MDPS, 250)
        prof = SensorProfile(
            name=f"minimu9v2:accel={g}g,gyro={d}dps",
            accel_scale=mg * _MG,
            accel_shift=4,
            gyro_scale=mdps * _MDPS,
            accel_range_mps2=g * STANDARD_GRAVITY,
            count_min=-2048,  # 12-bit two's complement, left-aligned in 16 bits
            count_max=2047,
        )
    elif base == "minimu9v5":
        g, mg = _pick(spec, opts, "accel", "g", _LSM6_ACCEL_MG, 2)
        d, mdps = _pick(spec, opts, "gyro", "dps", _LSM6_GYRO_MDPS, 245)
        prof = SensorProfile(
            name=f"minimu9v5:accel={g}g,gyro={d}dps",
            accel_scale=mg * _MG,
            gyro_scale=mdps * _MDPS,
            accel_range_mps2=g * STANDARD_GRAVITY,
            count_min=-32768,  # 16-bit register
            count_max=32767,
        )
    elif base == "minimu9-ahrs":
        prof = SensorProfile(
            name="minimu9-ahrs",
            accel_scale=STANDARD_GRAVITY / 256.0,
            gyro_scale=0.07 * math.pi / 180.0,
            accel_range_mps2=16 * STANDARD_GRAVITY,
        )
    elif base == "analog":
        try:
            vref = float(opts.pop("vref", "3.3"))
            zero_g = float(opts.pop("zero_g", str(vref / 2)))
            sens = float(opts.pop("sens", "0.33"))
        except ValueError as exc:
            raise ValueError(f"sensor profile {spec!r}: {exc}") from None
        if not (vref > 0 and sens > 0):
            raise ValueError(f"sensor profile {spec!r}: vref and sens must be > 0")
        # thesis formula (10-bit ADC): a [g] = (adc * vref / 1023 - zero_g) / sens
        prof = SensorProfile(
            name=f"analog:vref={vref:g},zero_g={zero_g:g},sens={sens:g}",
            accel_scale=vref / 1023.0 / sens * STANDARD_GRAVITY,
            accel_offset=-zero_g / sens * STANDARD_GRAVITY,
            count_min=0,  # 10-bit ADC
            count_max=1023,
        )
    elif base == "si":
        prof = SensorProfile(name="si", accel_scale=1.0, gyro_scale=1.0, raw_is_float=True)
    else:
        raise ValueError(f"unknown sensor profile {spec!r}; choose from {', '.join(PROFILE_NAMES)}")
    if opts:
        raise ValueError(f"sensor profile {spec!r}: unknown option(s) {', '.join(opts)}")
    return prof


def sensor_option(sensor: str | SensorProfile | None) -> SensorProfile | None:
    """The ``--sensor`` option as a profile: a profile as it is, a spec built by
    ``get_profile`` (UsageError ``--sensor: ...`` when it names none), None or
    ``""`` -> None (the caller's default applies)."""
    if isinstance(sensor, SensorProfile):
        return sensor
    if sensor:
        try:
            return get_profile(sensor)
        except ValueError as exc:
            raise UsageError(f"--sensor: {exc}") from None
    return None
