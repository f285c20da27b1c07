"""The header -> column mapping on its own: a header list in, a ColumnMap out."""

from __future__ import annotations

import math

import pytest

from imu_tui.io.columns import Column, is_known_column, map_columns
from imu_tui.io.profiles import STANDARD_GRAVITY


def kinds(m) -> list[tuple[int, str, int, float]]:
    return [(c.index, c.kind, c.axis, c.scale) for c in m.cols]


def test_a_recording_header():
    m = map_columns(["t_s", "ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps"])
    assert (m.time, m.accel, m.gyro, m.truth, m.raw, m.need_profile) == (
        "t_s", "mps2", "radps", False, False, False
    )  # fmt: skip
    assert kinds(m) == [(0, "time", 0, 1.0)] + [(1 + a, "accel", a, 1.0) for a in range(3)] + [
        (4 + a, "gyro", a, 1.0) for a in range(3)
    ]
    assert [c.allow_nan for c in m.cols] == [False] * 4 + [True] * 3
    assert m.summary() == {"time": "t_s", "accel": "mps2", "gyro": "radps", "truth": False}


def test_units_ms_g_and_dps_scale_to_si():
    m = map_columns(["time_ms", "ax_g", "gz_dps", "notes"])
    assert (m.time, m.accel, m.gyro) == ("time_ms", "g", "dps")
    assert kinds(m) == [
        (0, "time", 0, 1e-3),
        (1, "accel", 0, STANDARD_GRAVITY),
        (2, "gyro", 2, math.pi / 180.0),
    ]


def test_names_are_case_insensitive_and_the_first_repeat_counts():
    m = map_columns(["T_S", "AX_MPS2", "ax_mps2"])
    assert m.time == "T_S" and kinds(m) == [(0, "time", 0, 1.0), (1, "accel", 0, 1.0)]
    assert m.cols[1].name == "ax_mps2"  # the unit names are reported in lower case


def test_the_first_unit_present_wins_and_time_follows_the_list_order():
    m = map_columns(["time", "t_s", "ax_g", "ax_mps2"])
    assert (m.time, m.accel) == ("t_s", "mps2")


def test_raw_counts_need_a_profile():
    m = map_columns(["t_s", "ax_raw", "ay_raw", "az_raw", "gx_raw"])
    assert (m.accel, m.gyro, m.need_profile) == ("raw", "raw", True)
    assert {c.kind for c in m.cols[1:]} == {"accel_raw", "gyro_raw"}


def test_extras_add_seq_and_raw_counts_beside_si_columns():
    header = ["t_s", "seq", "ax_raw", "ax_mps2", "gx_raw", "gx_radps"]
    plain = map_columns(header)
    assert [c.kind for c in plain.cols] == ["time", "accel", "gyro"] and not plain.raw
    full = map_columns(header, extras=True)
    assert [c.kind for c in full.cols] == [
        "time", "seq", "accel", "gyro", "accel_raw_extra", "gyro_raw_extra"
    ]  # fmt: skip
    assert list(full.summary()) == ["time", "accel", "gyro", "raw", "truth"]
    assert not full.need_profile


def test_truth_columns():
    m = map_columns(["t_s", "ax_mps2", "vy_true_mps", "az_true_mps2"])
    assert m.truth and m.cols[2:] == [
        Column(2, "vy_true_mps", "vtrue", 1),
        Column(3, "az_true_mps2", "atrue", 2),
    ]


def test_missing_time_or_acceleration_maps_to_none():
    m = map_columns(["Time", "Speed", "Heading"])
    assert (m.time, m.accel, m.gyro, m.cols) == ("Time", None, None, [Column(0, "Time", "time")])
    assert map_columns(["ax_mps2"]).time is None
    assert map_columns([]).cols == []


@pytest.mark.parametrize(
    "name, known",
    [("t_s", True), ("seq", True), ("gz_dps", True), ("vx_true_mps", True), ("accx", False)],
)
def test_known_columns(name, known):
    assert is_known_column(name) is known
