"""Missing values in a table: a recording of cut device lines, interleaved records.

``--record`` writes ``nan`` where a device line lacked an axis (a cut Serial
Plotter line; a gyro-only L3G board has no accelerometer at all). The table
reader reads an empty or ``nan`` data cell as a missing value (NaN) and skips a
row with no value in the used columns (the airbrakes CX5 logs interleave RAW rows
with ESTIMATED rows whose accelerometer cells are empty): every mode reads such
files. A last line without its newline is used with a warning.
"""

from __future__ import annotations

import gzip
import json
import subprocess
import time
from pathlib import Path

import allantools
import numpy as np
import pytest
from test_first_line import TcpBoard  # (tests/ is on sys.path)
from test_simulation import _cli
from test_zupt_data import THRESHOLDS

from imu_tui.io.fastparse import Layout, parse_loop, parse_plain
from imu_tui.io.recording import RecordingWriter
from imu_tui.io.table import open_table

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
AIRBRAKES = DATA / "airbrakes-cx5-six-orientation"
needs_airbrakes = pytest.mark.skipif(not AIRBRAKES.exists(), reason=f"{AIRBRAKES} absent")
CUT_EVERY = 50  # one Serial Plotter line in 50 cut to its first two pairs
RATE_HZ = 100.0  # the --rate the modes read the recording at (its stamps are the host's)


def imu_tui(*args: str) -> subprocess.CompletedProcess:
    return _cli(*args, cwd=None)


def no_nan(text: str):
    """JSON that must hold no NaN or Infinity."""

    def refuse(name: str):
        raise AssertionError(f"{name} in the JSON")

    return json.loads(text, parse_constant=refuse)


# -- a Serial Plotter board over TCP, one line in 50 cut ----------------------------------
def plotter_lines(n: int, seed: int = 3) -> list[bytes]:
    """n seeded Serial Plotter lines (white noise about a board lying flat); every
    ``CUT_EVERY``-th (from the 26th) cut to ``ax:…,ay:…``."""
    rng = np.random.default_rng(seed)
    a = np.array([0.1, -0.2, 9.81]) + 0.02 * rng.standard_normal((n, 3))
    g = np.array([0.01, 0.02, 0.03]) + 0.002 * rng.standard_normal((n, 3))
    out = []
    for i in range(n):
        if i % CUT_EVERY == CUT_EVERY // 2:
            out.append(f"ax:{a[i, 0]:.4f},ay:{a[i, 1]:.4f}\r\n".encode())
        else:
            out.append(
                (
                    f"ax:{a[i, 0]:.4f},ay:{a[i, 1]:.4f},az:{a[i, 2]:.4f},"
                    f"gx:{g[i, 0]:.4f},gy:{g[i, 1]:.4f},gz:{g[i, 2]:.4f}\r\n"
                ).encode()
            )
    return out


class PlotterBoard(TcpBoard):
    """One TCP client served ``lines`` at about 500 lines/s (then it waits)."""

    def __init__(self, lines: list[bytes]):
        self.lines = lines
        super().__init__()

    def _serve(self) -> None:
        self.server.settimeout(30.0)
        try:
            client, _ = self.server.accept()
        except OSError:
            return
        with client:
            for k in range(0, len(self.lines), 5):
                if self.stop.is_set():
                    return
                try:
                    client.sendall(b"".join(self.lines[k : k + 5]))
                except OSError:
                    return
                time.sleep(0.01)
            self.stop.wait(30.0)


@pytest.fixture(scope="module")
def plotter_recording(tmp_path_factory):
    """(recording path, the served lines it holds, number of cut rows): ``--record``
    of the cut Serial Plotter stream over a real socket."""
    tmp = tmp_path_factory.mktemp("plotter")
    lines = plotter_lines(4000)
    board = PlotterBoard(lines)
    path = tmp / "rsp.csv"
    try:
        proc = imu_tui("--record", str(path), "--port", board.url, "--duration", "3")
    finally:
        board.close()
    assert proc.returncode == 0, proc.stderr
    data = np.genfromtxt(path, delimiter=",", names=True)
    n = len(data)
    assert n > 1100  # 3 s at about 500 lines/s (≥ 11 s at RATE_HZ for --allan)
    np.testing.assert_array_equal(data["seq"], np.arange(n))  # no line lost
    cut = int(np.count_nonzero(np.isnan(data["az_mps2"])))
    assert cut == len([i for i in range(n) if i % CUT_EVERY == CUT_EVERY // 2]) > 10
    with open(path) as fh:
        assert sum(",nan," in row for row in fh) == cut  # the file holds nan cells
    return path, lines[:n], cut


def test_every_batch_model_reads_a_recording_with_cut_lines(plotter_recording):
    path, _, cut = plotter_recording
    for model in ("velocity", "joint", "zupt", "ins"):
        proc = imu_tui("--batch", str(path), "--model", model, "--axes", "x,y,z", "--json")
        assert proc.returncode == 0, (model, proc.stderr)
        doc = no_nan(proc.stdout)
        assert doc["samples"] == len(np.genfromtxt(path, delimiter=",", skip_header=1))
        if model == "ins":
            want = f"{cut} samples without all of f and ω: left out of the navigation"
        else:
            want = f"{cut} samples missing an axis: the filters only predicted there"
        assert any(w.startswith(want) for w in doc["warnings"]), (model, doc["warnings"])


@pytest.mark.parametrize("model", ["velocity", "zupt"])
def test_the_recording_estimates_as_the_raw_log_of_the_same_lines(
    plotter_recording, tmp_path, model
):
    # the same lines as a raw serial log: predict-only steps where an axis is missing;
    # the recording must give the same estimates (both at RATE_HZ: same times)
    path, lines, _ = plotter_recording
    log = tmp_path / "sp.log"
    log.write_bytes(b"".join(lines))
    outs = []
    for src in (path, log):
        out = tmp_path / f"{src.stem}.{model}.csv"
        opts = ["--rate", str(RATE_HZ), "--axes", "x,y,z", "--model", model, "--out", str(out)]
        proc = imu_tui("--batch", str(src), *opts)
        assert proc.returncode == 0, proc.stderr
        outs.append(np.genfromtxt(out, delimiter=",", names=True))
    rec, raw = outs
    assert len(rec) == len(raw) == len(lines)
    assert rec.dtype.names == raw.dtype.names
    for name in rec.dtype.names:
        np.testing.assert_array_equal(rec[name], raw[name], err_msg=name)
    assert np.isfinite(rec["v_kf_z_mps"]).all()  # predicted through the cut rows


def test_allan_leaves_out_the_rows_missing_an_axis(plotter_recording, tmp_path):
    path, _, cut = plotter_recording
    proc = imu_tui("--allan", str(path), "--rate", str(RATE_HZ), "--json")
    assert proc.returncode == 0, proc.stderr
    assert f"{cut} rows missing an axis left out (first at line 27)" in proc.stderr
    doc = no_nan(proc.stdout)
    data = np.genfromtxt(path, delimiter=",", names=True)
    a = np.column_stack([data[f"a{x}_mps2"] for x in "xyz"])
    g = np.column_stack([data[f"g{x}_radps"] for x in "xyz"])
    keep = ~(np.isnan(a).any(axis=1) | np.isnan(g).any(axis=1))
    assert doc["samples"] == int(keep.sum()) == len(data) - cut
    for key, y in (("axes", a[keep]), ("gyro_axes", g[keep])):
        for i, x in enumerate("xyz"):
            ax = doc[key][x]
            taus, dev, _, _ = allantools.oadev(
                y[:, i], rate=RATE_HZ, data_type="freq", taus=np.array(ax["tau_s"])
            )
            np.testing.assert_allclose(ax["tau_s"], taus)
            np.testing.assert_allclose(ax["adev"], dev, rtol=1e-9)


def test_calibrate_fits_the_complete_rows_of_the_recording(plotter_recording, tmp_path):
    path, _, cut = plotter_recording
    out = tmp_path / "cal.json"
    proc = imu_tui("--calibrate", str(path), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert f"{cut} rows missing an axis left out (first at line 27)" in proc.stderr
    cal = json.loads(out.read_text())
    data = np.genfromtxt(path, delimiter=",", names=True)
    a = np.column_stack([data[f"a{x}_mps2"] for x in "xyz"])
    g = np.column_stack([data[f"g{x}_radps"] for x in "xyz"])
    keep = ~(np.isnan(a).any(axis=1) | np.isnan(g).any(axis=1))
    # one pose, bias-only: the bias is the still pose's mean less g on the up axis
    mean = a[keep].mean(axis=0) - [0.0, 0.0, cal["gravity_mps2"]]
    np.testing.assert_allclose(cal["bias"], mean, atol=2e-3)
    np.testing.assert_allclose(cal["gyro"]["bias"], g[keep].mean(axis=0), atol=2e-4)
    assert np.isfinite(cal["bias"]).all() and np.isfinite(cal["gyro"]["bias"]).all()


def test_replay_releases_every_row_of_the_recording(plotter_recording):
    from test_tui_app import _args  # (tests/ is on sys.path)
    from test_tui_replay import FakeClock, _drain

    from imu_tui.tui.engine import Engine
    from imu_tui.tui.sources import ReplaySource

    path, _, cut = plotter_recording
    clock = FakeClock()
    src = ReplaySource(str(path), clock=clock)
    src.start()
    clock.t += 1e4  # far past the end
    batches = []
    while len(b := src.read_batch(timeout=0.0)):
        batches.append(b)
    assert src.stats.state != "error", src.stats.last_error
    az = np.concatenate([b.accel_mps2[:, 2] for b in batches])
    assert len(az) == len(np.genfromtxt(path, delimiter=",", skip_header=1))
    assert int(np.count_nonzero(np.isnan(az))) == cut
    engine = Engine(_args("--replay", str(path), "--axes", "x,y,z"))
    v = []
    for b in batches:
        est, _ = engine.process(b)
        v.append(est.series["v_kf_z_mps"])
    assert np.isfinite(np.concatenate(v)).all()  # the cut rows only predicted
    assert len(_drain(src)) == 0


# -- a gyro-only board (L3G) -------------------------------------------------------------
def test_a_recorded_l3g_stream_has_no_accelerometer_for_batch(tmp_path):
    from imu_tui.commands.emulate import simulated_emulator
    from imu_tui.io.emulator import BackgroundEmulator

    emu = BackgroundEmulator(simulated_emulator("l3g", 200.0, "static", seed=2))
    url = emu.start()
    path = tmp_path / "l3g.csv"
    try:
        proc = imu_tui("--record", str(path), "--port", url, "--duration", "1")
    finally:
        emu.stop()
    assert proc.returncode == 0, proc.stderr
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert len(data) > 50 and np.isnan(data["ax_mps2"]).all()
    assert np.isfinite(data["gx_radps"]).all()
    for model in ("velocity", "zupt", "ins"):
        proc = imu_tui("--batch", str(path), "--model", model)
        assert proc.returncode == 1
        assert proc.stderr.strip().splitlines() == [
            f"imu-tui: {path}: no accelerometer data: every acceleration cell is empty or "
            "nan (a gyro-only recording? --allan characterises its gyro)"
        ]


def test_allan_characterises_the_gyro_of_a_gyro_only_recording(tmp_path):
    # written by the recorder's own writer as --record writes an L3G board: NaN
    # accelerometer cells; the gyro white noise of a known density
    rng = np.random.default_rng(11)
    n, rate, sigma = 6000, 200.0, np.array([0.003, 0.005, 0.004])
    t = np.arange(n) / rate
    g = np.array([0.01, -0.02, 0.005]) + sigma * rng.standard_normal((n, 3))
    nan3 = np.full((n, 3), np.nan)
    path = tmp_path / "l3g.csv"
    with RecordingWriter(path, {"sensor": "minimu9v2", "line_format": "l3g"}) as w:
        w.write(t, np.arange(n), nan3, np.round(g / 1e-4), nan3, g)
    out = tmp_path / "allan.json"
    proc = imu_tui("--allan", str(path), "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    doc = no_nan(proc.stdout)
    assert doc == no_nan(out.read_text())
    assert doc["axes"] == {} and doc["accelerometer"].startswith("absent")
    assert doc["samples"] == n and doc["rate_hz"] == pytest.approx(rate)
    gw = np.genfromtxt(path, delimiter=",", names=True)
    for i, x in enumerate("xyz"):
        ax = doc["gyro_axes"][x]
        _, dev, _, _ = allantools.oadev(
            gw[f"g{x}_radps"], rate=rate, data_type="freq", taus=np.array(ax["tau_s"])
        )
        np.testing.assert_allclose(ax["adev"], dev, rtol=1e-9)
        # white noise: N = sigma / sqrt(rate) (within the fit's few-% error)
        assert ax["white_noise_density"] == pytest.approx(sigma[i] / np.sqrt(rate), rel=0.08)
    text = imu_tui("--allan", str(path))
    assert text.returncode == 0 and "accelerometer absent" in text.stdout
    assert "gyro: angle random walk" in text.stdout
    plot = imu_tui("--allan", str(path), "--plot")
    assert plot.returncode == 0 and "Allan deviation (rad/s)" in plot.stdout
    kalibr = imu_tui("--allan", str(path), "--kalibr", str(tmp_path / "imu.yaml"))
    assert kalibr.returncode == 1 and "needs the accelerometer's noise" in kalibr.stderr
    assert not (tmp_path / "imu.yaml").exists()


# -- the table reader --------------------------------------------------------------------
def test_empty_and_nan_data_cells_read_as_missing_values(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text(
        "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps\n"
        "0.00,1,2,3,0.1,0.2,0.3\n"
        "0.01,1,,3,0.1,nan,0.3\n"
        "0.02,,,,,,\n"
        "0.03,NaN,nan,-nan,,,\n"
        "0.04,4,5,6,,,\n"
    )
    r = open_table(path)
    d = r.read_all()
    np.testing.assert_array_equal(d.lines, [2, 3, 6])  # lines 4, 5: no value at all
    np.testing.assert_array_equal(d.accel_mps2, [[1, 2, 3], [1, np.nan, 3], [4, 5, 6]])
    np.testing.assert_array_equal(d.gyro_radps, [[0.1, 0.2, 0.3], [0.1, np.nan, 0.3], [np.nan] * 3])
    assert r.warnings == [
        f"{path}: 2 rows with no value in the used columns skipped "
        "(first at line 4; interleaved records?)"
    ]
    list(r)  # a second pass says it no more than once
    assert len(r.warnings) == 1


@pytest.mark.parametrize(
    ("row", "what"),
    [
        (",1,2", "3: empty cell in column t_s"),
        ("nan,1,2", "3: t_s is nan: NaN and inf are not accepted"),
        ("0.01,inf,2", "3: ax_mps2 is inf: NaN and inf are not accepted"),
    ],
)
def test_time_stays_required_and_inf_an_error(tmp_path, row, what):
    from imu_tui.errors import DataError

    path = tmp_path / "a.csv"
    path.write_text(f"t_s,ax_mps2,ay_mps2\n0,1,2\n{row}\n0.02,1,2\n")
    with pytest.raises(DataError) as info:
        open_table(path).read_all()
    assert str(info.value) == f"{path}:{what}"


def test_a_table_whose_rows_all_lack_a_value_is_refused(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n0,,,\n0.01,nan,,\n")
    proc = imu_tui("--batch", str(path))
    assert proc.returncode == 1
    assert proc.stderr.strip() == (
        f"imu-tui: {path}:2: no sample: none of the 2 rows has a value in the used "
        "columns (ax_mps2, ay_mps2, az_mps2)"
    )


def test_missing_cells_fall_back_from_the_compiled_parser_to_the_same_values(tmp_path):
    rng = np.random.default_rng(4)
    v = rng.standard_normal((3000, 3))
    rows = [f"{0.01 * k:.2f},{a:.6f},{b:.6f},{c:.6f}" for k, (a, b, c) in enumerate(v)]
    plain = "\n".join(rows) + "\n"
    layout = Layout(",", 4, (0, 1, 2, 3))
    got = parse_plain(plain.encode(), layout, len(rows), loop=parse_loop)
    assert got is not None  # the common case stays on the compiled path
    for hole in ("", "nan"):
        holed = list(rows)
        for k in range(7, len(rows), 97):
            cells = holed[k].split(",")
            cells[1 + k % 3] = hole
            holed[k] = ",".join(cells)
        text = "\n".join(holed) + "\n"
        assert parse_plain(text.encode(), layout, len(rows), loop=parse_loop) is None
        path = tmp_path / f"h{len(hole)}.csv"
        path.write_text("t_s,ax_mps2,ay_mps2,az_mps2\n" + text)
        d = open_table(path, chunk_rows=500).read_all()
        want = v.copy()
        for k in range(7, len(rows), 97):
            want[k, k % 3] = np.nan
        np.testing.assert_array_equal(d.accel_mps2, np.round(want, 6))


def test_a_last_line_without_newline_is_used_with_one_warning(tmp_path):
    body = "t_s,ax_mps2,ay_mps2,az_mps2\n0,0.1,0.2,9.8\n0.01,0.1,0.2,9.8\n0.02,0.1,0.2,10.2"
    cut = tmp_path / "cut.csv"
    cut.write_text(body)
    r = open_table(cut)
    d = r.read_all()
    assert d.accel_mps2[-1, 2] == 10.2  # used as it is (it may be cut in its cell)
    list(r)
    assert r.warnings == [f"{cut}:4: the last line has no newline (cut short?): used as it is"]
    whole = tmp_path / "whole.csv"
    whole.write_text(body + "\n")
    r = open_table(whole)
    r.read_all()
    assert r.warnings == []
    proc = imu_tui("--batch", str(cut))
    assert proc.returncode == 0
    assert f"{cut}:4: the last line has no newline (cut short?): used as it is" in proc.stdout


# -- the airbrakes CX5 logs: RAW rows interleaved with ESTIMATED rows ---------------------
def prefiltered(src: Path, dst: Path) -> Path:
    """The README's old workaround, ``awk -F, 'NR==1||$5!=""'``: the RAW rows only."""
    with gzip.open(src, "rt", newline="") as fh:
        rows = [r for k, r in enumerate(fh) if k == 0 or r.split(",")[4] != ""]
    dst.write_text("".join(rows))
    return dst


ZUPT = ["--axes", "x,y,z", "--model", "zupt", *THRESHOLDS, "--units", "gyro=rad/s"]
#: the README's final vertical velocities with zupt (kf, the file's up axis), m/s
README_ZUPT = {"xminus": 0.0004, "zplus": 0.0016, "zminus": -0.0005, "yplus": 0.272}


@needs_airbrakes
@pytest.mark.parametrize("name", sorted(README_ZUPT))
def test_airbrakes_zupt_gives_the_readme_figures_without_prefiltering(tmp_path, name):
    src = AIRBRAKES / f"{name}.csv.gz"
    outs = []
    for f in (src, prefiltered(src, tmp_path / f"{name}.csv")):
        out = tmp_path / f"{f.name}.est.csv"
        proc = imu_tui("--batch", str(f), *ZUPT, "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]  # the same estimates as the RAW rows alone, byte for byte
    proc = imu_tui("--batch", str(src), *ZUPT, "--json")
    skipped = sum(1 for r in gzip.open(src, "rt") if r.split(",")[4] == "")
    assert f"{skipped} rows with no value in the used columns skipped" in " ".join(
        no_nan(proc.stdout)["warnings"]
    )
    est = np.genfromtxt(tmp_path / f"{src.name}.est.csv", delimiter=",", names=True)
    zupt = README_ZUPT[name]
    up = name[0]  # the vertical axis: x for xminus
    assert round(float(est[f"v_kf_{up}_mps"][-1]), 4 if abs(zupt) < 0.01 else 3) == zupt


@needs_airbrakes
def test_airbrakes_calibrate_without_prefiltering_gives_the_same_calibration(tmp_path):
    names = ("xminus", "xplus", "yminus", "yplus", "zminus", "zplus")
    raw = [str(AIRBRAKES / f"{n}.csv.gz") for n in names]
    pre = [str(prefiltered(AIRBRAKES / f"{n}.csv.gz", tmp_path / f"{n}.csv")) for n in names]
    docs = []
    for files, out in ((raw, tmp_path / "raw.json"), (pre, tmp_path / "pre.json")):
        proc = imu_tui("--calibrate", *files, "--min-still", "0.5", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        docs.append(json.loads(out.read_text()))
    for doc in docs:  # the captures' names and the time of the fit differ, nothing else
        assert [Path(f).name.split(".")[0] for f in doc.pop("source_files")] == list(names)
        doc.pop("created")
    assert docs[0] == docs[1]
    assert docs[0]["kind"] in ("six-position", "full")


@pytest.mark.parametrize("model", ["velocity", "ins"])
def test_an_axis_lost_for_longer_than_a_chunk_mid_file_only_predicts(tmp_path, model):
    """A board that loses an axis for 140 000 rows (a whole reader chunk) in the middle
    of a recording: the run goes on (those rows predict only, or are left out of the
    navigation) instead of stopping at the first chunk without it (it did: "no
    acceleration for axis x"); a file that never has the axis is still refused."""
    import subprocess
    import sys

    from imu_tui.simulation import simulate

    rec = simulate("walk" if model == "ins" else "bench", duration_s=2300.0, rate_hz=100.0,
                   seed=5)  # fmt: skip
    t, a, w = rec.t_s, rec.accel_mps2.copy(), rec.gyro_radps.copy()
    lost = slice(60_000, 200_000)  # chunk 2 (rows 65 536-131 071) has none
    (a if model == "velocity" else w)[lost, 0] = np.nan
    path = tmp_path / "lost.csv"
    np.savetxt(path, np.c_[t, a, w], delimiter=",", fmt="%.9g",
               header="t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps",
               comments="")  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(path),
                           "--model", model, "--json"], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["samples"] == len(t)
    text = " ".join(s["warnings"])
    assert ("missing an axis" in text) if model == "velocity" else ("left out" in text)
    never = tmp_path / "never.csv"
    (a if model == "velocity" else w)[:, 0] = np.nan
    np.savetxt(never, np.c_[t, a, w][:5000], delimiter=",", fmt="%.9g",
               header="t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps",
               comments="")  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(never),
                           "--model", model], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 1 and "x" in proc.stderr.splitlines()[-1], proc.stderr
