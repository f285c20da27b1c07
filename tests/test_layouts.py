"""Table layouts: blank-separated files without a header (with --columns), and a
two-row header (gaitmap's ``sensor`` / ``axis`` rows) read as is."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_tui.errors import DataError, UsageError
from imu_tui.io.table import open_table

CMD = [sys.executable, "-m", "imu_tui"]
GAITMAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "gaitmap-foot-imu-mocap"


def sample(n: int = 300, seed: int = 5) -> np.ndarray:
    """(n, 7): t in ms at 100 Hz, a (m/s^2) about 1 g on z, gyro rad/s."""
    rng = np.random.default_rng(seed)
    a = np.array([0.1, -0.2, 9.8]) + 0.05 * rng.standard_normal((n, 3))
    g = 0.01 * rng.standard_normal((n, 3))
    return np.column_stack([10.0 * np.arange(n), a, g])


def read(path, **kw):
    reader = open_table(path, **kw)
    chunks = list(reader)
    t = np.concatenate([c.t_s for c in chunks])
    a = np.concatenate([c.accel_mps2 for c in chunks])
    g = np.concatenate([c.gyro_radps for c in chunks])
    return reader, t, a, g


POSITIONS = "t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7"
UNITS = "accel=m/s2,gyro=rad/s,time=ms"


def test_blank_separated_headerless_file_with_columns(tmp_path):
    v = sample()
    aligned = tmp_path / "aligned.txt"  # aligned columns: runs of blanks, leading blanks
    aligned.write_text(
        "".join(f"{r[0]:8.0f} " + " ".join(f"{x:10.5f}" for x in r[1:]) + "\n" for r in v)
    )
    single = tmp_path / "single.txt"
    single.write_text("".join(" ".join(f"{x:.5f}" for x in r) + "\n" for r in v))
    comma = tmp_path / "comma.csv"
    comma.write_text("".join(",".join(f"{x:.5f}" for x in r) + "\n" for r in v))
    want = read(comma, columns=POSITIONS, units=UNITS)
    for path in (aligned, single):
        got = read(path, columns=POSITIONS, units=UNITS)
        for w, g in zip(want[1:], got[1:], strict=True):
            np.testing.assert_allclose(g, w, atol=1e-5)
    np.testing.assert_allclose(want[1], np.arange(300) / 100.0)
    np.testing.assert_allclose(want[2], v[:, 1:4], atol=1e-5)


def test_blank_separated_header_names_with_columns(tmp_path):
    v = sample()
    path = tmp_path / "named.txt"
    path.write_text(
        "ms  AX  AY  AZ  WX  WY  WZ\n" + "".join("  ".join(f"{x:.5f}" for x in r) + "\n" for r in v)
    )
    reader, t, a, _ = read(path, columns="t=ms,ax=AX,ay=AY,az=AZ,gx=WX,gy=WY,gz=WZ", units=UNITS)
    np.testing.assert_allclose(a, v[:, 1:4], atol=1e-5)
    assert reader.header == ["ms", "AX", "AY", "AZ", "WX", "WY", "WZ"]


def test_blank_separated_ragged_row_is_named(tmp_path):
    v = sample()
    lines = [" ".join(f"{x:.5f}" for x in r) for r in v]
    lines[40] += " 7"
    path = tmp_path / "ragged.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"ragged.txt:41: ragged row: 8 cells, the header has 7"):
        read(path, columns=POSITIONS, units=UNITS)


def two_row_file(path: Path, left: np.ndarray, right: np.ndarray) -> None:
    """gaitmap's layout: an index column, then acc_x of each sensor, acc_y, ...; gyro deg/s."""
    names = ["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]
    top = ["sensor"] + [s for _ in names for s in ("left_sensor", "right_sensor")]
    low = ["axis"] + [n for n in names for _ in (0, 1)]
    rows = [",".join(top), ",".join(low)]
    for k in range(left.shape[0]):
        cells = [str(k)]
        for j in range(6):
            cells += [repr(float(left[k, j])), repr(float(right[k, j]))]
        rows.append(",".join(cells))
    path.write_text("\n".join(rows) + "\n")


def feet(n=400):
    rng = np.random.default_rng(8)
    left = np.column_stack(
        [
            np.array([0.9, 2.8, 9.4]) + 0.05 * rng.standard_normal((n, 3)),
            40 * rng.standard_normal((n, 3)),
        ]
    )
    right = np.column_stack(
        [
            np.array([0.3, -2.4, 9.5]) + 0.05 * rng.standard_normal((n, 3)),
            40 * rng.standard_normal((n, 3)),
        ]
    )
    return left, right


def test_two_row_header_reads_the_first_group(tmp_path):
    left, right = feet()
    path = tmp_path / "imu.csv"
    two_row_file(path, left, right)
    reader, t, a, g = read(path, rate_hz=204.8)
    np.testing.assert_allclose(a, left[:, :3])
    np.testing.assert_allclose(g, np.radians(left[:, 3:]))
    np.testing.assert_allclose(t, np.arange(400) / 204.8)
    assert "under left_sensor (two-row header)" in reader.mapping_note
    assert not any("before the header skipped" in w for w in reader.warnings)
    over = ",".join(
        f"{k}=right_sensor/{n}"
        for k, n in zip(
            ("ax", "ay", "az", "gx", "gy", "gz"),
            ("acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"),
            strict=True,
        )
    )
    reader, _, a, g = read(path, rate_hz=204.8, columns=over, units="gyro=deg/s")
    np.testing.assert_allclose(a, right[:, :3])
    np.testing.assert_allclose(g, np.radians(right[:, 3:]))
    assert "under right_sensor" in reader.mapping_note
    with pytest.raises(
        UsageError,
        match=r"0 columns are 'acc_x' under 'middle' \(groups: left_sensor, right_sensor\)",
    ):
        open_table(path, rate_hz=204.8, columns="ax=middle/acc_x")


def test_two_row_header_without_rate_says_the_index_counts_samples(tmp_path):
    left, right = feet(50)
    path = tmp_path / "imu.csv"
    two_row_file(path, left, right)
    proc = subprocess.run([*CMD, "--batch", str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert proc.stderr.strip().endswith("its first column 'axis' counts samples")
    assert "give --rate HZ" in proc.stderr


@pytest.mark.skipif(not GAITMAP.is_dir(), reason="../shared/data is not here")
def test_gaitmap_example_reads_as_is():
    proc = subprocess.run(
        [*CMD, "--batch", str(GAITMAP / "imu_sample.csv"), "--rate", "204.8", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["samples"] == 7928 and got["rate_hz"] == pytest.approx(204.8)
    assert not any("skipped" in w for w in got["warnings"])


def test_rows_with_a_trailing_separator_read_with_one_warning(tmp_path):
    """`Serial.print(x); Serial.print(",")` sketches end every row with a comma the
    header has not: the empty last cell is ignored (one warning), the values are the
    same as without it; a non-empty extra cell is still a ragged row."""
    import subprocess
    import sys

    lines = ["t_s,ax_mps2,ay_mps2,az_mps2"] + [f"{k * 0.01:.2f},0.01,-0.02,9.8" for k in range(500)]
    plain, trail = tmp_path / "plain.csv", tmp_path / "trail.csv"
    plain.write_text("\n".join(lines) + "\n")
    trail.write_text("\n".join([lines[0]] + [x + "," for x in lines[1:]]) + "\n")
    out = {}
    for p in (plain, trail):
        proc = subprocess.run([sys.executable, "-m", "imu_tui", "--batch", str(p), "--json"],
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        out[p.name] = json.loads(proc.stdout)
    assert out["trail.csv"]["results"] == out["plain.csv"]["results"]
    warn = [w for w in out["trail.csv"]["warnings"] if "ends with a separator" in w or
            "end with a separator" in w]  # fmt: skip
    assert len(warn) == 1 and "trail.csv:2:" in warn[0]
