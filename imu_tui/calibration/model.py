"""The IMU calibration as a value: bias, matrix, units, format version.

A calibration maps a reading in SI units (after the sensor profile) to the
calibrated specific force, and (format 2, when the capture allowed it) the gyro
reading to the calibrated angular rate::

    a = M · (a_raw_si − b)          a, a_raw_si: (n, 3) m/s^2; b: (3,) m/s^2; M: (3, 3)
    ω = M_g · (ω_raw_si − b_g)      ω, ω_raw_si: (n, 3) rad/s; b_g: (3,) rad/s; M_g: (3, 3)

``M`` is diagonal (1/scale per axis) for ``bias-only`` (identity) and
``six-position`` fits, and upper triangular (misalignment × scale) for ``full``.
``M_g`` is the identity for a ``bias-only`` gyro block and a general 3×3
(scale × misalignment, in the accelerometer's frame) for ``full``.
The JSON form is the outside contract (interfaces.md, "Calibration file");
a file of a newer format version or other units is refused with a DataError.
A file without a gyro block is written as format 1 (readable by older versions).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import Any

import numpy as np

from imu_tui.errors import DataError
from imu_tui.units import STANDARD_GRAVITY

#: the newest format this version reads and writes (2: the optional ``gyro`` block)
FORMAT_VERSION = 2
FORMAT_VERSION_ACCEL_ONLY = 1
UNITS = "m/s^2"
KINDS = ("bias-only", "six-position", "full")
GYRO_UNITS = "rad/s"
GYRO_KINDS = ("bias-only", "full")
#: no MEMS gyro reads past ±50 rad/s (2 865 °/s): a bias beyond it is a wrong file
MAX_GYRO_RADPS = 50.0
_GYRO_KEYS = ("kind", "units", "bias", "matrix")
#: no accelerometer reads past ±100 g: a bias, a reading or a model error beyond it is a
#: wrong file or option, not a sensor (and overflows the results); nor is a scale
#: factor beyond 100
MAX_ACCEL_MPS2 = 1000.0
MAX_MATRIX_ENTRY = 100.0
MAX_GRAVITY_MPS2 = 1000.0

_REQUIRED = ("format_version", "kind", "units", "bias", "matrix")


def _vector_matrix(bias: Any, matrix: Any, max_bias: float, unit: str) -> tuple[tuple, tuple]:
    """Check and normalise a bias (3,) and matrix (3, 3) to tuples of floats."""
    b = np.asarray(bias, dtype=float)
    m = np.asarray(matrix, dtype=float)
    if b.shape != (3,) or not np.all(np.isfinite(b)):
        raise ValueError(f"bias must be 3 finite numbers, got {bias!r}")
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"matrix must be 3x3 finite numbers, got {matrix!r}")
    if np.max(np.abs(b)) > max_bias:
        raise ValueError(f"bias must be within ±{max_bias:g} {unit}, got {[float(v) for v in b]}")
    if np.max(np.abs(m)) > MAX_MATRIX_ENTRY:
        raise ValueError(f"matrix entries must be within ±{MAX_MATRIX_ENTRY:g}")
    if abs(np.linalg.det(m)) < 1e-6:
        raise ValueError("matrix must be invertible (|det| >= 1e-6)")
    return tuple(float(v) for v in b), tuple(tuple(float(v) for v in row) for row in m)


class _Affine:
    """``bias`` (3,) and ``matrix`` (3, 3) as arrays, and ``x = matrix (x_raw − bias)``."""

    bias: tuple[float, float, float]
    matrix: tuple[tuple[float, float, float], ...]

    @property
    def bias_array(self) -> np.ndarray:
        """Bias as a (3,) float array (the block's units)."""
        return np.array(self.bias)

    @property
    def matrix_array(self) -> np.ndarray:
        """Matrix as a (3, 3) float array."""
        return np.array(self.matrix)

    def _affine(self, x: np.ndarray, name: str) -> np.ndarray:
        """``matrix (x − bias)`` for x (n, 3) or (3,); NaN stays NaN."""
        v = np.asarray(x, dtype=float)
        if v.shape[-1:] != (3,):
            raise ValueError(f"{name} must have 3 columns (x, y, z), got shape {v.shape}")
        return (v - self.bias_array) @ self.matrix_array.T


@dataclass(frozen=True)
class GyroCalibration(_Affine):
    """Frozen gyro calibration ``ω = matrix · (ω_raw_si − bias)``.

    Attributes:
        kind: ``bias-only`` (matrix = I) | ``full`` (scale and misalignment).
        bias: (3,) rad/s, subtracted from the SI reading.
        matrix: (3, 3) dimensionless, rows as nested tuples.
        units: always ``"rad/s"``.
    """

    kind: str
    bias: tuple[float, float, float]
    matrix: tuple[tuple[float, float, float], ...] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    units: str = GYRO_UNITS

    def __post_init__(self) -> None:
        if self.kind not in GYRO_KINDS:
            raise ValueError(f"gyro kind must be one of {', '.join(GYRO_KINDS)}, got {self.kind!r}")
        if self.units != GYRO_UNITS:
            raise ValueError(f"gyro units {self.units!r}; this imu-tui works in {GYRO_UNITS!r}")
        b, m = _vector_matrix(self.bias, self.matrix, MAX_GYRO_RADPS, GYRO_UNITS)
        object.__setattr__(self, "bias", b)
        object.__setattr__(self, "matrix", m)

    def apply(self, gyro_radps: np.ndarray) -> np.ndarray:
        """Calibrate rates (n, 3) or (3,) rad/s: ``ω = M_g (ω_raw − b_g)`` (NaN stays NaN)."""
        return self._affine(gyro_radps, "gyro_radps")

    def to_dict(self) -> dict[str, Any]:
        """The contract's ``gyro`` object."""
        return {
            "kind": self.kind,
            "units": self.units,
            "bias": list(self.bias),
            "matrix": [list(row) for row in self.matrix],
        }

    @classmethod
    def from_dict(cls, d: Any, where: str) -> GyroCalibration:
        """Build from the ``gyro`` JSON object; DataError naming ``where``."""
        if not isinstance(d, dict):
            raise DataError.at(where, None, "calibration gyro block must be a JSON object")
        missing = [k for k in _GYRO_KEYS if k not in d]
        if missing:
            raise DataError.at(where, None, f"calibration gyro block lacks {', '.join(missing)}")
        if d["units"] != GYRO_UNITS:
            raise DataError.at(
                where, None, f"calibration gyro units {d['units']!r}; this imu-tui works in "
                f"{GYRO_UNITS!r}"
            )  # fmt: skip
        try:
            return cls(
                kind=d["kind"],
                bias=tuple(d["bias"]),
                matrix=tuple(tuple(r) for r in d["matrix"]),
                units=d["units"],
            )
        except (TypeError, ValueError, OverflowError) as exc:
            raise DataError.at(where, None, f"bad calibration gyro block: {exc}") from None

    def describe(self) -> str:
        """Human-readable lines: kind, bias (rad/s and °/s), matrix."""
        b = ", ".join(f"{v:+.6f}" for v in self.bias)
        dps = ", ".join(f"{np.degrees(v):+.4f}" for v in self.bias)
        rows = "\n".join("    [" + ", ".join(f"{v:+.6f}" for v in r) + "]" for r in self.matrix)
        return (
            f"gyro: {self.kind}\ngyro bias (rad/s): [{b}]  (deg/s: [{dps}])\ngyro matrix:\n{rows}"
        )


def _now_iso() -> str:
    return datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


@dataclass(frozen=True)
class Calibration(_Affine):
    """Frozen accelerometer calibration ``a = matrix · (a_raw_si − bias)``.

    Attributes:
        kind: ``bias-only`` | ``six-position`` | ``full``.
        bias: (3,) m/s^2, subtracted from the SI reading.
        matrix: (3, 3) dimensionless, rows as nested tuples.
        gravity_mps2: gravity magnitude the fit assumed, m/s^2.
        residual_rms_mps2: RMS over poses of ``|a| − g`` after calibration, m/s^2
            (``--calibrate``: on held-out samples, see ``fit.held_out_residuals``).
        orientations: number of distinct static orientations used.
        created: ISO 8601 UTC time of the fit.
        source_files: the captures the fit came from.
        units: always ``"m/s^2"`` (the only unit this version writes or accepts).
        format_version: JSON format version (1 without, 2 with a gyro block).
        gyro: the gyro calibration, or None (format 1).
    """

    kind: str
    bias: tuple[float, float, float]
    matrix: tuple[tuple[float, float, float], ...]
    gravity_mps2: float = STANDARD_GRAVITY
    residual_rms_mps2: float = 0.0
    orientations: int = 0
    created: str = field(default_factory=_now_iso)
    source_files: tuple[str, ...] = ()
    units: str = UNITS
    format_version: int = FORMAT_VERSION_ACCEL_ONLY
    gyro: GyroCalibration | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        b, m = _vector_matrix(self.bias, self.matrix, MAX_ACCEL_MPS2, UNITS)
        if self.gyro is not None and not isinstance(self.gyro, GyroCalibration):
            raise ValueError(f"gyro must be a GyroCalibration or None, got {self.gyro!r}")
        if not 0 < self.gravity_mps2 <= MAX_GRAVITY_MPS2:
            raise ValueError(
                f"gravity_mps2 must be in (0, {MAX_GRAVITY_MPS2:g}] m/s^2, got {self.gravity_mps2}"
            )
        # normalise to plain floats in tuples so equality and hashing work
        object.__setattr__(self, "bias", b)
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "source_files", tuple(str(s) for s in self.source_files))
        # the version follows the content: format 2 only when there is a gyro block
        version = FORMAT_VERSION if self.gyro is not None else FORMAT_VERSION_ACCEL_ONLY
        object.__setattr__(self, "format_version", version)

    # --- construction -------------------------------------------------------------
    @classmethod
    def identity(cls, gravity_mps2: float = STANDARD_GRAVITY) -> Calibration:
        """No correction (bias 0, identity matrix)."""
        return cls(
            kind="bias-only", bias=(0.0, 0.0, 0.0), matrix=np.eye(3), gravity_mps2=gravity_mps2
        )

    # --- use ----------------------------------------------------------------------
    def apply(self, accel_mps2: np.ndarray) -> np.ndarray:
        """Calibrate readings: ``a = M (a_raw − b)``.

        Args:
            accel_mps2: (n, 3) or (3,) SI readings, m/s^2 (NaN passes through as NaN).
        Returns:
            Calibrated specific force, same shape, m/s^2.
        """
        return self._affine(accel_mps2, "accel_mps2")

    def apply_gyro(self, gyro_radps: np.ndarray) -> np.ndarray:
        """Calibrate gyro rates (n, 3) rad/s with the gyro block (unchanged without one)."""
        w = np.asarray(gyro_radps, dtype=float)
        return w if self.gyro is None else self.gyro.apply(w)

    def with_gyro(self, gyro: GyroCalibration | None) -> Calibration:
        """The same accelerometer calibration with ``gyro`` as its gyro block."""
        return replace(self, gyro=gyro)

    def invert(self, accel_mps2: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`apply`: calibrated m/s^2 (n, 3) -> raw SI reading (n, 3)."""
        a = np.asarray(accel_mps2, dtype=float)
        return a @ np.linalg.inv(self.matrix_array).T + self.bias_array

    def residuals(self, pose_means_mps2: np.ndarray) -> np.ndarray:
        """Per-pose residual ``|apply(m_k)| − g`` (k,), m/s^2, for pose means (k, 3)."""
        m = np.atleast_2d(np.asarray(pose_means_mps2, dtype=float))
        return np.linalg.norm(self.apply(m), axis=1) - self.gravity_mps2

    # --- JSON ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The contract's JSON object (plain lists and numbers)."""
        d = {
            "format_version": self.format_version,
            "kind": self.kind,
            "units": self.units,
            "gravity_mps2": self.gravity_mps2,
            "bias": list(self.bias),
            "matrix": [list(row) for row in self.matrix],
            "residual_rms_mps2": self.residual_rms_mps2,
            "orientations": self.orientations,
            "created": self.created,
            "source_files": list(self.source_files),
        }
        if self.gyro is not None:
            d["gyro"] = self.gyro.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Any, where: str = "calibration") -> Calibration:
        """Build from the JSON object; DataError (naming ``where``) when it does not fit.

        Refuses a newer ``format_version`` than this program writes and any
        ``units`` other than ``m/s^2``; reads format 1 (no gyro block) as before.
        """
        if not isinstance(d, dict):
            raise DataError.at(where, None, "calibration must be a JSON object")
        missing = [k for k in _REQUIRED if k not in d]
        if missing:
            raise DataError.at(where, None, f"calibration lacks {', '.join(missing)}")
        version = d["format_version"]
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise DataError.at(where, None, f"format_version must be an integer >= 1: {version!r}")
        if version > FORMAT_VERSION:
            raise DataError.at(
                where,
                None,
                f"calibration format_version {version} is newer than this imu-tui reads "
                f"({FORMAT_VERSION}); upgrade imu-tui",
            )
        if d["units"] != UNITS:
            raise DataError.at(
                where, None, f"calibration units {d['units']!r}; this imu-tui works in {UNITS!r}"
            )
        gyro = None
        if d.get("gyro") is not None:
            if version < 2:
                raise DataError.at(where, None, "a gyro block needs format_version 2")
            gyro = GyroCalibration.from_dict(d["gyro"], where)
        try:
            return cls(
                kind=d["kind"],
                bias=tuple(d["bias"]),
                matrix=tuple(tuple(r) for r in d["matrix"]),
                gravity_mps2=float(d.get("gravity_mps2", STANDARD_GRAVITY)),
                residual_rms_mps2=float(d.get("residual_rms_mps2", 0.0) or 0.0),
                orientations=int(d.get("orientations", 0) or 0),
                created=str(d.get("created", "")),
                source_files=tuple(d.get("source_files", ()) or ()),
                units=d["units"],
                gyro=gyro,
            )
        except (TypeError, ValueError, OverflowError) as exc:
            raise DataError.at(where, None, f"bad calibration: {exc}") from None

    def to_json(self) -> str:
        """Indented JSON text (floats at full precision, so a round trip is exact)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def save(self, path: str | os.PathLike, inputs: Iterable[str | os.PathLike] = ()) -> None:
        """Write the JSON file through ``imu_tui.io.outfile`` (a hidden temporary renamed
        when complete: never half a file; never over one of ``inputs``, a device or a
        folder; DataError naming ``path``)."""
        from imu_tui.io.outfile import write_atomic

        write_atomic(path, self.to_json(), inputs)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Calibration:
        """Read a calibration file; DataError ``file: what`` when it cannot be used."""
        from imu_tui.jsonfile import read_json

        d = read_json(path, "calibration file")
        return cls.from_dict(d, where=str(path))

    def describe(self) -> str:
        """A few human-readable lines: kind, bias, matrix, residual (and the gyro block)."""
        b = ", ".join(f"{v:+.5f}" for v in self.bias)
        rows = "\n".join("    [" + ", ".join(f"{v:+.6f}" for v in r) + "]" for r in self.matrix)
        rms = self.residual_rms_mps2
        return (
            f"kind: {self.kind}   orientations: {self.orientations}   "
            f"gravity: {self.gravity_mps2:.5f} m/s^2\n"
            f"bias (m/s^2): [{b}]\n"
            f"matrix:\n{rows}\n"
            f"residual rms: {rms:.5f} m/s^2 ({rms / STANDARD_GRAVITY * 1e3:.3f} mg)"
        ) + ("" if self.gyro is None else "\n" + self.gyro.describe())
