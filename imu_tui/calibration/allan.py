"""Overlapping Allan deviation and noise identification (algorithms.md section 5).

For rate samples y_i (here acceleration, m/s^2) at interval τ0 the running sum
(the "phase", velocity-like) is x_0 = 0, x_{j+1} = x_j + (y_j − ȳ) (in units of
τ0; removing the mean ȳ changes nothing mathematically and keeps the sums
small). With N = n + 1 phase points and τ = m τ0 (NIST SP 1065 eq. 11)::

    σ²(τ) = Σ_{i=0}^{N−2m−1} (x_{i+2m} − 2 x_{i+m} + x_i)² / (2 m² (N − 2m))

which is allantools' ``oadev(y, rate, data_type="freq")``. Each τ costs O(N):
three in-place vectorised passes over the cumulative sum and one sum of squares,
in blocks of 32 768 samples that stay in the CPU cache.

Confidence bounds: the 68.3 % (±1 σ) chi-squared interval
``σ √(edf / χ²_{0.841}) … σ √(edf / χ²_{0.159})`` with the equivalent degrees
of freedom for white (frequency-type) noise, NIST SP 1065 Table 5::

    edf = (3 (N − 1) / (2 m) − 2 (N − 2) / N) · 4 m² / (4 m² + 5)

and chi-squared quantiles by the Wilson–Hilferty approximation (numpy only):
``χ²_p(ν) ≈ ν (1 − 2/(9ν) + z_p √(2/(9ν)))³``. White noise is what an
accelerometer shows at short τ; at long τ (other noise) the bounds are approximate.

Noise identification per axis (IEEE Std 952 style slopes on the log-log plot):

* white noise density N (velocity random walk): the line of slope −½ through the
  shortest-τ run of points whose local slope is within 0.15 of −½, read at τ = 1 s:
  σ(τ) = N / √τ, so N = σ(τ) √τ (m/s^2/√Hz = m/s/√s);
* bias instability B: the flat minimum, B = σ_min / 0.664 (√(2 ln 2 / π) = 0.664);
* rate (bias) random walk K: the line of slope +½ through the longest-τ run of
  points with a slope within 0.15 of +½, σ(τ) = K √(τ / 3), read at
  τ = 3 s: K = σ(τ) √(3 / τ) (m/s^3/√Hz); None when no +½ region is seen.

Discrete filter settings they imply at sample interval Δt: σd = N / √Δt (white
noise per sample, m/s^2), σbd = K √Δt (bias step per sample, m/s^2), and for the
``zupt`` model's continuous spectral densities qa = N², qb = K².
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imu_tui.units import STANDARD_GRAVITY

FLICKER_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.664
SLOPE_TOLERANCE = 0.15
MIN_EDF_FOR_FIT = 3.0
_BLOCK = 1 << 15  # samples per block of the second differences
Z_68 = 1.0  # one-sigma quantile of the standard normal: P(|Z| < 1) = 0.683


@dataclass(frozen=True)
class AllanResult:
    """Overlapping Allan deviation of one or more axes.

    Attributes:
        rate_hz: sample rate, Hz.
        m: (t,) averaging factors (τ = m / rate_hz).
        tau_s: (t,) averaging times, s.
        adev: (t, k) Allan deviation per axis, units of the input (m/s^2).
        adev_lo, adev_hi: (t, k) 68.3 % chi-squared confidence bounds.
        n_terms: (t,) number of second differences summed (N − 2m).
        edf: (t,) equivalent degrees of freedom (white noise).
        n_samples: input samples per axis.
    """

    rate_hz: float
    m: np.ndarray
    tau_s: np.ndarray
    adev: np.ndarray
    adev_lo: np.ndarray
    adev_hi: np.ndarray
    n_terms: np.ndarray
    edf: np.ndarray
    n_samples: int


def octave_m(n_samples: int) -> np.ndarray:
    """Octave averaging factors 1, 2, 4, ... with at least 2 terms each (allantools'
    "octave" list: m < (N − 1) / 2 with N = n_samples + 1 phase points)."""
    n_phase = n_samples + 1
    out = []
    m = 1
    while n_phase - 2 * m > 1:
        out.append(m)
        m *= 2
    return np.array(out, dtype=np.int64)


def edf_white(n_phase: int, m: np.ndarray) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping ADEV for white noise
    (NIST SP 1065 Table 5, α = 0); N = phase points, m = averaging factors."""
    m = np.asarray(m, dtype=float)
    n = float(n_phase)
    edf = (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * (4.0 * m * m) / (4.0 * m * m + 5.0)
    return np.maximum(edf, 1.0)


def chi2_quantile(p_z: float, nu: np.ndarray) -> np.ndarray:
    """Chi-squared quantile at the standard-normal quantile ``p_z`` (e.g. +1 for
    p = 0.841) with ``nu`` degrees of freedom, by Wilson–Hilferty."""
    nu = np.asarray(nu, dtype=float)
    c = 2.0 / (9.0 * nu)
    return nu * np.maximum(1.0 - c + p_z * np.sqrt(c), 1e-6) ** 3


def allan_deviation(
    y: np.ndarray,
    rate_hz: float,
    m: Sequence[int] | np.ndarray | None = None,
) -> AllanResult:
    """Overlapping Allan deviation with 68.3 % confidence bounds.

    Args:
        y: (n,) or (n, k) rate samples (e.g. acceleration, m/s^2) at a constant rate
            ((n,) is treated as (n, 1)).
        rate_hz: sample rate, Hz.
        m: averaging factors (τ = m / rate_hz); None: octaves 1, 2, 4, ...
    Returns:
        AllanResult with adev (t, k) in the units of y.
    Raises:
        ValueError: fewer than 3 samples, a non-finite sample, bad rate or m.
    """
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    a = np.asarray(y, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    if a.ndim != 2:
        raise ValueError(f"y must be (n,) or (n, k), got shape {np.shape(y)}")
    n = a.shape[0]
    if n < 3:
        raise ValueError(f"y must hold at least 3 samples, got {n}")
    if not np.all(np.isfinite(a)):
        raise ValueError("y must be finite (no NaN or inf)")
    n_phase = n + 1
    ms = octave_m(n) if m is None else np.unique(np.asarray(m, dtype=np.int64))
    if len(ms) == 0 or ms[0] < 1 or n_phase - 2 * ms[-1] < 1:
        raise ValueError(f"m must be integers in [1, {(n_phase - 1) // 2}], got {m!r}")
    k = a.shape[1]
    adev = np.empty((len(ms), k))
    x = np.empty(n_phase)
    buf = np.empty(_BLOCK)
    for col in range(k):
        x[0] = 0.0
        np.cumsum(a[:, col] - a[:, col].mean(), out=x[1:])  # x_j in units of τ0
        for t, mj in enumerate(ms):
            L = n_phase - 2 * mj
            total = 0.0
            for i0 in range(0, L, _BLOCK):  # blocks that stay in cache
                i1 = min(L, i0 + _BLOCK)
                d = buf[: i1 - i0]
                np.subtract(x[2 * mj + i0 : 2 * mj + i1], x[mj + i0 : mj + i1], out=d)
                d -= x[mj + i0 : mj + i1]  # x_{i+2m} − 2 x_{i+m} + x_i
                d += x[i0:i1]
                # einsum, not np.dot: BLAS threads spin badly on a shared, loaded machine
                total += float(np.einsum("i,i->", d, d))
            adev[t, col] = math.sqrt(total / (2.0 * mj * mj * L))
    edf = edf_white(n_phase, ms)
    lo = adev * np.sqrt(edf / chi2_quantile(+Z_68, edf))[:, None]
    hi = adev * np.sqrt(edf / chi2_quantile(-Z_68, edf))[:, None]
    return AllanResult(
        rate_hz=float(rate_hz),
        m=ms,
        tau_s=ms / float(rate_hz),
        adev=adev,
        adev_lo=lo,
        adev_hi=hi,
        n_terms=n_phase - 2 * ms,
        edf=edf,
        n_samples=n,
    )


@dataclass(frozen=True)
class NoiseParameters:
    """Noise terms of one axis read off its Allan deviation.

    Attributes:
        white_noise_density: N, m/s^2/√Hz (velocity random walk, m/s/√s).
        bias_instability: B, m/s^2.
        random_walk: K, m/s^3/√Hz (rate random walk), or None if no +½ slope seen.
        tau_white_s, tau_bias_s, tau_random_walk_s: τ range or point used, s.
        bias_instability_is_bound: True when σ still falls at the longest τ, so
            B is only an upper bound (capture longer).
    """

    white_noise_density: float
    bias_instability: float
    random_walk: float | None
    tau_white_s: tuple[float, float]
    tau_bias_s: float
    tau_random_walk_s: tuple[float, float] | None
    bias_instability_is_bound: bool

    def datasheet(self) -> dict[str, float | None]:
        """The same terms in the units datasheets quote."""
        g = STANDARD_GRAVITY
        n, b, k = self.white_noise_density, self.bias_instability, self.random_walk
        return {
            "white_noise_density_ug_per_sqrt_hz": n / g * 1e6,
            "velocity_random_walk_m_per_s_per_sqrt_h": n * 60.0,  # √3600 s per √h
            "bias_instability_ug": b / g * 1e6,
            "random_walk_ug_per_sqrt_s": None if k is None else k / g * 1e6,
            "random_walk_m_per_s_per_h_1_5": None if k is None else k * 3600.0**1.5,
        }

    def filter_settings(self, dt_s: float) -> dict[str, float | None]:
        """Discrete noise these imply at sample interval ``dt_s`` (s)."""
        n, k = self.white_noise_density, self.random_walk
        return {
            "qa": n * n,  # (m/s^2)^2/Hz, zupt model white-acceleration density
            "qb": None if k is None else k * k,  # (m/s^3)^2/Hz, bias random walk density
            "sigma_d_mps2": n / math.sqrt(dt_s),  # white noise std per sample
            "sigma_bd_mps2": None if k is None else k * math.sqrt(dt_s),  # bias step
        }


def _local_slopes(tau: np.ndarray, sig: np.ndarray) -> np.ndarray:
    lt, ls = np.log(tau), np.log(sig)
    if len(lt) == 1:
        return np.array([np.nan])
    return np.gradient(ls, lt)


def _fixed_slope_fit(
    tau: np.ndarray, sig: np.ndarray, w: np.ndarray, slopes: np.ndarray, target: float, last: bool
) -> tuple[float, tuple[float, float]] | None:
    """Line of slope ``target`` (log-log, weighted by ``w``) through the first (or,
    with ``last``, the last) contiguous run of points whose local slope is within
    0.15 of it: returns (its value at τ = 1 s, τ range used)."""
    near = np.abs(slopes - target) <= SLOPE_TOLERANCE
    if not near.any():
        return None
    idx = np.flatnonzero(near)
    lo = hi = int(idx[-1] if last else idx[0])
    while lo > 0 and near[lo - 1]:
        lo -= 1
    while hi + 1 < len(near) and near[hi + 1]:
        hi += 1
    sel = slice(lo, hi + 1)
    c = np.log(sig[sel]) - target * np.log(tau[sel])  # log σ = c + target · log τ
    value = float(np.exp(np.sum(w[sel] * c) / np.sum(w[sel])))
    return value, (float(tau[lo]), float(tau[hi]))


def identify_noise(result: AllanResult, axis: int = 0) -> NoiseParameters:
    """White noise density, bias instability and rate random walk of one axis.

    Uses the τ with at least 3 equivalent degrees of freedom (all if fewer than 3).
    """
    sig = result.adev[:, axis]
    ok = (result.edf >= MIN_EDF_FOR_FIT) & (sig > 0)
    if ok.sum() < 3:
        ok = sig > 0
    if not ok.any():
        raise ValueError("Allan deviation is zero everywhere (constant data?)")
    tau, sig, w = result.tau_s[ok], sig[ok], result.edf[ok]
    slopes = _local_slopes(tau, sig)
    white = _fixed_slope_fit(tau, sig, w, slopes, -0.5, last=False)
    if white is None:  # no −½ region: the single point closest to it
        j = int(np.nanargmin(np.abs(slopes + 0.5))) if np.isfinite(slopes).any() else 0
        white = (float(sig[j] * math.sqrt(tau[j])), (float(tau[j]), float(tau[j])))
    n_density, tau_white = white  # σ(1 s) on the −½ line = N
    jmin = int(np.argmin(sig))
    bound = jmin == len(sig) - 1
    rising = np.isfinite(slopes).any() and np.nanmax(slopes) > 0.25  # (one point: no slope)
    rw = _fixed_slope_fit(tau, sig, w, slopes, +0.5, last=True) if rising else None
    k_value: float | None = None
    tau_rw: tuple[float, float] | None = None
    if rw is not None:
        k_value = rw[0] * math.sqrt(3.0)  # σ(τ) = K √(τ/3): σ(1 s) = K / √3
        tau_rw = rw[1]
    return NoiseParameters(
        white_noise_density=n_density,
        bias_instability=float(sig[jmin] / FLICKER_FACTOR),
        random_walk=k_value,
        tau_white_s=tau_white,
        tau_bias_s=float(tau[jmin]),
        tau_random_walk_s=tau_rw,
        bias_instability_is_bound=bool(bound),
    )
