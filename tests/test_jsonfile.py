"""Every JSON input (``--calibration``, ``--noise-from``, a ``.meta.json`` sidecar) is
read by ``imu_tui.jsonfile``: bounded in size and depth, finite numbers, and nothing
but the documented errors escapes, for any bytes (hypothesis) and in every mode."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_safety import one_error_line, snapshot  # (tests/ is on sys.path)

from imu_tui.calibration.model import KINDS, Calibration
from imu_tui.calibration.noisefile import noise_from_allan
from imu_tui.errors import DataError
from imu_tui.io.sidecar import load_sidecar, sidecar_path
from imu_tui.jsonfile import MAX_BYTES, MAX_DEPTH, read_json

CMD = [sys.executable, "-m", "imu_tui"]
RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
DEEP = "[" * 100_000 + "]" * 100_000  # RecursionError in json.loads

scalars = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.text(max_size=8)
    | st.sampled_from([1e308, -1e308, 10**400])
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=12,
)
vectors = st.lists(st.floats() | st.integers(), min_size=0, max_size=4) | values
calibration_like = st.fixed_dictionaries(
    {
        "format_version": st.just(1) | values,
        "kind": st.sampled_from(KINDS) | values,
        "units": st.just("m/s^2") | values,
        "bias": vectors,
        "matrix": st.lists(vectors, max_size=4) | values,
    },
    optional={
        "gravity_mps2": scalars,
        "orientations": scalars,
        "residual_rms_mps2": scalars,
        "source_files": values,
        "created": values,
    },
)
axis_like = st.dictionaries(
    st.sampled_from(
        ["white_noise_density", "random_walk", "bias_instability", "tau_bias_instability_s"]
    ),
    scalars,
)
allan_like = st.fixed_dictionaries({"axes": st.dictionaries(st.sampled_from("xyz"), axis_like)})
documents = (
    st.builds(lambda v: json.dumps(v).encode(), values | calibration_like | allan_like)
    | st.binary(max_size=64)
    | st.text(max_size=64).map(str.encode)
    | st.integers(0, 3 * MAX_DEPTH).map(lambda d: ("[" * d + "]" * d).encode())
)


def _readers(path: Path) -> None:
    """Every JSON reader on ``path``: only their documented errors may escape."""
    for call, allowed in (
        (lambda: read_json(path), (DataError,)),
        (lambda: Calibration.load(path), (DataError,)),
        (lambda: noise_from_allan(path, ("x", "y", "z")), (DataError, ValueError)),
    ):
        try:
            call()
        except allowed:
            pass
    warnings: list[str] = []
    csv = path.with_name("rec.csv")
    shutil.copyfile(path, sidecar_path(csv))
    meta = load_sidecar(csv, warnings)  # never raises: ignored with a warning
    assert isinstance(meta, dict)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=documents)
def test_fuzz_every_json_reader_raises_only_documented_errors(tmp_path, data):
    path = tmp_path / "doc.json"
    path.write_bytes(data)
    _readers(path)


@pytest.mark.parametrize(
    "text, words",
    [
        (DEEP, "nested too deeply"),
        ('{"a": NaN}', "not a finite number"),
        ('{"a": 1e999}', "number out of range"),
        ('{"a": ' + "9" * 400 + "}", "number out of range"),
        ("\xff", "not UTF-8"),
        ("{", "not valid JSON"),
    ],
    ids=["deep", "nan", "1e999", "long-int", "latin-1", "cut"],
)
def test_read_json_refuses_with_one_line_naming_the_file(tmp_path, text, words):
    path = tmp_path / "x.json"
    path.write_bytes(text.encode("latin-1") if text == "\xff" else text.encode())
    with pytest.raises(DataError) as info:
        read_json(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and words in msg and "\n" not in msg


def test_read_json_refuses_devices_fifos_folders_and_large_files(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # no writer: a blocking open would hang here
    big = tmp_path / "big.json"
    big.write_bytes(b" " * (MAX_BYTES + 1))
    for path, words in (
        ("/dev/zero", "not a regular file"),
        (fifo, "not a regular file"),
        (tmp_path, "not a regular file"),
        (big, "too large"),
        (tmp_path / "missing.json", "not found"),
    ):
        with pytest.raises(DataError, match=words):
            read_json(path)


def test_depth_at_the_limit_is_read():
    path_text = "[" * MAX_DEPTH + "]" * MAX_DEPTH
    from imu_tui.jsonfile import parse_json

    assert parse_json(path_text, "x") == parse_json(path_text, "x")
    with pytest.raises(DataError, match="nested too deeply"):
        parse_json("[" + path_text + "]", "x")


def run(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*CMD, *map(str, args)], capture_output=True, text=True, timeout=180, cwd=cwd
    )


@pytest.mark.parametrize(
    "content, words",
    [
        (DEEP, "nested too deeply"),
        (
            '{"format_version": 1, "kind": "bias-only", "units": "m/s^2", "bias": [0, 0, 0], '
            '"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "orientations": 1e999}',
            "number out of range",
        ),
        (
            '{"format_version": 1, "kind": "bias-only", "units": "m/s^2", "bias": [1e308, 0, 0], '
            '"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}',
            "bias must be within",
        ),
    ],
    ids=["deep", "orientations-1e999", "bias-1e308"],
)
@pytest.mark.parametrize("mode", ["batch", "allan"])
def test_bad_calibration_file_is_one_line_in_every_mode(tmp_path, mode, content, words):
    cal = tmp_path / "cal.json"
    cal.write_text(content)
    rec = tmp_path / ("bench.csv" if mode == "batch" else "static.csv")
    shutil.copyfile(RECORDINGS / rec.name, rec)
    before = snapshot(tmp_path)
    out = tmp_path / "out.file"
    argv = (f"--{mode}", rec, "--calibration", cal, "--out", out, "-q")
    line = one_error_line(run(*argv, cwd=tmp_path))
    assert str(cal) in line and words in line
    assert snapshot(tmp_path) == before  # nothing written, nothing left behind


def test_calibration_from_dev_zero_is_refused_without_reading_it(tmp_path):
    rec = tmp_path / "bench.csv"
    shutil.copyfile(RECORDINGS / "bench.csv", rec)
    line = one_error_line(run("--batch", rec, "--calibration", "/dev/zero", "-q", cwd=tmp_path))
    assert line == "imu-tui: /dev/zero: calibration file is not a regular file"


def test_noise_from_nested_too_deeply_is_one_error_line(tmp_path):
    allan = tmp_path / "allan.json"
    allan.write_text(DEEP)
    rec = tmp_path / "bench.csv"
    shutil.copyfile(RECORDINGS / "bench.csv", rec)
    argv = ("--batch", rec, "--model", "zupt", "--noise-from", allan, "-q")
    line = one_error_line(run(*argv, cwd=tmp_path))
    assert line == f"imu-tui: {allan}: JSON nested too deeply (more than {MAX_DEPTH} levels)"


@pytest.mark.parametrize("mode", ["batch", "allan", "calibrate"])
def test_nested_sidecar_is_ignored_with_a_warning(tmp_path, mode):
    name = {"batch": "bench.csv", "allan": "static.csv", "calibrate": "six-position.csv"}[mode]
    rec = tmp_path / name
    shutil.copyfile(RECORDINGS / name, rec)
    sidecar_path(rec).write_text(DEEP)
    extra = ["--out", tmp_path / "cal.json"] if mode == "calibrate" else []
    proc = run(f"--{mode}", rec, *extra, "--json", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "sidecar ignored" in proc.stdout + proc.stderr
    assert "nested too deeply" in proc.stdout + proc.stderr
