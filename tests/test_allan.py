"""Allan deviation against allantools and Stable32, confidence bounds, noise identification."""

from pathlib import Path

import allantools
import numpy as np
import pytest

from imu_tui.calibration.allan import (
    FLICKER_FACTOR,
    AllanResult,
    allan_deviation,
    chi2_quantile,
    edf_white,
    identify_noise,
    octave_m,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
OCXO = DATA / "allantools-ocxo-stable32-reference"


@pytest.mark.parametrize(
    "n, rate, offset", [(1000, 1.0, 0.0), (20_000, 100.0, 9.80665), (37, 7.5, -3)]
)
def test_equals_allantools_oadev_on_random_data(n, rate, offset):
    rng = np.random.default_rng(n)
    y = offset + rng.normal(0, 0.02, n) + np.cumsum(rng.normal(0, 1e-4, n))
    ours = allan_deviation(y, rate)
    taus, dev, _, ns = allantools.oadev(y, rate=rate, data_type="freq", taus="octave")
    np.testing.assert_allclose(ours.tau_s, taus, rtol=1e-15)
    np.testing.assert_array_equal(ours.n_terms, ns)
    np.testing.assert_allclose(ours.adev[:, 0], dev, rtol=1e-9, atol=0)


def test_equals_allantools_at_every_tau_and_per_column():
    rng = np.random.default_rng(3)
    y = rng.normal(0, 1, (500, 3)) * [1.0, 2.0, 0.5]
    m = np.arange(1, 250)
    ours = allan_deviation(y, 10.0, m=m)
    for k in range(3):
        _, dev, _, _ = allantools.oadev(y[:, k], rate=10.0, data_type="freq", taus=m / 10.0)
        np.testing.assert_allclose(ours.adev[:, k], dev, rtol=1e-9)


@pytest.mark.skipif(
    not OCXO.exists(), reason="../shared/data/allantools-ocxo-stable32-reference absent"
)
def test_matches_stable32_reference_table():
    f = np.loadtxt(OCXO / "ocxo_frequency.txt", comments="#")
    y = f / 1.0e7 - 1.0  # fractional frequency, as allantools' own test does
    table = np.loadtxt(OCXO / "stable32_oadev_alltau.txt", comments="#")
    af, n_terms, sigma = table[:, 0].astype(int), table[:, 2].astype(int), table[:, 5]
    assert len(af) > 250
    ours = allan_deviation(y, 1.0, m=af)
    np.testing.assert_array_equal(ours.m, af)
    np.testing.assert_array_equal(ours.n_terms, n_terms)  # Stable32 "#": N − 2m terms
    rel = np.abs(ours.adev[:, 0] / sigma - 1)
    assert rel.max() < 1e-3, rel.max()
    assert np.median(rel) < 2e-5


def test_white_noise_closed_form_and_density_recovered():
    rate, sigma = 100.0, 0.02  # m/s^2 per sample  ->  N = sigma / sqrt(rate)
    y = np.random.default_rng(8).normal(0, sigma, 60_000) + 9.8
    res = allan_deviation(y, rate)
    # white noise: sigma(tau) = sigma / sqrt(m), inside the bounds at most tau
    truth = sigma / np.sqrt(res.m)
    inside = (res.adev_lo[:, 0] <= truth) & (truth <= res.adev_hi[:, 0])
    assert inside.mean() > 0.5
    p = identify_noise(res)
    n_true = sigma / np.sqrt(rate)
    assert abs(p.white_noise_density / n_true - 1) < 0.05
    assert p.random_walk is None  # no +1/2 slope in white noise
    ds = p.datasheet()
    assert ds["white_noise_density_ug_per_sqrt_hz"] == pytest.approx(
        p.white_noise_density / 9.80665 * 1e6
    )
    assert ds["velocity_random_walk_m_per_s_per_sqrt_h"] == pytest.approx(
        p.white_noise_density * 60
    )
    fs = p.filter_settings(1 / rate)
    assert fs["sigma_d_mps2"] == pytest.approx(sigma, rel=0.05)
    assert fs["qa"] == pytest.approx(p.white_noise_density**2)


def test_confidence_interval_covers_the_truth_about_68_percent_of_the_time():
    rng = np.random.default_rng(21)
    m = np.array([4, 16])
    hits = np.zeros(2)
    runs = 300
    for _ in range(runs):
        res = allan_deviation(rng.normal(0, 1, 2000), 1.0, m=m)
        truth = 1 / np.sqrt(m)
        hits += (res.adev_lo[:, 0] <= truth) & (truth <= res.adev_hi[:, 0])
    coverage = hits / runs
    assert np.all((coverage > 0.6) & (coverage < 0.77)), coverage


def test_edf_and_chi2_quantiles_against_allantools_and_scipy():
    scipy_stats = pytest.importorskip("scipy.stats")
    n_phase = 10_001
    m = octave_m(n_phase - 1)
    ref = [allantools.edf_simple(n_phase, mj, 0) for mj in m]
    np.testing.assert_allclose(edf_white(n_phase, m), np.maximum(ref, 1.0), rtol=1e-12)
    nu = np.array([5.0, 10.0, 100.0, 1e4])
    for z, p in ((1.0, 0.8413447460685429), (-1.0, 0.15865525393145707)):
        np.testing.assert_allclose(chi2_quantile(z, nu), scipy_stats.chi2.ppf(p, nu), rtol=5e-3)


def test_identification_on_an_analytic_curve():
    # sigma^2 = N^2/tau + (0.664 B)^2 + K^2 tau / 3, with many degrees of freedom
    n, b, k = 1e-3, 5e-5, 1e-6
    m = 2 ** np.arange(0, 26)
    tau = m / 100.0
    sig = np.sqrt(n**2 / tau + (FLICKER_FACTOR * b) ** 2 + k**2 * tau / 3)[:, None]
    big = np.full(len(m), 1e6)
    res = AllanResult(100.0, m, tau, sig, sig, sig, big.astype(int), big, 10**9)
    p = identify_noise(res)
    assert p.white_noise_density == pytest.approx(n, rel=0.02)
    assert p.random_walk == pytest.approx(k, rel=0.1)
    # the minimum of the summed curve lies above 0.664 B (the terms add)
    assert b < p.bias_instability < 1.6 * b
    assert not p.bias_instability_is_bound
    assert p.tau_random_walk_s[0] > p.tau_bias_s > p.tau_white_s[1]


def test_random_walk_of_a_simulated_bias_recovered():
    rate, n_dens, k = 100.0, 1e-3, 1e-4
    rng = np.random.default_rng(1)
    n = 360_000
    dt = 1 / rate
    y = rng.normal(0, n_dens / np.sqrt(dt), n) + np.cumsum(rng.normal(0, k * np.sqrt(dt), n))
    p = identify_noise(allan_deviation(y, rate))
    assert p.white_noise_density == pytest.approx(n_dens, rel=0.05)
    assert p.random_walk == pytest.approx(k, rel=0.3)


def test_bad_input_is_a_value_error():
    with pytest.raises(ValueError, match="at least 3 samples"):
        allan_deviation(np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="finite"):
        allan_deviation(np.array([1.0, np.nan, 2.0, 3.0]), 1.0)
    with pytest.raises(ValueError, match="rate_hz"):
        allan_deviation(np.zeros(10), 0.0)
    with pytest.raises(ValueError, match="m must be integers"):
        allan_deviation(np.zeros(10), 1.0, m=[8])
    with pytest.raises(ValueError, match="constant"):
        identify_noise(allan_deviation(np.ones(100), 1.0))
