"""Sensor profiles: how a board's printed counts become SI units.

A profile is a frozen value; ``get_profile("minimu9v5:accel=8g,gyro=500dps")``
builds one from its name. Conversion (per axis, numpy arrays of any shape)::

    a [m/s^2]  = (raw >> accel_shift) * accel_scale + accel_offset
    w [rad/s]  = raw * gyro_scale

Scale factors come from the datasheets (mg and mdps per count, with the
datasheet's g = 9.80665 m/s^2); the default ranges are the Pololu Arduino
libraries' defaults (±2 g; ±245 °/s on the LSM6, ±250 °/s on the L3G).

Other boards (``PROFILE_NAMES``), each at its power-on range unless given
(``mpu6050:accel=±8g,gyro=1000dps``; ``±`` and ``°/s`` are accepted):

- ``mpu6050``, ``mpu6500``, ``mpu9250``, ``icm20948``: 16384/8192/4096/2048 LSB
  per g at ±2/4/8/16 g; 131/65.5/32.8/16.4 LSB per °/s at ±250/500/1000/2000 °/s;
- ``bmi160``: as the MPU accelerometer; 262.4/131.2/65.6/32.8/16.4 LSB per °/s
  at ±125/250/500/1000/2000 °/s; ``bmi270``: 262.144/131.072/65.536/32.768/16.384;
- ``lsm6dsox``, ``lsm6dsl``: the LSM6 table (0.061 mg, 4.375..70 mdps per LSB,
  ``lsm6dsox`` at ±250 °/s where the LSM6DSL has ±245 °/s);
- ``adxl345``: 3.9/7.8/15.6/31.2 mg per LSB at ±2/4/8/16 g (10-bit output);
- ``lsm303``: LSM303 accelerometer counts already shifted to 12 bits (1/2/4/12 mg
  per LSB at ±2/4/8/16 g, no further shift), as most libraries print them;
- ``adc``: an offset-binary ADC, ``adc:bits=10,zero=512,per_g=102.3[,per_dps=2.0]
  [,gyro_zero=512]``: a [g] = (counts − zero) / per_g, w [°/s] = (counts −
  gyro_zero) / per_dps.

``count_min``/``count_max`` (and ``gyro_count_max``) are what the registers can
hold: a reader warns when a file's counts exceed them (a wrong profile or range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imu_tui.errors import UsageError
from imu_tui.units import RAD_PER_DEG, RAD_PER_MDEG, STANDARD_GRAVITY

_MG = STANDARD_GRAVITY / 1000.0  # m/s^2 per mg
_MDPS = RAD_PER_MDEG  # rad/s per mdps

# range -> scale, from the contract's table (interfaces.md, "Sensor profiles")
_LSM303_ACCEL_MG = {2: 1.0, 4: 2.0, 8: 4.0, 16: 12.0}  # mg per count after >> 4
_L3GD20_GYRO_MDPS = {250: 8.75, 500: 17.5, 2000: 70.0}
_LSM6_ACCEL_MG = {2: 0.061, 4: 0.122, 8: 0.244, 16: 0.488}
_LSM6_GYRO_MDPS = {125: 4.375, 245: 8.75, 500: 17.5, 1000: 35.0, 2000: 70.0}
_LSM6DSOX_GYRO_MDPS = {125: 4.375, 250: 8.75, 500: 17.5, 1000: 35.0, 2000: 70.0}
# LSB per g / per deg/s (InvenSense and Bosch datasheets state sensitivity that way)
_MPU_ACCEL_LSB_G = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
_MPU_GYRO_LSB_DPS = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
_BMI160_GYRO_LSB_DPS = {125: 262.4, 250: 131.2, 500: 65.6, 1000: 32.8, 2000: 16.4}
_BMI270_GYRO_LSB_DPS = {125: 262.144, 250: 131.072, 500: 65.536, 1000: 32.768, 2000: 16.384}
_ADXL345_ACCEL_MG = {2: 3.9, 4: 7.8, 8: 15.6, 16: 31.2}
# name -> (accel table, its unit, gyro table, its unit, default gyro range, 16-bit registers)
_DIGITAL = {
    "mpu6050": (_MPU_ACCEL_LSB_G, "lsb", _MPU_GYRO_LSB_DPS, "lsb", 250),
    "mpu6500": (_MPU_ACCEL_LSB_G, "lsb", _MPU_GYRO_LSB_DPS, "lsb", 250),
    "mpu9250": (_MPU_ACCEL_LSB_G, "lsb", _MPU_GYRO_LSB_DPS, "lsb", 250),
    "icm20948": (_MPU_ACCEL_LSB_G, "lsb", _MPU_GYRO_LSB_DPS, "lsb", 250),
    "bmi160": (_MPU_ACCEL_LSB_G, "lsb", _BMI160_GYRO_LSB_DPS, "lsb", 2000),
    "bmi270": (_MPU_ACCEL_LSB_G, "lsb", _BMI270_GYRO_LSB_DPS, "lsb", 2000),
    "lsm6dsox": (_LSM6_ACCEL_MG, "mg", _LSM6DSOX_GYRO_MDPS, "mdps", 250),
    "lsm6dsl": (_LSM6_ACCEL_MG, "mg", _LSM6_GYRO_MDPS, "mdps", 245),
}

PROFILE_NAMES = (
    "minimu9v2",
    "minimu9v5",
    "minimu9-ahrs",
    "analog",
    "si",
    *_DIGITAL,
    "adxl345",
    "lsm303",
    "adc",
)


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
        gyro_offset: rad/s added after scaling (an offset-binary ADC's zero; 0 else).
        gyro_count_min, gyro_count_max: the gyro register's range, or None.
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
    gyro_offset: float = 0.0
    gyro_count_min: int | None = None
    gyro_count_max: int | None = None

    def out_of_range(self, accel_raw: np.ndarray, gyro_raw: np.ndarray) -> str | None:
        """A short note when counts (n, 3) exceed what the registers hold, else None.

        Accelerometer counts are compared after the shift; NaN cells are ignored."""
        parts = []
        for what, raw, lo, hi, shift in (
            ("accelerometer", accel_raw, self.count_min, self.count_max, self.accel_shift),
            ("gyro", gyro_raw, self.gyro_count_min, self.gyro_count_max, 0),
        ):
            if lo is None or hi is None:
                continue
            v = np.asarray(raw, dtype=float)
            v = np.floor_divide(v[np.isfinite(v)], 1 << shift)
            n = int(np.count_nonzero((v < lo) | (v > hi)))
            if n:
                parts.append(f"{n} {what} count(s) outside {lo}..{hi}")
        return "; ".join(parts) or None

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
        if self.gyro_offset:
            return raw * self.gyro_scale + self.gyro_offset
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
        return np.rint((w - self.gyro_offset) / self.gyro_scale).astype(np.int64)


def _options(spec: str, rest: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value:
            raise ValueError(f"sensor profile {spec!r}: option {item!r} is not key=value")
        out[key.strip()] = value.strip()
    return out


def _pick(spec: str, opts: dict[str, str], key: str, unit: str, table: dict, default: int):
    """(range, scale) for option ``key`` (``8g``, ``±8g``, ``1000dps``, ``1000°/s``)."""
    text = opts.pop(key, f"{default}{unit}")
    number = text.lstrip("±+").replace("°/s", unit)
    number = number[: -len(unit)] if number.endswith(unit) else number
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
            gyro_count_min=-32768,
            gyro_count_max=32767,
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
            gyro_count_min=-32768,
            gyro_count_max=32767,
        )
    elif base == "minimu9-ahrs":
        prof = SensorProfile(
            name="minimu9-ahrs",
            accel_scale=STANDARD_GRAVITY / 256.0,
            gyro_scale=0.07 * RAD_PER_DEG,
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
    elif base in _DIGITAL:
        prof = _digital(spec, base, opts)
    elif base in ("adxl345", "lsm303"):
        table, default_bits = (
            (_ADXL345_ACCEL_MG, 10) if base == "adxl345" else (_LSM303_ACCEL_MG, 12)
        )
        g, mg = _pick(spec, opts, "accel", "g", table, 2)
        half = 1 << (default_bits - 1)
        prof = SensorProfile(
            name=f"{base}:accel={g}g",
            accel_scale=mg * _MG,
            accel_range_mps2=g * STANDARD_GRAVITY,
            count_min=-half,
            count_max=half - 1,
        )
    elif base == "adc":
        prof = _adc(spec, opts)
    elif base == "si":
        prof = SensorProfile(name="si", accel_scale=1.0, gyro_scale=1.0, raw_is_float=True)
    else:
        raise ValueError(f"unknown sensor profile {spec!r}; choose from {', '.join(PROFILE_NAMES)}")
    if opts:
        raise ValueError(f"sensor profile {spec!r}: unknown option(s) {', '.join(opts)}")
    return prof


def _digital(spec: str, base: str, opts: dict[str, str]) -> SensorProfile:
    """A 16-bit digital IMU of ``_DIGITAL`` at the options' ranges."""
    accel_table, accel_unit, gyro_table, gyro_unit, gyro_default = _DIGITAL[base]
    g, a = _pick(spec, opts, "accel", "g", accel_table, 2)
    d, w = _pick(spec, opts, "gyro", "dps", gyro_table, gyro_default)
    accel_scale = STANDARD_GRAVITY / a if accel_unit == "lsb" else a * _MG
    gyro_scale = RAD_PER_DEG / w if gyro_unit == "lsb" else w * _MDPS
    return SensorProfile(
        name=f"{base}:accel={g}g,gyro={d}dps",
        accel_scale=accel_scale,
        gyro_scale=gyro_scale,
        accel_range_mps2=g * STANDARD_GRAVITY,
        count_min=-32768,
        count_max=32767,
        gyro_count_min=-32768,
        gyro_count_max=32767,
    )


def _adc(spec: str, opts: dict[str, str]) -> SensorProfile:
    """An offset-binary ADC: ``adc:bits=10,zero=512,per_g=102.3[,per_dps=..][,gyro_zero=..]``."""
    try:
        bits = int(opts.pop("bits", "10"))
        zero = float(opts.pop("zero", str(1 << (bits - 1))))
        per_g = float(opts.pop("per_g"))
        per_dps = float(opts.pop("per_dps", "nan"))
        gyro_zero = float(opts.pop("gyro_zero", str(zero)))
    except KeyError:
        raise ValueError(f"sensor profile {spec!r}: per_g (counts per g) is required") from None
    except ValueError as exc:
        raise ValueError(f"sensor profile {spec!r}: {exc}") from None
    if not (1 <= bits <= 32 and per_g > 0 and (math.isnan(per_dps) or per_dps > 0)):
        raise ValueError(f"sensor profile {spec!r}: bits must be 1..32, per_g and per_dps > 0")
    gyro = not math.isnan(per_dps)
    name = f"adc:bits={bits},zero={zero:g},per_g={per_g:g}"
    if gyro:
        name += f",per_dps={per_dps:g},gyro_zero={gyro_zero:g}"
    dps = RAD_PER_DEG
    return SensorProfile(
        name=name,
        accel_scale=STANDARD_GRAVITY / per_g,
        accel_offset=-zero / per_g * STANDARD_GRAVITY,
        gyro_scale=dps / per_dps if gyro else None,
        gyro_offset=-gyro_zero / per_dps * dps if gyro else 0.0,
        count_min=0,
        count_max=(1 << bits) - 1,
        gyro_count_min=0 if gyro else None,
        gyro_count_max=(1 << bits) - 1 if gyro else None,
    )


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
