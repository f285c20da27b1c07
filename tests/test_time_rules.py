"""The time rules (``imu_tui.io.timeline``) and raw-log specifics: repeated
stamps, bursts, gaps, a garbled stamp, a clock wrap, rate lines, bad lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.errors import DataError
from imu_tui.io.rawlog import metadata_rate
from imu_tui.io.table import open_table
from imu_tui.io.timeline import DeviceClock, spread_repeats


def write(path: Path, text: str | bytes) -> Path:
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def csv_with_times(path: Path, t: np.ndarray, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 1, (t.size, 3))
    rows = np.column_stack([t, a]).tolist()
    body = "".join(",".join(repr(v) for v in row) + "\n" for row in rows)
    return write(path, "t_s,ax_mps2,ay_mps2,az_mps2\n" + body)


def test_spread_rule_between_neighbouring_stamps():
    t, moved, settled = spread_repeats(np.array([0.0, 0.01, 0.01, 0.01, 0.04]), None)
    np.testing.assert_allclose(t, [0, 0.01, 0.02, 0.03, 0.04])
    assert (moved, settled) == (2, 5)
    # a run at the end waits for the next chunk, or (end of file) takes the given Δt
    assert spread_repeats(np.array([0.0, 0.5, 0.5]), None)[2] == 1
    np.testing.assert_allclose(spread_repeats(np.array([0.0, 0.5, 0.5]), 0.1)[0], [0, 0.5, 0.6])


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(st.sampled_from([0.0, 0.0025, 0.005, 0.0075]), min_size=1, max_size=80),
    end_dt=st.floats(0.001, 0.01),
)
def test_hypothesis_spread_repeats_keeps_distinct_stamps_and_makes_every_step_positive(
    steps, end_dt
):
    t = np.round(np.cumsum([0.0, *steps]), 6)
    out, moved, settled = spread_repeats(t, end_dt)
    assert settled == t.size and np.all(np.diff(out) > 0)
    assert moved == t.size - np.unique(t).size
    first = np.concatenate([[True], np.diff(t) > 0])
    np.testing.assert_array_equal(out[first], t[first])  # distinct stamps kept
    # a spread row never reaches the next distinct stamp
    nxt = np.array([t[t > v].min() if np.any(t > v) else np.inf for v in t])
    assert np.all(out < nxt)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    chunk_rows=st.sampled_from([1, 2, 7, 50, 10_000]),
)
def test_hypothesis_time_rules_do_not_depend_on_chunking(tmp_path_factory, seed, chunk_rows):
    rng = np.random.default_rng(seed)
    n = 120
    t = np.round(np.cumsum(rng.choice([0.0, 0.01, 0.01, 0.01, 0.02], n)), 6)
    t[rng.integers(1, n) :] += 0.5  # a gap somewhere
    path = csv_with_times(tmp_path_factory.mktemp("t") / "a.csv", t, seed)
    whole = open_table(path, chunk_rows=10_000)
    want = whole.read_all()
    r = open_table(path, chunk_rows=chunk_rows)
    got = r.read_all()
    assert np.all(np.diff(got.t_s) > 0) and len(got) == n
    np.testing.assert_array_equal(got.accel_mps2, want.accel_mps2)
    np.testing.assert_array_equal(got.lines, want.lines)
    np.testing.assert_array_equal(got.t_s[:-1], want.t_s[:-1])
    assert r.time_stats == whole.time_stats
    assert r.time_stats["repeats"] == n - np.unique(t).size and r.time_stats["gaps"] >= 1


def test_bursty_host_stamps_use_the_honest_rate(tmp_path):
    # 100 Hz device read by a host every 50 ms: 5 lines stamped within 0.1 ms
    n = 1000
    k = np.arange(n)
    t = (k // 5) * 0.05 + (k % 5) * 2e-5
    r = open_table(csv_with_times(tmp_path / "a.csv", t), chunk_rows=7)
    d = r.read_all()
    mean = (t[-1] - t[0]) / (n - 1)
    np.testing.assert_allclose(d.t_s, k * mean, rtol=0, atol=1e-12)
    assert r.time_stats["bursty_rate_hz"] == pytest.approx(1 / mean)
    assert np.median(np.diff(t)) * 4 < mean  # the median alone would be many times wrong
    assert any("time stamps come in bursts" in w for w in r.warnings)
    regular = open_table(csv_with_times(tmp_path / "b.csv", k * 0.01))
    regular.read_all()
    assert regular.time_stats["bursty_rate_hz"] is None and regular.warnings == []


def test_gaps_are_counted_and_the_longest_named(tmp_path):
    t = np.arange(500) * 0.01
    t[200:] += 2.0  # a reconnect
    t[400:] += 0.5  # lost lines
    r = open_table(csv_with_times(tmp_path / "a.csv", t), chunk_rows=64)
    d = r.read_all()
    np.testing.assert_array_equal(d.t_s, t)  # kept: the filters predict across
    st_ = r.time_stats
    assert (st_["gaps"], st_["longest_gap_line"]) == (2, 202)
    assert st_["longest_gap_s"] == pytest.approx(2.01)
    assert any(w.startswith(f"{tmp_path / 'a.csv'}:202: 2 gap(s) in time") for w in r.warnings)


# -- raw logs ------------------------------------------------------------------------


def ms_log(n: int, seed: int = 0) -> tuple[list[str], np.ndarray]:
    rng = np.random.default_rng(seed)
    t = 1000 + np.arange(n) * 10
    a = rng.normal(0, 0.1, (n, 3)) + [0, 0, 9.8]
    return [f"{t[k]},{a[k, 0]:.4f},{a[k, 1]:.4f},{a[k, 2]:.4f}" for k in range(n)], t


def test_one_garbled_time_value_drops_one_line(tmp_path):
    lines, t = ms_log(500)
    lines[100] = "99999999" + lines[100][lines[100].index(",") :]
    r = open_table(write(tmp_path / "log.txt", "\n".join(lines) + "\n"))
    d = r.read_all()
    assert len(d) == 499 and r.malformed == 1 and 101 not in d.lines
    np.testing.assert_allclose(d.t_s, np.delete(t, 100) / 1000.0)
    assert any("time value out of line" in w for w in r.warnings)


def test_a_millis_wrap_continues_the_clock(tmp_path):
    lines, _ = ms_log(400)
    t = np.concatenate([4294967000 + np.arange(200) * 10, np.arange(200) * 10 + 5])
    lines = [f"{t[k]}" + line[line.index(",") :] for k, line in enumerate(lines)]
    r = open_table(write(tmp_path / "log.txt", "\n".join(lines) + "\n"), chunk_rows=33)
    d = r.read_all()
    assert len(d) == 400 and r.malformed == 0
    np.testing.assert_allclose(np.diff(d.t_s), 0.01, rtol=0, atol=1e-9)
    assert any("clock wrapped 1 time(s)" in w for w in r.warnings)


def test_a_log_that_is_mostly_garbage_fails_naming_why(tmp_path):
    lines, _ = ms_log(300)
    bad = [line if k % 4 == 0 else line.replace(",", ";;x") for k, line in enumerate(lines)]
    with pytest.raises(DataError) as info:
        open_table(write(tmp_path / "log.txt", "\n".join(bad) + "\n")).read_all()
    msg = str(info.value)
    assert "225 of 300 lines after the first data line are malformed" in msg
    assert "refusing to read the 75 left" in msg


def test_malformed_reasons_are_counted_with_the_first_few(tmp_path):
    lines, _ = ms_log(300)
    for k in (10, 20, 30, 40):
        lines[k] = "12,4"
    lines[50] = "\x00\x00\x01junk"
    r = open_table(write(tmp_path / "log.txt", "\n".join(lines) + "\n"))
    r.read_all()
    (w,) = [w for w in r.warnings if "malformed" in w]
    assert w.startswith(f"{tmp_path / 'log.txt'}:11: 5 malformed line(s) skipped (first: ")
    assert "; line 21: " in w and "; line 31: " in w
    assert w.endswith(": 4 × malformed csv line, 1 × NUL bytes")


def test_garbled_start_longer_than_the_sniff_is_skipped_and_counted(tmp_path):
    rng = np.random.default_rng(3)
    garbage = b"".join(bytes(rng.integers(128, 256, 20).tolist()) + b"\r\n" for _ in range(500))
    lines, _ = ms_log(300)
    log = write(tmp_path / "log.txt", garbage + ("\r\n".join(lines) + "\r\n").encode())
    r = open_table(log)
    d = r.read_all()
    assert len(d) == 300 and r.malformed == 500 and r.skips.boot == 500
    assert any("500 of them before the first data line" in w for w in r.warnings)


@pytest.mark.parametrize(
    "line, rate",
    [
        ("Fs,100", 100.0),
        ("# rate: 100", 100.0),
        ("sample rate = 104 Hz", 104.0),
        ("ODR: 52.5Hz", 52.5),
        ("Fs (Hz),200", 200.0),
        ("A: 1 2 3 G: 4 5 6", None),
        ("100,200", None),
    ],
)
def test_metadata_rate_lines(line, rate):
    assert metadata_rate(line) == rate


def test_an_mpu6050_log_honours_its_own_rate_line(tmp_path):
    rng = np.random.default_rng(2)
    counts = np.round(rng.normal(0, 30, (200, 6))).astype(int)
    counts[:, 2] += 16384
    body = "".join(" ".join(str(v) for v in row) + "\n" for row in counts)
    log = write(tmp_path / "mpu.txt", "MPU6050 test\nFs,100\n" + body)
    r = open_table(log, sensor="mpu6050")
    d = r.read_all()
    np.testing.assert_allclose(d.t_s, np.arange(200) / 100.0)
    assert r.metadata == 1 and r.malformed == 0
    assert np.median(d.accel_mps2[:, 2]) == pytest.approx(9.80665, rel=0.01)
    assert d.gyro_radps[0, 0] == pytest.approx(counts[0, 3] / 131.0 * np.pi / 180)
    assert any("rate 100 Hz from the file's own rate line" in w for w in r.warnings)
    # an explicit --rate wins; two different rate lines are ambiguous
    assert open_table(log, rate_hz=50, sensor="mpu6050").read_all().t_s[1] == 0.02
    both = write(tmp_path / "both.txt", "Fs,100\n# rate: 200\n" + body)
    with pytest.raises(DataError, match="need --rate HZ"):
        open_table(both, sensor="mpu6050")


def test_device_clock_keeps_a_real_gap():
    clock = DeviceClock(0.01)
    accepted = []
    for k, t in enumerate([0.0, 0.01, 0.02, 5.0, 5.01, 5.02]):
        ok, bad = clock.feed(t, k)
        accepted += ok
        assert bad == []
    ok, _ = clock.finish()
    assert [t for t, _ in accepted + ok] == [0.0, 0.01, 0.02, 5.0, 5.01, 5.02]


def test_batch_on_a_mostly_garbled_log_exits_1_and_writes_nothing(tmp_path):
    import subprocess
    import sys

    lines, _ = ms_log(400)
    bad = [line if k % 4 == 0 else line.replace(",", ";;x") for k, line in enumerate(lines)]
    log = write(tmp_path / "log.txt", "\n".join(bad) + "\n")
    out = tmp_path / "est.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--batch", str(log), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1 and "lines after the first data line are malformed" in proc.stderr
    assert not out.exists()


def test_reconnect_gaps_are_not_bursts(tmp_path):
    # 60 irregular gaps in 1000 rows: the median Δt is far below the mean and 6 % of
    # the Δt are long, but the long ones are irregular: no host reads, no re-timing
    rng = np.random.default_rng(9)
    t = np.arange(1000) * 0.01 + rng.normal(0, 0.0005, 1000)
    for k in rng.choice(np.arange(1, 1000), 60, replace=False):
        t[k:] += rng.uniform(0.5, 5.0)
    t = np.sort(t)
    r = open_table(csv_with_times(tmp_path / "a.csv", t))
    d = r.read_all()
    np.testing.assert_array_equal(d.t_s, t)
    assert np.median(np.diff(t)) * 10 < (t[-1] - t[0]) / 999
    assert r.time_stats["bursty_rate_hz"] is None and r.time_stats["gaps"] == 60
