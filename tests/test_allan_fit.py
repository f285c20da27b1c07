"""The Allan noise fit (N, B, K with errors), the still test sized in samples, the
temperature slope, the honest rate and the Kalibr export of ``--allan``.

Seeded simulations with known truth: white noise of density N, flicker noise of
one-sided PSD h/f with h = B²/π (so σ² = 2 ln 2 · h = 0.664² B², IEEE Std 952), and a
bias random walk of density K. The fit states 1-σ errors; each recovered term must
lie within 3 of them of the truth (and within a stated fraction).
"""

import json
import math
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from imu_tui.calibration.allan import FLICKER_FACTOR, allan_deviation, identify_noise
from imu_tui.calibration.static import (
    AUTO_MIN_MPS2,
    BLOCK_SAMPLES,
    auto_threshold,
    covered,
    still_mask,
    window_mean_norm,
    window_samples,
    window_std,
)

G = 9.80665


def flicker(rng, n, rate, b):
    """Flicker noise with σ²(τ) = 0.664² b² (one-sided PSD b²/(π f)), by FFT shaping."""
    w = np.fft.rfft(rng.normal(0.0, 1.0, n))
    f = np.fft.rfftfreq(n, 1.0 / rate)
    gain = np.zeros_like(f)
    gain[1:] = np.sqrt(b * b / math.pi / f[1:] * rate / 2.0)  # white of unit var: PSD 2/rate
    return np.fft.irfft(w * gain, n)


def simulate(rng, n, rate, n_dens, b=0.0, k=0.0, ma=0):
    """White noise N (optionally through a moving average of ``ma`` samples, DC gain 1:
    a decimation filter), flicker B and a bias random walk K; (n,) m/s^2."""
    dt = 1.0 / rate
    y = rng.normal(0.0, n_dens / math.sqrt(dt), n)
    if ma:
        y = np.convolve(y, np.ones(ma) / ma, mode="same")
    if b:
        y += flicker(rng, n, rate, b)
    if k:
        y += np.cumsum(rng.normal(0.0, k * math.sqrt(dt), n))
    return y


def terms(n_dens, tau_white_flicker, tau_flicker_walk):
    """(N, B, K) whose white/flicker and flicker/walk crossings lie at the given τ."""
    c = n_dens * n_dens / tau_white_flicker  # N²/τ1 = F² B²
    return n_dens, math.sqrt(c) / FLICKER_FACTOR, math.sqrt(3.0 * c / tau_flicker_walk)


def within(value, err, truth, n_err=3.0):
    return value is not None and err is not None and abs(value - truth) <= n_err * err


@pytest.mark.parametrize(
    "rate, n, crossings, seed",
    [
        (1.0, 100_000, (50.0, 2000.0), 11),  # 28 h at 1 Hz
        (10.0, 216_000, (5.0, 200.0), 12),  # 6 h at 10 Hz
        (1000.0, 2_000_000, (0.5, 20.0), 13),  # 33 min at 1 kHz
    ],
)
def test_fit_recovers_n_b_k_within_their_stated_errors(rate, n, crossings, seed):
    n_true, b_true, k_true = terms(1e-3, *crossings)
    y = simulate(np.random.default_rng(seed), n, rate, n_true, b_true, k_true)
    p = identify_noise(allan_deviation(y, rate))
    assert within(p.white_noise_density, p.white_noise_density_err, n_true)
    assert p.white_noise_density_err < 0.02 * n_true
    assert not p.bias_instability_is_bound
    assert within(p.bias_instability, p.bias_instability_err, b_true)
    assert p.bias_instability_err < 0.1 * b_true
    assert within(p.random_walk, p.random_walk_err, k_true)
    assert p.random_walk_err < 0.3 * k_true
    # each term is the largest where the simulation puts it
    assert p.tau_white_s[1] < crossings[0] * 2 and p.tau_random_walk_s[0] > crossings[1] / 2
    assert not p.filter_rise


def test_stated_errors_cover_the_truth_over_seeds():
    n_true, b_true, k_true = terms(1e-3, 5.0, 200.0)
    z = []
    for seed in range(8):
        y = simulate(np.random.default_rng(100 + seed), 216_000, 10.0, n_true, b_true, k_true)
        p = identify_noise(allan_deviation(y, 10.0))
        z += [
            (p.white_noise_density - n_true) / p.white_noise_density_err,
            (p.bias_instability - b_true) / p.bias_instability_err,
            (p.random_walk - k_true) / p.random_walk_err,
        ]
    z = np.abs(z)
    assert np.mean(z < 1.0) > 0.5  # about 68 % within 1 error
    assert np.all(z < 3.5)


def test_k_is_never_read_on_a_decimation_filter_rise():
    # a phone-like 10 Hz capture: white noise through a 1 s moving average, plus a walk
    rate, n_true, k_true = 10.0, 1e-3, 1e-5
    y = simulate(np.random.default_rng(5), 216_000, rate, n_true, k=k_true, ma=10)
    res = allan_deviation(y, rate)
    p = identify_noise(res)
    assert p.filter_rise
    assert p.tau_fit_s[0] >= 1.0  # the filter (1 s) is left out of the fit
    assert within(p.random_walk, p.random_walk_err, k_true)
    assert p.tau_random_walk_s[0] > 100.0
    assert within(p.white_noise_density, p.white_noise_density_err, n_true)
    # the trap: the +1/2 slope of the filter's rise (tau 0.2-0.4 s) read as K
    sig, tau = res.adev[:, 0], res.tau_s
    slope = np.diff(np.log(sig)) / np.diff(np.log(tau))
    assert slope[1] > 0.35  # the rise
    k_on_rise = sig[2] * math.sqrt(3.0 / tau[2])  # σ = K √(τ/3) at τ = 0.4 s
    assert k_on_rise > 100 * k_true


def test_white_noise_only_sees_no_k_and_bounds_it():
    rng = np.random.default_rng(8)
    y = simulate(rng, 60_000, 100.0, 2e-3)
    p = identify_noise(allan_deviation(y, 100.0))
    assert p.random_walk is None and p.random_walk_err is None
    assert p.random_walk_bound is not None and p.random_walk_bound > 0
    assert p.bias_instability_is_bound
    assert within(p.white_noise_density, p.white_noise_density_err, 2e-3)


# ---- the still test's window statistics ------------------------------------------------
def window_std_reference(a, w):
    """The (n, 3) formula the per-axis version replaced (cumulative sums from the start)."""
    a = a - a.mean(axis=0)
    c1 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    c2 = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a * a, axis=0)])
    s1, s2 = c1[w:] - c1[:-w], c2[w:] - c2[:-w]
    return np.sqrt(np.maximum(s2 / w - (s1 / w) ** 2, 0.0).max(axis=1))


def still_reference(s, thr, n, w):
    ok = s < thr
    cover = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(n)
    lo, hi = np.clip(idx - w + 1, 0, len(ok)), np.clip(idx + 1, 0, len(ok))
    return (cover[hi] - cover[lo]) > 0


@pytest.mark.parametrize("n, w", [(3000, 50), (20_000, 7), (150_000, 2000), (70_000, 70_000)])
def test_window_std_per_axis_equals_the_old_formula(n, w):
    rng = np.random.default_rng(n)
    a = rng.normal(0.0, 0.02, (n, 3)) + [0.1, -0.2, G]
    a[n // 3 : n // 2] += 0.5 * np.sin(np.arange(n // 2 - n // 3) / 10.0)[:, None]  # a move
    new = window_std(a, w)
    np.testing.assert_allclose(new, window_std_reference(a, w), rtol=0, atol=1e-12)  # m/s^2
    # and the exact (two-pass) standard deviation of a few windows
    for i in {0, max(n // 3 - w // 2, 0), len(new) - 1}:
        assert abs(new[i] - a[i : i + w].std(axis=0).max()) < 1e-12
    # the still test: its window is at least 50 samples; each sample still when a still
    # window covers it, as the old per-sample cover count said
    ws = window_samples(w / 100.0, 100.0, n)
    assert ws == min(max(w, 50), n)
    s = window_std(a, ws)
    thr = auto_threshold(s)
    still, used = still_mask(np.arange(n) / 100.0, a, w / 100.0, rate_hz=100.0)
    assert used == thr
    np.testing.assert_array_equal(still, still_reference(s, thr, n, ws))
    assert 0 < still.sum() < n or w == n


def test_window_std_stays_exact_on_long_captures():
    # the old formula's sums from the start lose about n·eps; per-block sums do not
    n, w = 1_000_000, 50
    rng = np.random.default_rng(9)
    a = rng.normal(0.0, 0.02, (n, 3)) + [0.1, -0.2, G]
    a[n // 3 : n // 2] += 0.5 * np.sin(np.arange(n // 2 - n // 3) / 10.0)[:, None]
    new = window_std(a, w)
    for i in np.linspace(0, len(new) - 1, 200).astype(int):
        assert abs(new[i] - a[i : i + w].std(axis=0).max()) < 1e-12


def test_window_mean_norm_and_cover_equal_the_n_by_3_formula():
    # the gyro's turning test (calibration.gyro.split_turning) on per-axis block sums
    rng = np.random.default_rng(6)
    n, w = 30_000, 50
    g = rng.normal(0.0, 0.01, (n, 3)) + [0.01, -0.02, 0.005]
    g[9_000:9_400, 2] += 1.0  # a turn
    g[20_000, 1] = np.nan
    b0 = np.array([0.01, -0.02, 0.005])
    d = np.nan_to_num(g - b0, nan=1e9)
    c = np.vstack([np.zeros((1, 3)), np.cumsum(d, axis=0)])
    ref = np.linalg.norm((c[w:] - c[:-w]) / w, axis=1)
    got = window_mean_norm(g, w, b0, nan=1e9)
    # before the NaN (after it, the old sums from the start carried its 1e9 on: 1e-8 off)
    np.testing.assert_allclose(got[:19_000], ref[:19_000], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[20_000 - w + 1 : 20_001], 1e9 / w, rtol=1e-6)
    turning = ref > 0.05
    np.testing.assert_array_equal(got > 0.05, turning)
    cover = np.concatenate([[0], np.cumsum(turning)])
    idx = np.arange(n)
    lo, hi = np.clip(idx - w + 1, 0, len(turning)), np.clip(idx + 1, 0, len(turning))
    np.testing.assert_array_equal(covered(turning, w), (cover[hi] - cover[lo]) > 0)
    assert covered(turning, w)[9_000:9_400].all() and not covered(turning, w)[:8_900].any()


def test_window_std_holds_no_n_by_3_temporaries():
    n = 400_000
    a = np.random.default_rng(1).normal(0.0, 0.02, (n, 3))
    tracemalloc.start()
    window_std(a, 50)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # the (n − w + 1,) result plus block buffers; the old formula held about 12 (n, 3)
    assert peak < 8 * n + 5 * 8 * BLOCK_SAMPLES + 200_000, peak


# ---- --allan end to end ----------------------------------------------------------------
def write_capture(path, t, accel, gyro=None, temp=None):
    cols = [t, *accel.T]
    head = ["t_s", "ax_mps2", "ay_mps2", "az_mps2"]
    if gyro is not None:
        cols += list(gyro.T)
        head += ["gx_radps", "gy_radps", "gz_radps"]
    if temp is not None:
        cols.append(temp)
        head.append("temp_c")
    np.savetxt(path, np.column_stack(cols), fmt="%.9g", delimiter=",",
               header=",".join(head), comments="")  # fmt: skip


def allan(*args):
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--allan", *map(str, args)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    return proc


def phone_like(rng, n, rate):
    """A quantised, low-passed static accelerometer of 0.01 m/s^2 (1 mg) per sample."""
    n_dens = 0.02 / math.sqrt(rate)  # 0.02 m/s^2 per sample, halved by the 4-sample filter
    a = np.column_stack([simulate(rng, n, rate, n_dens, k=2e-6, ma=4) for _ in range(3)])
    a += [0.05, -0.1, G]
    q = 0.0024  # m/s^2 per count
    return np.round(a / q) * q


@pytest.mark.parametrize("rate, hours", [(10.0, 6.0), (1.0, 24.0)])
def test_long_low_rate_static_capture_is_not_motion_with_default_options(tmp_path, rate, hours):
    rng = np.random.default_rng(int(rate))
    n = int(hours * 3600 * rate)
    t = np.arange(n) / rate
    a = phone_like(rng, n, rate)
    # the old window (0.5 s, 5 samples at 10 Hz, 2 at 1 Hz) called such captures motion
    w_old = max(2, int(round(0.5 * rate)))
    s = window_std(a, w_old)
    assert (s >= max(auto_threshold(s), AUTO_MIN_MPS2)).any()
    path = tmp_path / "static.csv"
    write_capture(path, t, a)
    proc = allan(path, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["rate_hz"] == pytest.approx(rate)
    assert doc["samples"] == n


def test_motion_is_still_refused(tmp_path):
    rng = np.random.default_rng(3)
    rate, n = 10.0, 20_000
    t = np.arange(n) / rate
    a = phone_like(rng, n, rate)
    a[12_000:12_100, 0] += 2.0 * np.sin(np.arange(100) / 3.0)  # 10 s of handling
    path = tmp_path / "moved.csv"
    write_capture(path, t, a)
    proc = allan(path)
    assert proc.returncode == 1
    assert f"{path}:12003: motion at t = 1200.10 s" in proc.stderr, proc.stderr


def test_temperature_slope_and_corrected_deviation(tmp_path):
    rng = np.random.default_rng(21)
    rate, n = 50.0, 180_000  # 1 h
    t = np.arange(n) / rate
    temp = 30.0 + 8.0 * np.sin(2 * np.pi * t / 1800.0)  # °C, two warm-ups
    slope_a = np.array([2e-3, -1e-3, 5e-4])  # m/s^2 per °C
    slope_g = np.array([1e-4, 0.0, -2e-4])  # rad/s per °C
    a = [0.02, -0.03, G] + rng.normal(0, 5e-3, (n, 3)) + (temp - 30.0)[:, None] * slope_a
    g = [1e-3, 0, 0] + rng.normal(0, 1e-3, (n, 3)) + (temp - 30.0)[:, None] * slope_g
    path = tmp_path / "warm.csv"
    write_capture(path, t, a, g, np.round(temp, 2))
    proc = allan(path, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    block = doc["temperature"]
    assert block["column"] == "temp_c"
    assert block["min"] == pytest.approx(22.0, abs=0.01)
    assert block["max"] == pytest.approx(38.0, abs=0.01)
    for key, truth in (("axes", slope_a), ("gyro_axes", slope_g)):
        for i, axis in enumerate("xyz"):
            entry = block[key][axis]
            assert abs(entry["bias_slope"] - truth[i]) < 4 * entry["bias_slope_err"]
            assert abs(entry["bias_slope"] - truth[i]) < 0.02 * max(abs(truth[i]), 1e-4)
            # corrected: white noise all the way; uncorrected: the temperature swing
            corrected = entry["corrected"]
            sigma = 5e-3 if key == "axes" else 1e-3
            n_true = sigma / math.sqrt(rate)
            assert corrected["white_noise_density"] == pytest.approx(n_true, rel=0.05)
            assert corrected["adev"][-1] < 3 * n_true / math.sqrt(corrected["tau_s"][-1])
            if abs(truth[i]) > 0:
                assert doc[key][axis]["adev"][-1] > 10 * corrected["adev"][-1]
    table = allan(path)
    assert "temperature column temp_c: 22 to 38" in table.stdout, table.stdout
    assert "bias slope +2.00" in table.stdout


def test_bursty_host_stamps_use_the_honest_rate(tmp_path):
    rng = np.random.default_rng(4)
    rate, n, n_true = 100.0, 60_000, 1e-3
    # a host reading whenever it wakes (exponential waits): bursts of stamps 0.1 ms apart
    true_t = np.arange(n) / rate
    wake = np.cumsum(rng.exponential(0.08, n))
    wake = wake[wake < true_t[-1] + 1.0]
    arrive = wake[np.searchsorted(wake, true_t)]  # each sample waits for the next read
    rank = np.arange(n) - np.searchsorted(arrive, arrive)  # place within its burst
    stamps = np.maximum.accumulate(arrive + 1e-4 * rank)
    a = [0, 0, G] + rng.normal(0, n_true * math.sqrt(rate), (n, 3))
    path = tmp_path / "bursty.csv"
    write_capture(path, stamps - stamps[0], a)
    proc = allan(path, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["rate_hz"] == pytest.approx(rate, rel=0.01)
    assert doc["axes"]["x"]["white_noise_density"] == pytest.approx(n_true, rel=0.05)
    assert "mean rate" in proc.stderr


def parse_simple_yaml(text):
    """``key: value`` lines (comments after #) of the flat imu.yaml."""
    out = {}
    for line in text.splitlines():
        body = line.split("#", 1)[0].strip()
        if body:
            key, _, value = body.partition(":")
            out[key.strip()] = value.strip()
    return out


ROOT = Path(__file__).resolve().parents[1]


def test_kalibr_yaml_holds_the_json_figures(tmp_path):
    out, yml = tmp_path / "allan.json", tmp_path / "imu.yaml"
    proc = allan(ROOT / "recordings" / "static.csv", "--out", out, "--kalibr", yml)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    y = parse_simple_yaml(yml.read_text())
    assert set(y) == {
        "rostopic",
        "update_rate",
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "gyroscope_noise_density",
        "gyroscope_random_walk",
    }
    assert y["rostopic"] == "/imu0"
    assert float(y["update_rate"]) == pytest.approx(doc["rate_hz"], rel=1e-9)
    acc, gyr = doc["axes"], doc["gyro_axes"]
    assert float(y["accelerometer_noise_density"]) == max(
        acc[a]["white_noise_density"] for a in "xyz"
    )
    assert float(y["gyroscope_noise_density"]) == max(gyr[a]["white_noise_density"] for a in "xyz")
    # K is not seen in two minutes: per quantity the largest over the axes of the
    # JSON's random_walk_bound (the text's "K <"), as --noise-from takes it
    for key, block in (("accelerometer_random_walk", acc), ("gyroscope_random_walk", gyr)):
        assert all(block[a]["random_walk"] is None for a in "xyz")
        bound = max(block[a]["random_walk_bound"] for a in "xyz")
        assert float(y[key]) == bound
        worst = max("xyz", key=lambda a, b=block: b[a]["random_walk_bound"])
        line = next(x for x in yml.read_text().splitlines() if x.startswith(key))
        assert f"axis {worst};" in line, line
    worst_n = max("xyz", key=lambda a: acc[a]["white_noise_density"])
    assert f"(white noise N, axis {worst_n})" in yml.read_text()
    assert "upper bound" in yml.read_text() and "largest over" in yml.read_text()


def test_kalibr_needs_a_gyro(tmp_path):
    rng = np.random.default_rng(2)
    t = np.arange(3000) / 50.0
    path = tmp_path / "accel_only.csv"
    write_capture(path, t, [0, 0, G] + rng.normal(0, 0.01, (3000, 3)))
    yml = tmp_path / "imu.yaml"
    proc = allan(path, "--kalibr", yml)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith(f"imu-tui: {path}: --kalibr needs")
    assert "Traceback" not in proc.stderr
    assert not yml.exists()
