"""``--batch --model ins`` end to end: simulated recordings with nav truth, the summary's
navigation figures, the estimates' columns, and bad input (one line, exit 1 or 2)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

WIDE = "minimu9v5:accel=4g,gyro=1000dps"  # foot rates pass ±245 °/s


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("nav")
    out = {}
    for scenario in ("walk", "carry"):
        path = d / f"{scenario}.csv"
        proc = cli("--simulate", scenario, "--out", path, "--duration", 60, "--seed", 2,
                   "--sensor", WIDE, "-q")  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        out[scenario] = path
    return out


def columns(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_walk_summary_has_the_navigation_figures(recordings, tmp_path):
    est = tmp_path / "est.csv"
    proc = cli("--batch", recordings["walk"], "--model", "ins", "--json", "--out", est)
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["model"]["name"] == "ins" and set(s["results"]) == {"x", "y", "z"}
    rec = columns(recordings["walk"])
    true_end = np.array([rec["px_true_m"][-1], rec["py_true_m"][-1], rec["pz_true_m"][-1]])
    true_path = np.sum(
        np.linalg.norm(np.diff(np.c_[rec["px_true_m"], rec["py_true_m"]], axis=0), axis=1)
    )
    for f in ("kf", "afkf1", "afkf2"):
        nav = s["model"]["ins"][f]
        assert nav["path_length_m"] == pytest.approx(true_path, rel=0.1)
        end = np.array(nav["end_position_m"])
        # an uncalibrated board (25 mg biases, scale errors): within 3 % of the path
        assert np.linalg.norm(end - true_end) < 0.03 * true_path
        assert nav["loop_closure_m"] == pytest.approx(np.linalg.norm(end), rel=1e-9)
        assert nav["speed_rmse_true"] < 0.05 and nav["vz_rmse_true"] < 0.05
    assert 0.15 < s["model"]["still_fraction"] < 0.5 and s["model"]["still_periods"] > 30
    e = columns(est)
    for name in ("p_kf_x_m", "gbias_afkf1_z_radps", "roll_kf_rad", "yaw_afkf2_rad", "still",
                 "lambda_kf", "nis_afkf1", "bias_kf_y_mps2", "v_meas_z_mps"):  # fmt: skip
        assert name in e, name
    ok = np.isfinite(e["p_kf_x_m"])
    assert ok.mean() > 0.95
    np.testing.assert_allclose(e["p_kf_x_m"][-1], s["model"]["ins"]["kf"]["end_position_m"][0]
                               + e["p_kf_x_m"][ok][0], atol=1e-6)  # fmt: skip
    yaw_err = np.angle(np.exp(1j * (e["yaw_kf_rad"][ok] - rec["yaw_true_rad"][ok])))
    assert np.sqrt(np.mean(yaw_err**2)) < np.radians(5)


def test_carry_speed_error_is_several_times_lower_than_zupt(recordings, tmp_path):
    rec = columns(recordings["carry"])
    speed_true = np.hypot(rec["vx_true_mps"], rec["vy_true_mps"])
    rmse = {}
    for model in ("zupt", "ins"):
        est = tmp_path / f"{model}.csv"
        extra = ("--axes", "x,y,z") if model == "zupt" else ("--stance", "still")
        proc = cli("--batch", recordings["carry"], "--model", model, "--filter", "kf",
                   "--out", est, "-q", *extra)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        e = columns(est)
        speed = np.hypot(e["v_kf_x_mps"], e["v_kf_y_mps"])
        ok = np.isfinite(speed)
        rmse[model] = float(np.sqrt(np.mean((speed[ok] - speed_true[ok]) ** 2)))
    print(f"\ncarry speed rmse: zupt {rmse['zupt']:.3f} m/s, ins {rmse['ins']:.3f} m/s")
    assert rmse["ins"] < rmse["zupt"] / 4


def test_no_gyro_is_refused_naming_the_columns(tmp_path):
    path = tmp_path / "nogyro.csv"
    t = np.arange(300) / 100.0
    np.savetxt(path, np.c_[t, np.zeros(300), np.zeros(300), np.full(300, 9.80665)],
               delimiter=",", header="t_s,ax_mps2,ay_mps2,az_mps2", comments="")  # fmt: skip
    proc = cli("--batch", path, "--model", "ins")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and "needs the gyro" in proc.stderr
    assert "gx_radps" in proc.stderr and str(path.name) in proc.stderr


def test_no_rest_to_align_on_is_an_error(tmp_path):
    path = tmp_path / "moving.csv"
    rng = np.random.default_rng(5)
    n = 500
    t = np.arange(n) / 100.0
    a = rng.normal(scale=2.0, size=(n, 3)) + [0, 0, 9.8]
    w = rng.normal(scale=1.0, size=(n, 3))
    np.savetxt(path, np.c_[t, a, w], delimiter=",", comments="",
               header="t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps")  # fmt: skip
    proc = cli("--batch", path, "--model", "ins")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and "no rest of 0.5 s (--align)" in proc.stderr


@pytest.mark.parametrize(
    "args, word",
    [
        (("--model", "ins", "--ins-noise", "bogus=1"), "--ins-noise"),
        (("--model", "ins", "--ins-noise", "na=-1"), "--ins-noise na"),
        (("--model", "velocity", "--zaru-after", "2"), "--zaru-after needs --model ins"),
        (("--model", "velocity", "--stance", "shoe"), "--stance needs --model zupt or --model ins"),
        (("--model", "ins", "--model-error", "phi=0.9"), "--model-error applies"),
        (("--model", "ins", "--axes", "x"), "--axes"),
        (("--model", "ins", "--qa", "1e-3"), "--qa needs --model zupt"),
        (("--model", "zupt", "--smooth", "linear"), "--smooth linear is for --model ins"),
    ],
)
def test_bad_ins_options_are_usage_errors(recordings, args, word):
    proc = cli("--batch", recordings["walk"], *args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and word in proc.stderr, proc.stderr


def test_sensor_frame_models_warn_when_the_board_turns(recordings):
    turned = cli("--batch", recordings["walk"], "--model", "zupt", "--json")
    assert turned.returncode == 0, turned.stderr
    warn = [w for w in json.loads(turned.stdout)["warnings"] if "turned" in w]
    assert len(warn) == 1 and "--model ins" in warn[0]
    flat = cli("--batch", "recordings/bench.csv", "--json", cwd=Path(__file__).resolve().parents[1])
    assert flat.returncode == 0, flat.stderr
    assert not [w for w in json.loads(flat.stdout)["warnings"] if "turned" in w]


def test_gyro_saturation_is_warned_with_its_time(tmp_path):
    """Raw counts at the register's limit (--sensor minimu9v5: ±245 °/s in 16 bits)."""
    n = 600
    t = np.arange(n) / 100.0
    acc = np.tile([0, 0, 16393], (n, 1))  # 1 g on z at ±2 g
    gyr = np.zeros((n, 3), dtype=int)
    gyr[300:340, 2] = 32767  # a turn past the range at t = 3.00 s
    path = tmp_path / "sat.csv"
    np.savetxt(path, np.c_[t, acc, gyr], delimiter=",", comments="", fmt="%.6g",
               header="t_s,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw")  # fmt: skip
    proc = cli("--batch", path, "--model", "ins", "--sensor", "minimu9v5", "--json")
    assert proc.returncode == 0, proc.stderr
    warn = [w for w in json.loads(proc.stdout)["warnings"] if "full range" in w]
    assert len(warn) == 1 and "t = 3.00 s" in warn[0], warn


def test_noise_from_an_allan_summary_sets_the_accelerometer_densities(recordings, tmp_path):
    root = Path(__file__).resolve().parents[1]
    allan = cli("--allan", root / "recordings" / "static.csv", "--json")
    assert allan.returncode == 0, allan.stderr
    path = tmp_path / "allan.json"
    path.write_text(allan.stdout)
    doc = json.loads(allan.stdout)
    n_max = max(doc["axes"][a]["white_noise_density"] for a in "xyz")
    proc = cli("--batch", recordings["walk"], "--model", "ins", "--noise-from", path)
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("ins noise:"))
    assert f"N_a {n_max:.3g} m/s^2" in line, line


def test_a_foot_imu_makers_csv_reads_and_navigates(tmp_path):
    """Another tool's header and units (time s, gyro °/s, accelerometer g, gyro first)."""
    root = Path(__file__).resolve().parents[1]
    rec = columns(root / "recordings" / "walk.csv")
    path = tmp_path / "foot.csv"
    g = 9.80665
    header = ("Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
              "Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)")  # fmt: skip
    data = np.c_[rec["t_s"], np.degrees(np.c_[rec["gx_radps"], rec["gy_radps"], rec["gz_radps"]]),
                 np.c_[rec["ax_mps2"], rec["ay_mps2"], rec["az_mps2"]] / g]  # fmt: skip
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")
    mine = json.loads(cli("--batch", root / "recordings" / "walk.csv", "--model", "ins",
                          "--json", "--filter", "kf").stdout)  # fmt: skip
    proc = cli("--batch", path, "--model", "ins", "--filter", "kf")
    assert proc.returncode == 0, proc.stderr
    assert "columns: t=Time (s) [s]" in proc.stdout
    theirs = json.loads(cli("--batch", path, "--model", "ins", "--json", "--filter", "kf").stdout)
    a, b = mine["model"]["ins"]["kf"], theirs["model"]["ins"]["kf"]
    assert b["loop_closure_m"] == pytest.approx(a["loop_closure_m"], abs=0.01)
    assert b["path_length_m"] == pytest.approx(a["path_length_m"], rel=1e-3)


def test_a_gap_in_time_is_bridged_not_integrated(recordings, tmp_path):
    """A lost link of 5 s in the middle of strides (rows cut out of the walk): the
    navigation bridges it as one interval, so the end position is off by about the
    distance the foot travelled during the cut, not by what integrating the edge
    rates over 5 s gives (that put the end 30-240 m off on a 140 m loop). A warning
    names the gap; a file without gaps has none."""
    lines = recordings["walk"].read_text().splitlines(keepends=True)
    rec = columns(recordings["walk"])
    t = rec["t_s"]
    pxy = np.c_[rec["px_true_m"], rec["py_true_m"], rec["pz_true_m"]]
    full = cli("--batch", recordings["walk"], "--model", "ins", "--json")
    assert full.returncode == 0, full.stderr
    s_full = json.loads(full.stdout)
    assert not [w for w in s_full["warnings"] if "bridges" in w]
    for start_s in (31.07, 31.41, 31.83):  # different phases of a stride
        k0 = int(np.searchsorted(t, start_s))
        k1 = k0 + int(round(5.0 / np.median(np.diff(t))))
        assert np.linalg.norm(rec["vx_true_mps"][k0]) + abs(rec["vy_true_mps"][k0]) > 0  # moving
        cut = tmp_path / f"cut{k0}.csv"
        cut.write_text("".join(lines[: k0 + 1] + lines[k1 + 1 :]))  # + 1: the header
        proc = cli("--batch", cut, "--model", "ins", "--json")
        assert proc.returncode == 0, proc.stderr
        s = json.loads(proc.stdout)
        warn = [w for w in s["warnings"] if "bridges" in w]
        assert len(warn) == 1 and "1 gap(s)" in warn[0], s["warnings"]
        lost = np.linalg.norm(pxy[k1] - pxy[k0])  # where the foot went during the cut
        for f in ("kf", "afkf1", "afkf2"):
            full_end = np.array(s_full["model"]["ins"][f]["end_position_m"])
            end = np.array(s["model"]["ins"][f]["end_position_m"])
            # the cut's displacement is missing, plus the drift of a different stride
            assert np.linalg.norm(end - full_end) < lost + 2.0, (f, start_s, end, full_end)


@pytest.mark.parametrize("which", ["accel-in-g", "gyro-in-dps"])
def test_no_rest_because_of_units_says_which_unit(recordings, tmp_path, which):
    """Accelerometer values in g under _mps2 headers, or deg/s under _radps: every sample
    looks moving and no rest is found; the error names the likely unit and option."""
    rows = list(csv.reader(recordings["walk"].open()))
    head = rows[0]
    cols = ("ax_mps2", "ay_mps2", "az_mps2") if which == "accel-in-g" else (
        "gx_radps", "gy_radps", "gz_radps")  # fmt: skip
    scale = 1 / 9.80665 if which == "accel-in-g" else 180 / np.pi
    idx = [head.index(c) for c in cols]
    bad = tmp_path / "bad.csv"
    with bad.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for r in rows[1:]:
            w.writerow([f"{float(v) * scale:.9g}" if i in idx else v for i, v in enumerate(r)])
    proc = cli("--batch", bad, "--model", "ins")
    assert proc.returncode == 1, proc.stderr
    want = "--units accel=g" if which == "accel-in-g" else "--units gyro=deg/s"
    assert "no rest" in proc.stderr and want in proc.stderr, proc.stderr
