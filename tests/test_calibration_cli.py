"""``imu-tui --calibrate`` and ``--allan`` end to end (subprocess, real files)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from imu_tui.calibration import Calibration

G = 9.80665
MG = G / 1000
BIAS = np.array([0.25, -0.18, 0.35])
SCALE = np.array([1.006, 0.996, 1.008])


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def axes_dirs(corners=False):
    d = [s * e for e in np.eye(3) for s in (1, -1)]
    if corners:
        d += [np.array([x, y, z]) / np.sqrt(3) for x in (1, -1) for y in (1, -1) for z in (1, -1)]
    return np.array(d)


def capture(rng, dirs, rate=100.0, still_s=5.0, turn_s=2.0, noise=0.01, t0=0.0):
    """Poses in ``dirs`` with turns between, through a bias + scale sensor: t (n,), a (n, 3)."""
    parts = []
    for k, d in enumerate(dirs):
        parts.append(np.repeat(d[None] * G, int(still_s * rate), axis=0))
        if k + 1 < len(dirs):
            s = np.linspace(0, 1, int(turn_s * rate))[:, None]
            path = (1 - s) * d + s * dirs[k + 1] + 0.3 * np.sin(np.pi * s)
            parts.append(G * path / np.linalg.norm(path, axis=1, keepdims=True) + 2 * np.sin(9 * s))
    a = np.vstack(parts) * SCALE + BIAS + rng.normal(0, noise, (sum(map(len, parts)), 3))
    return t0 + np.arange(len(a)) / rate, a


def write_csv(path, t, a, unit="mps2"):
    scale = 1 / G if unit == "g" else 1.0
    cols = [t] + [a[:, i] * scale for i in range(3)]
    header = "t_s," + ",".join(f"a{x}_{unit}" for x in "xyz")
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.9g")
    return path


def test_calibrate_one_long_capture(tmp_path):
    t, a = capture(np.random.default_rng(1), axes_dirs())
    f = write_csv(tmp_path / "tumble.csv", t, a)
    out = tmp_path / "cal.json"
    proc = run("--calibrate", f, "--out", out)
    assert proc.returncode == 0, proc.stderr
    cal = Calibration.load(out)
    assert cal.kind == "six-position" and cal.orientations == 6
    assert np.max(np.abs(cal.bias_array - BIAS)) < 1 * MG
    assert np.max(np.abs(np.diag(cal.matrix_array) * SCALE - 1)) < 1e-3
    assert cal.source_files == (str(f),)
    lines = proc.stdout.splitlines()
    assert any("residual" in x for x in lines)
    pose_rows = [x for x in lines if x.strip()[:1].isdigit()]
    assert len(pose_rows) == 6 and all("tumble.csv" in x for x in pose_rows)
    assert f"written: {out}" in proc.stdout


def test_calibrate_one_file_per_pose_full_fit_and_json(tmp_path):
    rng = np.random.default_rng(2)
    files = []
    for k, d in enumerate(axes_dirs(corners=True)):
        t, a = capture(rng, d[None], still_s=3.0)
        files.append(write_csv(tmp_path / f"pose{k:02d}.csv", t, a))
    out = tmp_path / "cal.json"
    proc = run("--calibrate", *files, "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["calibration"]["kind"] == "full"
    assert len(doc["poses"]) == 14 and doc["warnings"] == []
    cal = Calibration.load(out)
    assert cal.to_dict() == doc["calibration"]
    assert np.max(np.abs(cal.bias_array - BIAS)) < 1 * MG
    assert np.max(np.abs(np.diag(cal.matrix_array) * SCALE - 1)) < 1e-3
    # the same poses, fitted six-position only
    proc = run("--calibrate", *files, "--out", out, "--fit", "six-position")
    assert proc.returncode == 0 and Calibration.load(out).kind == "six-position"


def test_gravity_option_is_used(tmp_path):
    t, a = capture(np.random.default_rng(3), axes_dirs(), noise=0.0)
    f = write_csv(tmp_path / "c.csv", t, a)
    proc = run("--calibrate", f, "--out", tmp_path / "cal.json", "--gravity", 9.7803)
    assert proc.returncode == 0, proc.stderr
    cal = Calibration.load(tmp_path / "cal.json")
    assert cal.gravity_mps2 == 9.7803
    # the data were made with standard g: the fitted scale absorbs the ratio
    np.testing.assert_allclose(1 / np.diag(cal.matrix_array), SCALE * G / 9.7803, rtol=1e-6)


def test_a_pose_that_was_not_still_is_warned_about(tmp_path):
    rng = np.random.default_rng(4)
    t, a = capture(rng, axes_dirs(), still_s=6.0)
    pose3 = (t >= 14.0) & (t < 20.0)  # third pose: slowly tilting by ~1 deg
    a[pose3, 0] += np.linspace(0, 0.17, pose3.sum())
    f = write_csv(tmp_path / "c.csv", t, a)
    proc = run("--calibrate", f, "--out", tmp_path / "cal.json")
    assert proc.returncode == 0, proc.stderr
    warn = [x for x in proc.stderr.splitlines() if "not still" in x]
    assert len(warn) == 1 and warn[0].startswith(f"warning: {f}:")


def assert_fails(proc, *needles, out=None):
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    err = proc.stderr.strip().splitlines()
    assert len(err) >= 1 and "Traceback" not in proc.stderr
    for n in needles:
        assert n in err[-1], err[-1]
    if out is not None:
        assert not out.exists() or out.read_text() == "old"


def test_motion_throughout_is_refused_and_nothing_written(tmp_path):
    rng = np.random.default_rng(5)
    t = np.arange(0, 10, 0.01)
    a = np.array([0, 0, G]) + 3.0 * np.sin(2 * np.pi * t)[:, None] + rng.normal(0, 0.01, (1000, 3))
    f = write_csv(tmp_path / "moving.csv", t, a)
    out = tmp_path / "cal.json"
    out.write_text("old")
    assert_fails(run("--calibrate", f, "--out", out), str(f), "moves throughout", out=out)


def test_too_short_capture_is_refused(tmp_path):
    t, a = capture(np.random.default_rng(6), axes_dirs()[:1], still_s=0.5)
    f = write_csv(tmp_path / "short.csv", t, a)
    out = tmp_path / "cal.json"
    assert_fails(run("--calibrate", f, "--out", out), str(f), "too short", out=out)


def test_mixed_units_and_rates_are_refused(tmp_path):
    rng = np.random.default_rng(7)
    t, a = capture(rng, axes_dirs()[:1])
    f1 = write_csv(tmp_path / "a.csv", t, a)
    f2 = write_csv(tmp_path / "b.csv", t, a, unit="g")
    out = tmp_path / "cal.json"
    assert_fails(run("--calibrate", f1, f2, "--out", out), "b.csv", "in g but", out=out)
    f3 = write_csv(tmp_path / "c.csv", t[::2], a[::2])  # 50 Hz
    assert_fails(run("--calibrate", f1, f3, "--out", out), "c.csv", "sample rate 50", out=out)


def test_too_few_orientations_says_what_to_capture(tmp_path):
    t, a = capture(np.random.default_rng(8), axes_dirs()[:5])
    f = write_csv(tmp_path / "five.csv", t, a)
    out = tmp_path / "cal.json"
    assert_fails(run("--calibrate", f, "--out", out), "missing: -z", out=out)
    assert_fails(run("--calibrate", f, "--out", out, "--fit", "full"), "capture next", out=out)


def test_bias_only_from_one_flat_pose(tmp_path):
    t, a = capture(np.random.default_rng(9), np.array([[0, 0, 1.0]]))
    f = write_csv(tmp_path / "flat.csv", t, a)
    out = tmp_path / "cal.json"
    proc = run("--calibrate", f, "--out", out)
    assert proc.returncode == 0, proc.stderr
    cal = Calibration.load(out)
    assert cal.kind == "bias-only"
    # bias-only can't tell scale from bias on the vertical axis: z absorbs (s_z - 1) g
    np.testing.assert_allclose(cal.bias_array[:2], BIAS[:2], atol=1 * MG)


def test_bad_still_options_are_usage_errors(tmp_path):
    proc = run("--calibrate", "x.csv", "--out", tmp_path / "c.json", "--still-window", "0")
    assert proc.returncode == 2 and "--still-window" in proc.stderr


# ---- --allan ---------------------------------------------------------------------------


def static_file(tmp_path, seconds=300.0, rate=100.0, density=90e-6 * G, seed=10):
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    a = np.array([0.02, -0.03, G]) + rng.normal(0, density * np.sqrt(rate), (n, 3))
    return write_csv(tmp_path / "static.csv", np.arange(n) / rate, a), density


def test_allan_table_json_and_plot(tmp_path):
    f, density = static_file(tmp_path)
    proc = run("--allan", f)
    assert proc.returncode == 0, proc.stderr
    assert "tau_s" in proc.stdout and "qa = " in proc.stdout and "ug/rtHz" in proc.stdout
    out = tmp_path / "allan.json"
    proc = run("--allan", f, "--json", "--out", out)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert json.loads(out.read_text()) == doc
    assert set(doc["axes"]) == {"x", "y", "z"}
    assert doc["units"]["adev"] == "m/s^2"
    assert doc["units"]["white_noise_density"] == "m/s^2/sqrt(Hz)"
    for ax in doc["axes"].values():
        assert len(ax["tau_s"]) == len(ax["adev"]) == len(ax["adev_lo"]) == len(ax["adev_hi"])
        assert all(
            lo < d < hi for lo, d, hi in zip(ax["adev_lo"], ax["adev"], ax["adev_hi"], strict=True)
        )
        assert ax["white_noise_density"] == pytest.approx(density, rel=0.05)
        assert ax["filter"]["qa"] == pytest.approx(ax["white_noise_density"] ** 2)
        assert ax["datasheet"]["white_noise_density_ug_per_sqrt_hz"] == pytest.approx(90, rel=0.05)
        assert {"bias_instability", "random_walk"} <= set(ax)
    proc = run("--allan", f, "--plot")
    assert proc.returncode == 0, proc.stderr
    assert "slope -1/2" in proc.stdout and "Allan deviation" in proc.stdout
    assert "\x1b[" not in proc.stdout  # no colour codes into a pipe


def test_allan_refuses_motion_short_captures_and_bad_calibrations(tmp_path):
    f, _ = static_file(tmp_path)
    data = np.loadtxt(f, delimiter=",", skiprows=1)
    data[15000:15100, 1] += 2.0 * np.sin(np.linspace(0, 6 * np.pi, 100))  # a knock at 150 s
    moving = tmp_path / "moving.csv"
    np.savetxt(moving, data, delimiter=",", header="t_s,ax_mps2,ay_mps2,az_mps2", comments="")
    proc = run("--allan", moving)
    assert_fails(proc, f"{moving}:", "motion at t = 15", "static capture")
    line = int(proc.stderr.split(f"{moving}:")[1].split(":")[0])
    assert 15000 < line < 15102
    short = write_csv(tmp_path / "short.csv", data[:500, 0], data[:500, 1:])
    assert_fails(run("--allan", short), "too short for Allan")
    cal = Calibration.identity().to_dict()
    for change, msg in (({"format_version": 3}, "newer"), ({"units": "g"}, "units 'g'")):
        p = tmp_path / "cal.json"
        p.write_text(json.dumps({**cal, **change}))
        assert_fails(run("--allan", f, "--calibration", p), str(p), msg)


def test_allan_of_a_simulated_static_recording(tmp_path):
    rec = tmp_path / "sim.csv"
    proc = run("--simulate", "static", "--out", rec, "--duration", 120, "--seed", 3)
    assert proc.returncode == 0, proc.stderr
    proc = run("--allan", rec, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    meta = json.loads((tmp_path / "sim.csv.meta.json").read_text())
    truth = meta["simulated"]["sensor_model"]["noise_density"]
    for k, ax in enumerate("xyz"):
        assert doc["axes"][ax]["white_noise_density"] == pytest.approx(truth[k], rel=0.05)


def test_calibrate_a_simulated_six_position_recording(tmp_path):
    rec = tmp_path / "six.csv"
    proc = run("--simulate", "six-position", "--out", rec, "--duration", 120, "--seed", 4)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "cal.json"
    proc = run("--calibrate", rec, "--out", out)
    assert proc.returncode == 0, proc.stderr
    cal = Calibration.load(out)
    model = json.loads((tmp_path / "six.csv.meta.json").read_text())["simulated"]["sensor_model"]
    assert cal.kind == "six-position"
    # the bias drifts (random walk) and a few mrad of misalignment are not modelled: 1 mg
    np.testing.assert_allclose(cal.bias_array, model["bias_mps2"], atol=1 * MG)
    np.testing.assert_allclose(
        np.diag(cal.matrix_array) * (1 + np.array(model["scale_error"])), 1, atol=1e-3
    )


def test_raw_counts_need_and_use_the_sensor_profile(tmp_path):
    t, a = capture(np.random.default_rng(11), axes_dirs())
    counts = np.round(a / (0.061e-3 * G))  # minimu9v5 at ±2 g: 0.061 mg per count
    f = tmp_path / "raw.csv"
    np.savetxt(
        f,
        np.column_stack([t, counts]),
        delimiter=",",
        header="t_s,ax_raw,ay_raw,az_raw",
        comments="",
        fmt=["%.4f", "%d", "%d", "%d"],
    )
    out = tmp_path / "cal.json"
    assert_fails(run("--calibrate", f, "--out", out), "--sensor", out=out)
    proc = run("--calibrate", f, "--out", out, "--sensor", "minimu9v5")
    assert proc.returncode == 0, proc.stderr
    assert np.max(np.abs(Calibration.load(out).bias_array - BIAS)) < 1 * MG


def test_batch_removes_the_gravity_the_calibration_was_fitted_to(tmp_path):
    """A CAL.json fitted with --gravity 9.81 scales |a| to 9.81: --batch with it removes
    9.81 unless --gravity is given; a --gravity that differs gets a note. The velocity of
    a still board then stays near 0 (removing 9.80665 would leave 3.4 mm/s² of bias)."""
    from pathlib import Path

    static = Path(__file__).resolve().parents[1] / "recordings" / "static.csv"
    cal = tmp_path / "cal.json"
    run = [sys.executable, "-m", "imu_tui"]
    fit = subprocess.run([*run, "--calibrate", str(static), "--gravity", "9.81", "--out", str(cal),
                   "-q"], capture_output=True, text=True, timeout=300)  # fmt: skip
    assert fit.returncode == 0, fit.stderr
    assert json.loads(cal.read_text())["gravity_mps2"] == 9.81
    out = {}
    for extra in ([], ["--gravity", "9.80665"]):
        est = tmp_path / f"est{len(extra)}.csv"
        proc = subprocess.run([*run, "--batch", str(static), "--calibration", str(cal), "--axes",
                        "x,y,z", "--out", str(est), *extra], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        out[len(extra)] = proc.stdout
        v = np.loadtxt(est, delimiter=",", skiprows=1, usecols=[
            est.read_text().split("\n", 1)[0].split(",").index("v_meas_z_mps")])  # fmt: skip
        out[f"v{len(extra)}"] = abs(v[-1])
    assert "gravity: +9.81 m/s^2 removed from z" in out[0] and "differs" not in out[0]
    assert "differs from the calibration's 9.81 m/s^2" in out[2]
    # 120 s still: the calibration's own gravity leaves far less drift than 9.80665's
    assert out["v0"] < 0.05 and out["v2"] > 0.3, (out["v0"], out["v2"])
