"""``imu-tui --batch`` end to end, as a user runs it (subprocesses on real files)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_tui.io.profiles import STANDARD_GRAVITY as G0

HEADER = (
    "t_s,seq,ax_raw,ay_raw,az_raw,gx_raw,gy_raw,gz_raw,"
    "ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps"
)
TRUTH = "ax_true_mps2,ay_true_mps2,az_true_mps2,vx_true_mps,vy_true_mps,vz_true_mps"
SUMMARY_KEYS = {"file", "samples", "duration_s", "rate_hz", "model", "results", "warnings"}
METRIC_KEYS = {"mse_meas", "rmse_true", "nis_mean", "lambda_mean", "lambda_max"}


def run_batch(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "imu_tui", "--batch", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def run_main(*args: str) -> subprocess.CompletedProcess:
    """The same command in this interpreter (cli.main; the compiled kernels load once)."""
    import contextlib
    import io

    from imu_tui.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["--batch", *args])
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


def make_recording(
    path: Path, n: int = 1000, rate: float = 100.0, seed: int = 0, truth: bool = False
) -> dict[str, np.ndarray]:
    """A recording in the contract's columns: board flat (+g on z), a stroke on x and y,
    a bias, white noise, jittered timestamps. Returns the arrays written."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.full(n, 1.0 / rate) * (1 + 0.2 * rng.uniform(-1, 1, n)))
    t -= t[0]
    a_true = np.zeros((n, 3))
    a_true[:, 0] = 0.8 * np.sin(2 * np.pi * 0.25 * t)
    a_true[:, 1] = -0.5 * np.sin(2 * np.pi * 0.4 * t)
    a_true[:, 2] = G0
    v_true = np.zeros((n, 3))
    v_true[:, 0] = 0.8 / (2 * np.pi * 0.25) * (1 - np.cos(2 * np.pi * 0.25 * t))
    v_true[:, 1] = -0.5 / (2 * np.pi * 0.4) * (1 - np.cos(2 * np.pi * 0.4 * t))
    a = a_true + np.array([0.03, -0.02, 0.05]) + rng.normal(0, 0.05, (n, 3))
    raw = np.rint(a / (0.061e-3 * G0)).astype(int)
    gyro = rng.normal(0, 0.01, (n, 3))
    cols = [t[:, None], np.arange(n)[:, None], raw, np.rint(gyro / 1.5e-4), a, gyro]
    header = HEADER
    if truth:
        cols += [a_true, v_true]
        header += "," + TRUTH
    table = np.hstack(cols)
    fmt = ["%.6f", "%d"] + ["%d"] * 6 + ["%.6f"] * 6 + (["%.9f"] * 6 if truth else [])
    np.savetxt(path, table, fmt=fmt, delimiter=",", header=header, comments="")
    back = np.loadtxt(path, delimiter=",", skiprows=1)  # the values as written (rounded)
    return {"t": back[:, 0], "a": back[:, 8:11], "v_true": v_true}


def read_estimates(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def trapezoid(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    v = np.zeros_like(a)
    for k in range(1, len(t)):
        v[k] = v[k - 1] + 0.5 * (a[k - 1] + a[k]) * (t[k] - t[k - 1])
    return v


# -- what a good run gives ---------------------------------------------------------


def test_out_has_the_contract_columns_and_the_measured_velocity(tmp_path):
    rec = make_recording(tmp_path / "rec.csv", n=800)
    out = tmp_path / "est.csv"
    proc = run_main(str(tmp_path / "rec.csv"), "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    header, data = read_estimates(out)
    expected = ["t_s"]
    for a in ("x", "y"):
        expected.append(f"v_meas_{a}_mps")
        for f in ("kf", "afkf1", "afkf2"):
            expected += [f"v_{f}_{a}_mps", f"lambda_{f}_{a}", f"gain_{f}_{a}", f"nis_{f}_{a}"]
    assert header == expected
    assert data.shape == (800, len(expected))
    np.testing.assert_allclose(data[:, 0], rec["t"], atol=1e-6)
    # gravity is on z (not filtered): x and y are the plain trapezoid integral
    v = trapezoid(rec["t"], rec["a"][:, :2])
    np.testing.assert_allclose(data[:, [1, 14]], v, rtol=1e-7, atol=1e-8)
    assert not list(tmp_path.glob(".*.tmp"))


def test_gravity_comes_off_the_vertical_axis_when_it_is_filtered(tmp_path):
    rec = make_recording(tmp_path / "rec.csv", n=500)
    out = tmp_path / "est.csv"
    proc = run_main(str(tmp_path / "rec.csv"), "--axes", "z", "--filter", "kf", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    header, data = read_estimates(out)
    assert header[1] == "v_meas_z_mps"
    v = trapezoid(rec["t"], rec["a"][:, 2:3] - G0)
    np.testing.assert_allclose(data[:, 1:2], v, rtol=1e-7, atol=1e-8)
    assert "removed from z" in proc.stdout


def test_kf_estimate_equals_filterpy_on_the_same_measured_velocity(tmp_path):
    from filterpy.kalman import KalmanFilter

    make_recording(tmp_path / "rec.csv", n=600, seed=3)
    out = tmp_path / "est.csv"
    args = ["--filter", "kf,ffkf", "--fading", "1.21", "--q", "0.5", "--r", "2e-4", "--p0", "3"]
    proc = run_main(str(tmp_path / "rec.csv"), *args, "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    header, data = read_estimates(out)
    col = {name: i for i, name in enumerate(header)}
    t = data[:, 0]
    dt = np.diff(t)
    dt = np.concatenate([dt[:1], dt])  # the first prediction spans the first interval
    for label, alpha in (("kf", 1.0), ("ffkf", 1.1)):
        for a in ("x", "y"):
            kf = KalmanFilter(dim_x=1, dim_z=1)
            kf.x = np.zeros((1, 1))
            kf.P *= 3.0
            kf.F[:] = 1.0
            kf.H[:] = 1.0
            kf.R *= 2e-4
            kf.alpha = alpha
            xs = []
            for k, y in enumerate(data[:, col[f"v_meas_{a}_mps"]]):
                kf.Q = np.array([[0.5 * dt[k] ** 2]])
                kf.predict()
                kf.update(y)
                xs.append(kf.x[0, 0])
            # the CSV carries 10 significant digits (and t_s 12)
            np.testing.assert_allclose(data[:, col[f"v_{label}_{a}_mps"]], xs, rtol=1e-8, atol=1e-9)


def test_json_summary_has_exactly_the_contract_keys(tmp_path):
    make_recording(tmp_path / "rec.csv", n=400, truth=True)
    proc = run_main(str(tmp_path / "rec.csv"), "--json", "--model-error", "phi=0.9")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert set(s) == SUMMARY_KEYS
    assert s["samples"] == 400
    assert s["rate_hz"] == pytest.approx(100.0, rel=0.02)
    assert s["duration_s"] == pytest.approx(4.0, rel=0.02)
    assert s["model"] == {"name": "velocity", "q": 1.0, "r": 1e-4, "model_error": {"phi": 0.9}}
    assert set(s["results"]) == {"x", "y"}
    for axis in ("x", "y"):
        assert set(s["results"][axis]) == {"kf", "afkf1", "afkf2"}
        for r in s["results"][axis].values():
            assert set(r) == METRIC_KEYS
            assert r["rmse_true"] is not None and r["rmse_true"] > 0
            assert r["lambda_max"] >= r["lambda_mean"] >= 1.0
    assert s["results"]["x"]["kf"]["lambda_max"] == 1.0
    assert isinstance(s["warnings"], list)


def test_rmse_true_is_the_error_against_the_truth_columns(tmp_path):
    rec = make_recording(tmp_path / "rec.csv", n=500, truth=True, seed=5)
    out = tmp_path / "est.csv"
    proc = run_main(str(tmp_path / "rec.csv"), "--json", "--filter", "kf", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    header, data = read_estimates(out)
    for i, a in enumerate(("x", "y")):
        x = data[:, header.index(f"v_kf_{a}_mps")]
        vm = data[:, header.index(f"v_meas_{a}_mps")]
        r = s["results"][a]["kf"]
        assert r["rmse_true"] == pytest.approx(np.sqrt(np.mean((x - rec["v_true"][:, i]) ** 2)))
        assert r["mse_meas"] == pytest.approx(np.mean((x - vm) ** 2), rel=1e-6, abs=1e-12)


def test_table_is_plain_text_when_stdout_is_a_pipe(tmp_path):
    make_recording(tmp_path / "rec.csv", n=300)
    proc = run_batch(str(tmp_path / "rec.csv"))
    assert proc.returncode == 0, proc.stderr
    assert "\x1b[" not in proc.stdout
    lines = proc.stdout.splitlines()
    assert any(line.startswith("axis") and "mse_meas" in line for line in lines)
    rows = [line.split() for line in lines if line[:2] in ("x ", "y ")]
    assert [(r[0], r[1]) for r in rows] == [
        (a, f) for a in ("x", "y") for f in ("kf", "afkf1", "afkf2")
    ]
    assert proc.stderr == ""  # no progress bar when stderr is not a terminal


def test_time_from_rate_when_the_file_has_no_time_column(tmp_path):
    rng = np.random.default_rng(4)
    a = rng.normal(0, 0.1, (300, 3)) + [0, 0, G0]
    path = tmp_path / "other.csv"
    np.savetxt(path, a, fmt="%.6f", delimiter=",", header="ax_mps2,ay_mps2,az_mps2", comments="")
    proc = run_main(str(path), "--rate", "50", "--json", "--filter", "kf")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["rate_hz"] == pytest.approx(50.0)
    assert s["duration_s"] == pytest.approx(6.0)


def test_plot_draws_velocity_and_lambda_per_axis(tmp_path):
    make_recording(tmp_path / "rec.csv", n=400)
    proc = run_main(str(tmp_path / "rec.csv"), "--plot", "--filter", "kf,afkf1")
    assert proc.returncode == 0, proc.stderr
    for title in ("velocity x", "velocity y", "fading factor λ x", "fading factor λ y"):
        assert title in proc.stdout
    assert "afkf1" in proc.stdout
    assert "\x1b[" not in proc.stdout  # plain characters when stdout is not a terminal


def test_batch_does_not_load_textual(tmp_path):
    make_recording(tmp_path / "rec.csv", n=200)
    code = (
        "import sys; from imu_tui.cli import main; "
        f"rc = main(['--batch', {str(tmp_path / 'rec.csv')!r}, '--plot', '-q']); "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('textual', 'textual_plotext')]; "
        "assert rc == 0 and not bad, (rc, bad)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


# -- bad input: exit 1, one line naming file and line, no traceback, no --out ---------


def _write(path: Path, text: str | bytes) -> None:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)


GOOD = [f"{0.01 * k:.2f},0.1,0.2,9.8" for k in range(5)]
HDR = "t_s,ax_mps2,ay_mps2,az_mps2"

BAD_FILES = {
    # name: (content, line number the message must name, or None)
    "empty": ("", None),
    "header_only": (HDR + "\n", None),
    "no_accel": ("t_s,temp_c\n0.0,21\n0.01,21\n", None),
    "text_cell": ("\n".join([HDR, *GOOD[:3], "0.03,abc,0.2,9.8", *GOOD[4:]]) + "\n", 5),
    "time_backwards": ("\n".join([HDR, *GOOD[:3], "0.01,0.1,0.2,9.8"]) + "\n", 5),
    # (a nan data cell is a missing value: tests/test_missing_values.py)
    "nan_time": ("\n".join([HDR, *GOOD[:2], "nan,0.1,0.2,9.8", *GOOD[3:]]) + "\n", 4),
    "inf_cell": ("\n".join([HDR, *GOOD[:4], "0.04,0.1,inf,9.8"]) + "\n", 6),
    "ragged": ("\n".join([HDR, GOOD[0], "0.01,0.1,0.2", *GOOD[2:]]) + "\n", 3),
    "binary": (bytes(range(256)) * 8, None),
}


def assert_clean_failure(proc, name: str, line: int | None, out: Path, code: int = 1) -> None:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1, proc.stderr
    assert name in err[0]
    if line is not None:
        assert f"{name}:{line}:" in err[0], err[0]
    assert not out.exists()
    assert not list(out.parent.glob(".*.tmp"))


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_fails_cleanly(tmp_path, case):
    content, line = BAD_FILES[case]
    path = tmp_path / f"{case}.csv"
    _write(path, content)
    out = tmp_path / "est.csv"
    proc = run_batch(str(path), "--out", str(out))
    assert_clean_failure(proc, path.name, line, out)


def test_missing_file_fails_cleanly(tmp_path):
    out = tmp_path / "est.csv"
    proc = run_batch(str(tmp_path / "nope.csv"), "--out", str(out))
    assert_clean_failure(proc, "nope.csv", None, out)


def test_bad_row_after_the_first_chunks_leaves_no_partial_out(tmp_path):
    # several reader chunks are already filtered and written when the bad row arrives
    n = 150_000
    t = np.arange(n) * 0.01
    lines = [HDR] + [f"{x:.2f},0.1,0.2,9.8" for x in t]
    lines[140_001] = "1400.00,0.1,oops,9.8"
    path = tmp_path / "long.csv"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "est.csv"
    out.write_text("an earlier result\n")
    proc = run_batch(str(path), "--out", str(out))
    assert proc.returncode == 1, proc.stderr
    assert "long.csv:140002:" in proc.stderr
    assert out.read_text() == "an earlier result\n"  # the earlier file is untouched
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "option,value",
    [
        ("--filter", "kf,bogus"),
        ("--model-error", "phi=0.9,q"),
        ("--model-error", "colour=red"),
        ("--model-error", "phi=1e308"),  # every estimate would be inf
        ("--axes", "x,w"),
        ("--c0", "sometimes"),
        ("--q", "-1"),
    ],
)
def test_bad_option_is_a_usage_error_naming_it(tmp_path, option, value):
    make_recording(tmp_path / "rec.csv", n=50)
    out = tmp_path / "est.csv"
    proc = run_batch(str(tmp_path / "rec.csv"), option, value, "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert option in last, last
    assert not out.exists()


def test_missing_axis_column_names_the_file(tmp_path):
    path = tmp_path / "xy.csv"
    path.write_text("t_s,ax_mps2,ay_mps2\n" + "\n".join(f"{k * 0.01:.2f},0,0" for k in range(20)))
    out = tmp_path / "est.csv"
    proc = run_batch(str(path), "--axes", "x,z", "--out", str(out))
    assert_clean_failure(proc, "xy.csv", None, out)
    assert "z" in proc.stderr


def test_calibration_in_other_units_is_refused(tmp_path):
    make_recording(tmp_path / "rec.csv", n=50)
    cal = tmp_path / "cal.json"
    cal.write_text(
        json.dumps(
            {
                "format_version": 1,
                "kind": "bias-only",
                "units": "g",
                "gravity_mps2": G0,
                "bias": [0.0, 0.0, 0.0],
                "matrix": np.eye(3).tolist(),
                "residual_rms_mps2": 0.0,
                "orientations": 1,
                "created": "2026-12-14T00:00:00Z",
                "source_files": [],
            }
        )
    )
    out = tmp_path / "est.csv"
    proc = run_batch(str(tmp_path / "rec.csv"), "--calibration", str(cal), "--out", str(out))
    assert_clean_failure(proc, "cal.json", None, out)


def _run_with_stderr_on_a_pty(*args: str) -> tuple[int, str, str]:
    import os
    import threading

    master, slave = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "imu_tui", "--batch", *args],
        stdout=subprocess.PIPE,
        stderr=slave,
        text=True,
    )
    os.close(slave)
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO once the child's end is closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    stdout, _ = proc.communicate(timeout=120)
    reader.join(timeout=10)
    os.close(master)
    return proc.returncode, stdout, b"".join(chunks).decode(errors="replace")


def test_progress_bar_on_a_terminal_stderr_only_and_not_with_quiet(tmp_path):
    make_recording(tmp_path / "rec.csv", n=3000)
    rc, stdout, tty = _run_with_stderr_on_a_pty(str(tmp_path / "rec.csv"))
    assert rc == 0
    assert "rec.csv" in tty and "rows" in tty  # the bar, drawn on the terminal
    assert "\x1b[" not in stdout and "mse_meas" in stdout  # the table still plain in a pipe
    rc, stdout, tty = _run_with_stderr_on_a_pty(str(tmp_path / "rec.csv"), "-q")
    assert rc == 0 and tty == "" and "mse_meas" in stdout


def test_g_raw_and_gzip_variants_give_the_same_numbers(tmp_path):
    import gzip

    rng = np.random.default_rng(6)
    n = 400
    t = np.arange(n) * 0.01
    raw = np.rint((rng.normal(0, 0.2, (n, 3)) + [0, 0, G0]) / (0.061e-3 * G0)).astype(int)
    a = raw * (0.061e-3 * G0)  # what the minimu9v5 profile (±2 g) makes of the counts
    files = {
        "mps2.csv": ("t_s,ax_mps2,ay_mps2,az_mps2", np.column_stack([t, a]), "%.12g"),
        "g.csv": ("time,ax_g,ay_g,az_g", np.column_stack([t, a / G0]), "%.15g"),
        "raw.csv": ("t,ax_raw,ay_raw,az_raw", np.column_stack([t, raw]), "%.12g"),
    }
    results = {}
    for name, (header, table, fmt) in files.items():
        np.savetxt(tmp_path / name, table, fmt=fmt, delimiter=",", header=header, comments="")
    with open(tmp_path / "mps2.csv", "rb") as src, gzip.open(tmp_path / "gz.csv.gz", "wb") as dst:
        dst.write(src.read())
    for name in ("mps2.csv", "g.csv", "raw.csv", "gz.csv.gz"):
        extra = ["--sensor", "minimu9v5"] if name == "raw.csv" else []
        proc = run_main(str(tmp_path / name), "--json", "--filter", "kf,afkf1", *extra)
        assert proc.returncode == 0, (name, proc.stderr)
        results[name] = json.loads(proc.stdout)["results"]
    for name in ("g.csv", "raw.csv", "gz.csv.gz"):
        for axis in ("x", "y"):
            for f in ("kf", "afkf1"):
                for key in ("mse_meas", "nis_mean", "lambda_mean"):
                    assert results[name][axis][f][key] == pytest.approx(
                        results["mps2.csv"][axis][f][key], rel=1e-6
                    ), (name, axis, f, key)


def test_warnings_reach_the_summary(tmp_path):
    # no axis reads ±g (gravity already removed by another tool), and the last line
    # was cut mid-write: both are warnings, and the run still succeeds
    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [f"{k * 0.01:.2f},0.1,-0.1,0.0" for k in range(300)]
    (tmp_path / "lin.csv").write_text("\n".join(lines) + "\n3.00,0.1")
    proc = run_main(str(tmp_path / "lin.csv"), "--json", "--filter", "kf")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["samples"] == 300
    assert any("gravity not removed" in w for w in s["warnings"]), s["warnings"]
    assert len(s["warnings"]) == 2, s["warnings"]
    proc = run_main(str(tmp_path / "lin.csv"), "--filter", "kf")
    assert proc.returncode == 0 and "warning: " in proc.stdout


def test_joint_model_writes_one_lambda_and_nis_per_filter(tmp_path):
    make_recording(tmp_path / "rec.csv", n=300)
    out = tmp_path / "est.csv"
    proc = run_main(
        str(tmp_path / "rec.csv"), "--model", "joint", "--filter", "kf,afkf2", "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    header, data = read_estimates(out)
    expected = ["t_s"]
    for a in ("x", "y"):
        expected.append(f"v_meas_{a}_mps")
        for f in ("kf", "afkf2"):
            expected += [f"v_{f}_{a}_mps", f"gain_{f}_{a}"]
    expected += ["lambda_kf", "nis_kf", "lambda_afkf2", "nis_afkf2"]
    assert header == expected
    assert data.shape == (300, len(expected))
    assert np.all(data[:, header.index("lambda_kf")] == 1.0)
    assert np.all(data[:, header.index("lambda_afkf2")] >= 1.0)


def test_out_in_a_missing_folder_names_the_users_file(tmp_path):
    """The error names the --out file the user gave, never the hidden temporary name."""
    rec = tmp_path / "rec.csv"
    make_recording(rec, n=200)
    out = tmp_path / "missing" / "est.csv"
    proc = run_main(str(rec), "--out", str(out), "-q")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and str(out) in proc.stderr
    assert "partial" not in proc.stderr


@pytest.mark.parametrize("model", ["zupt", "ins"])
def test_shoe_options_without_the_shoe_detector_are_usage_errors(model):
    """--shoe-gamma with --stance still would change nothing: exit 2 naming it."""
    from pathlib import Path

    rec = Path(__file__).resolve().parents[1] / "recordings" / "walk.csv"
    proc = run_batch(str(rec), "--model", model, "--stance", "still", "--shoe-gamma", "1e4")
    assert proc.returncode == 2, proc.stderr
    assert "--shoe-gamma applies to the SHOE detector (--stance shoe)" in proc.stderr
