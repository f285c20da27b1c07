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

Noise identification per axis: a weighted least-squares fit of the model (IEEE
Std 952, annex C)::

    σ²(τ) = N²/τ + F² B² + K² τ / 3,        F² = 2 ln 2 / π  (F = 0.664)

with white noise density N (velocity random walk, m/s^2/√Hz = m/s/√s), bias
instability B (flicker floor, m/s^2) and rate random walk K (m/s^3/√Hz):

* fitted τ: those with at least ``MIN_EDF_FOR_FIT`` equivalent degrees of freedom,
  from the start of the −½ slope on. Shorter τ are left out: a decimation or
  anti-alias filter makes σ rise (slope up to +½) or stay flat there, and that
  region is no rate random walk. The start is the first τ, before the smallest σ,
  whose local slope is at most −½ + ``START_TOLERANCE`` (or, without one, the τ
  after the curve's peak). When τ were left out (or the curve starts steeper than
  −½) a term q/τ² of either sign is fitted too and not reported: white noise
  through a filter of L samples has σ² = N²/τ − c/τ² past the filter (c ≈ N² L τ0/2
  for a moving average), quantisation noise adds 3Q²/τ²;
* weights: σ̂² of a τ with ν equivalent degrees of freedom is χ²(ν) σ²/ν, of
  variance 2 σ⁴/ν, so each point has weight ν / (2 model²), iterated from the
  measured σ̂² (``FIT_ITERATIONS`` reweighted fits, parameters kept >= 0);
* uncertainties: the 1-σ errors from the inverse of the weighted normal matrix
  (Aᵀ W A)⁻¹, inflated by ``CORRELATION_INFLATION`` because neighbouring octave τ
  reuse the same samples; δN = δ(N²)/(2N), likewise B and K;
* a term is reported where it is seen: K only when K² exceeds ``DETECT_SIGMA`` of
  its error and the K term is the largest somewhere (else None, with the bound
  √(max(K̂², 0) + 2 δ(K²))), B from the fit when F² B² does likewise (else the bound
  B <= σ_min / F, ``bias_instability_is_bound``). Each term's τ range is where it
  is the largest of the three in the fitted model.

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
START_TOLERANCE = 0.15  # the fit starts where the local slope is within this of −½
MIN_EDF_FOR_FIT = 3.0
FIT_ITERATIONS = 8
DETECT_SIGMA = 2.0  # a term is seen when its fitted value exceeds this many errors
CORRELATION_INFLATION = 2.0  # octave τ share samples: the independent-point error × this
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
    if not np.isfinite(a.sum()) and not np.all(np.isfinite(a)):  # (a finite sum: all are)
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
        mean = float(a[:, col].mean())
        x[0] = 0.0
        for i0 in range(0, n, _BLOCK):  # x_j = Σ_{i<j} (y_i − ȳ), in units of τ0
            i1 = min(n, i0 + _BLOCK)
            d = buf[: i1 - i0]
            np.subtract(a[i0:i1, col], mean, out=d)
            np.cumsum(d, out=x[1 + i0 : 1 + i1])
            x[1 + i0 : 1 + i1] += x[i0]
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
    """Noise terms of one axis, fitted to its Allan deviation (see the module doc).

    Attributes:
        white_noise_density: N, m/s^2/√Hz (velocity random walk, m/s/√s).
        bias_instability: B, m/s^2 (the fitted flicker floor, or with
            ``bias_instability_is_bound`` the bound σ_min / 0.664).
        random_walk: K, m/s^3/√Hz (rate random walk), or None when not seen.
        tau_white_s, tau_bias_s, tau_random_walk_s: τ range where the white term is
            the largest (s), the τ of the smallest σ (s), the τ range where the
            random-walk term is the largest (or None), s.
        bias_instability_is_bound: True when no flicker floor is seen (σ still falls,
            or the floor is within the noise), so B is only an upper bound.
        white_noise_density_err, bias_instability_err, random_walk_err: 1-σ errors of
            N, B, K (None where the value is a bound or not seen), same units.
        random_walk_bound: with K not seen, the upper bound √(max(K̂², 0) + 2 δ(K²))
            of the fit (m/s^3/√Hz); None when K is seen.
        tau_fit_s: (first, last) τ fitted, s; shorter τ were left out (filter region).
        filter_rise: True when σ at the shortest τ lies below the −½ line through
            the first fitted τ (it rises or stays flat there): a decimation /
            anti-alias filter, left out of the fit.
    """

    white_noise_density: float
    bias_instability: float
    random_walk: float | None
    tau_white_s: tuple[float, float]
    tau_bias_s: float
    tau_random_walk_s: tuple[float, float] | None
    bias_instability_is_bound: bool
    white_noise_density_err: float | None = None
    bias_instability_err: float | None = None
    random_walk_err: float | None = None
    random_walk_bound: float | None = None
    tau_fit_s: tuple[float, float] | None = None
    filter_rise: bool = False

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


def fit_start(tau: np.ndarray, sig: np.ndarray) -> int:
    """Index of the first τ of the fit: among the τ up to the smallest σ (the white
    region always lies before it), the first whose local slope (log-log) is at most
    −½ + ``START_TOLERANCE``; without one, the τ after the largest σ there (a
    filter's peak); 0 for fewer than 3 points."""
    if len(tau) < 3:
        return 0
    slopes = _local_slopes(tau, sig)
    jmin = int(np.argmin(sig))
    falling = np.flatnonzero(slopes[: jmin + 1] <= -0.5 + START_TOLERANCE)
    if falling.size:
        return int(falling[0])
    peak = int(np.argmax(sig[: jmin + 1]))
    return min(peak + 1, jmin) if peak > 0 else 0


def _short_term_needed(tau: np.ndarray, sig: np.ndarray, start: int) -> bool:
    """Fit the τ⁻² term: points were left out before the fit's start (a filter, or
    steeper quantisation noise), or the curve falls faster than −½ at its start."""
    if start > 0:
        return True
    slopes = _local_slopes(tau, sig)
    return bool(np.isfinite(slopes[0]) and slopes[0] < -0.5 - START_TOLERANCE)


def _nonneg_wls(a: np.ndarray, y: np.ndarray, w: np.ndarray, free: int) -> np.ndarray:
    """θ minimising Σ w (y − A θ)² (A: (t, p)) with θ_j >= 0 for j >= ``free`` (the
    first ``free`` columns are of either sign, always in): the best of the
    least-squares solutions on every subset of the constrained columns whose
    coefficients come out >= 0."""
    p = a.shape[1]
    best, best_cost = np.zeros(p), math.inf
    sw = np.sqrt(w)
    for mask in range(1 << (p - free)):
        cols = list(range(free)) + [free + j for j in range(p - free) if mask >> j & 1]
        if not cols or len(cols) > len(y):
            continue
        sol, *_ = np.linalg.lstsq(a[:, cols] * sw[:, None], y * sw, rcond=None)
        if np.any(sol[free:] < 0):
            continue
        theta = np.zeros(p)
        theta[cols] = sol
        r = y - a @ theta
        cost = float(np.sum(w * r * r))
        if cost < best_cost:
            best, best_cost = theta, cost
    return best


def fit_noise_model(
    tau: np.ndarray, sig: np.ndarray, edf: np.ndarray, short_term: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(θ, 1-σ errors of θ), θ = (N², F² B², K²) >= 0, fitting
    σ² = [q/τ²] + N²/τ + F² B² + K² τ/3 weighted by edf / (2 model²)
    (reweighted ``FIT_ITERATIONS`` times).

    Args:
        tau: (t,) s; sig: (t,) measured σ; edf: (t,) equivalent degrees of freedom.
        short_term: also fit q/τ² (q of either sign, not returned): what remains of
            a filter (q < 0: filtered white noise has σ² = N²/τ − q'/τ² past the
            filter's length) or of quantisation (q = 3 Q² > 0) at the first τ.
    """
    y = sig * sig
    cols = [1.0 / tau, np.ones_like(tau), tau / 3.0]
    free = 1 if short_term else 0
    if short_term:
        cols.insert(0, 1.0 / (tau * tau))
    a = np.column_stack(cols)
    model = y.copy()
    theta = np.zeros(a.shape[1])
    for _ in range(FIT_ITERATIONS):
        w = edf / (2.0 * model * model)  # Var σ̂² = 2 σ⁴ / ν
        theta = _nonneg_wls(a, y, w, free)
        model = np.maximum(a @ theta, 0.01 * y)  # (a model near 0 would take all weight)
    w = edf / (2.0 * model * model)
    normal = a.T @ (a * w[:, None])
    err = np.full(a.shape[1], np.inf)
    used = np.ones(a.shape[1], dtype=bool)
    used[free:] = theta[free:] > 0
    idx = np.flatnonzero(used)
    try:  # errors of the terms in the model, the others held at 0
        cov = np.linalg.inv(normal[np.ix_(idx, idx)])
        err[idx] = np.sqrt(np.maximum(np.diag(cov), 0.0)) * CORRELATION_INFLATION
    except np.linalg.LinAlgError:
        pass
    for j in np.flatnonzero(~used):  # a term at 0: the error it would have alone
        if normal[j, j] > 0:
            err[j] = CORRELATION_INFLATION / math.sqrt(normal[j, j])
    return theta[free:], err[free:]


def _dominant_range(tau: np.ndarray, terms: np.ndarray, j: int) -> tuple[float, float] | None:
    """(first, last) τ where term j is the largest of the model's terms (t, 3)."""
    top = np.flatnonzero((np.argmax(terms, axis=1) == j) & (terms[:, j] > 0))
    if not top.size:
        return None
    return float(tau[top[0]]), float(tau[top[-1]])


def identify_noise(result: AllanResult, axis: int = 0) -> NoiseParameters:
    """White noise density, bias instability and rate random walk of one axis, from
    the weighted fit of the module doc over the τ with at least 3 equivalent degrees
    of freedom (all if fewer than 3 have) from the start of the −½ slope on."""
    sig_all = result.adev[:, axis]
    ok = (result.edf >= MIN_EDF_FOR_FIT) & (sig_all > 0)
    if ok.sum() < 3:
        ok = sig_all > 0
    if not ok.any():
        raise ValueError("Allan deviation is zero everywhere (constant data?)")
    tau, sig, edf = result.tau_s[ok], sig_all[ok], result.edf[ok]
    s0 = fit_start(tau, sig)
    ft, fs, fe = tau[s0:], sig[s0:], edf[s0:]
    theta, err = fit_noise_model(ft, fs, fe, short_term=_short_term_needed(tau, sig, s0))
    n2, c, k2 = theta
    terms = np.column_stack([n2 / ft, np.full_like(ft, c), k2 * ft / 3.0])
    jmin = int(np.argmin(sig))
    if n2 > 0:
        n_density = math.sqrt(n2)
        n_err: float | None = err[0] / (2.0 * n_density)
    else:  # no white term at all: the shortest fitted point read on a −½ line
        n_density, n_err = float(fs[0] * math.sqrt(ft[0])), None
    k_seen = k2 > DETECT_SIGMA * err[2] and _dominant_range(ft, terms, 2) is not None
    k_value = math.sqrt(k2) if k_seen else None
    k_err = err[2] / (2.0 * math.sqrt(k2)) if k_seen else None
    b_seen = c > DETECT_SIGMA * err[1] and _dominant_range(ft, terms, 1) is not None
    if b_seen:
        b_value = math.sqrt(c) / FLICKER_FACTOR
        b_err: float | None = err[1] / (2.0 * math.sqrt(c) * FLICKER_FACTOR)
    else:  # F² B² <= σ²_min: an upper bound
        b_value, b_err = float(sig[jmin] / FLICKER_FACTOR), None
    white_range = _dominant_range(ft, terms, 0) or (float(ft[0]), float(ft[0]))
    return NoiseParameters(
        white_noise_density=float(n_density),
        bias_instability=float(b_value),
        random_walk=None if k_value is None else float(k_value),
        tau_white_s=white_range,
        tau_bias_s=float(tau[jmin]),
        tau_random_walk_s=_dominant_range(ft, terms, 2) if k_seen else None,
        bias_instability_is_bound=not b_seen,
        white_noise_density_err=None if n_err is None else float(n_err),
        bias_instability_err=None if b_err is None else float(b_err),
        random_walk_err=None if k_err is None else float(k_err),
        random_walk_bound=None
        if k_seen or not math.isfinite(err[2])
        else float(math.sqrt(max(k2, 0.0) + DETECT_SIGMA * err[2])),
        tau_fit_s=(float(ft[0]), float(ft[-1])),
        filter_rise=bool(s0 > 0 and sig[0] < fs[0] * math.sqrt(ft[0] / tau[0])),
    )
