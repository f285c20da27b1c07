"""Calibration value and fits: closed-form recovery, seeded noise, JSON, refusals."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_tui.calibration import Calibration, fit_bias_only, fit_full, fit_six_position
from imu_tui.calibration.fit import (
    distinct_orientations,
    suggest_next,
    triangular_equivalent,
)
from imu_tui.calibration.model import FORMAT_VERSION
from imu_tui.calibration.static import detect_static_segments, group_poses
from imu_tui.errors import DataError

G = 9.80665
MG = G / 1000.0

# a hand-made distortion: raw = T⁻¹ a_true + b (scale errors, misalignment, bias)
T_TRUE = np.array([[1.021, 0.012, -0.018], [0.009, 0.973, 0.014], [-0.011, 0.021, 1.008]])
B_TRUE = np.array([0.31, -0.22, 0.47])


def directions(n_random: int = 0, seed: int = 0) -> np.ndarray:
    """6 axes up, 8 corners up, then n_random random directions (unit vectors)."""
    d = [s * e for e in np.eye(3) for s in (1, -1)]
    d += [np.array([x, y, z]) / np.sqrt(3) for x in (1, -1) for y in (1, -1) for z in (1, -1)]
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        v = rng.normal(size=3)
        d.append(v / np.linalg.norm(v))
    return np.array(d)


def distort(a_true: np.ndarray, T: np.ndarray = T_TRUE, b: np.ndarray = B_TRUE) -> np.ndarray:
    return np.linalg.solve(T, np.asarray(a_true).T).T + b


def test_full_fit_recovers_hand_made_distortion_exactly():
    raw = distort(directions(4) * G)
    cal = fit_full(raw, G)
    assert cal.kind == "full"
    np.testing.assert_allclose(cal.bias_array, B_TRUE, rtol=0, atol=1e-9)
    # T is only defined up to a rotation: compare with its triangular factor
    np.testing.assert_allclose(cal.matrix_array, triangular_equivalent(T_TRUE), atol=1e-9)
    # and the calibrated norms are exactly g
    np.testing.assert_allclose(np.linalg.norm(cal.apply(raw), axis=1), G, rtol=1e-12)
    assert cal.residual_rms_mps2 < 1e-9
    assert cal.orientations == distinct_orientations(raw).max() + 1 >= 14


def test_full_fit_with_a_triangular_truth_returns_it():
    U = triangular_equivalent(T_TRUE)
    raw = distort(directions() * G, U)
    cal = fit_full(raw, G)
    np.testing.assert_allclose(cal.matrix_array, U, atol=1e-9)
    np.testing.assert_allclose(cal.apply(raw), directions() * G, atol=1e-9)


def test_six_position_recovers_bias_and_scale_exactly():
    scale = np.array([1.03, 0.96, 1.012])
    raw = distort(directions()[:6] * G, np.diag(1 / scale))
    cal = fit_six_position(raw, G)
    np.testing.assert_allclose(cal.bias_array, B_TRUE, atol=1e-12)
    np.testing.assert_allclose(np.diag(cal.matrix_array), 1 / scale, rtol=1e-12)
    assert np.count_nonzero(cal.matrix_array - np.diag(np.diag(cal.matrix_array))) == 0
    np.testing.assert_allclose(np.abs(cal.apply(raw)).max(axis=1), G, rtol=1e-12)


def test_six_position_order_and_extra_consistent_poses_do_not_change_it():
    scale = np.array([1.03, 0.96, 1.012])
    raw = distort(directions()[:6] * G, np.diag(1 / scale))
    a = fit_six_position(raw, G)
    b = fit_six_position(raw[::-1], G)
    np.testing.assert_allclose(a.bias_array, b.bias_array, atol=1e-12)
    np.testing.assert_allclose(a.matrix_array, b.matrix_array, atol=1e-12)
    corner = distort(directions()[6:7] * G, np.diag(1 / scale))
    c = fit_six_position(np.vstack([raw, corner]), G)
    np.testing.assert_allclose(c.bias_array, a.bias_array, atol=1e-12)  # consistent data
    assert c.orientations == 7


def test_six_position_with_tilted_poses_is_still_exact():
    # each pose 4 deg off its axis: the textbook (up - down) / 2g is off by ~0.24 %
    scale = np.array([1.03, 0.96, 1.012])
    rng = np.random.default_rng(12)
    dirs = directions()[:6] + rng.normal(0, 1, (6, 3)) * np.tan(np.radians(4)) / np.sqrt(2)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    raw = distort(dirs * G, np.diag(1 / scale))
    cal = fit_six_position(raw, G)
    np.testing.assert_allclose(cal.bias_array, B_TRUE, atol=1e-9)
    np.testing.assert_allclose(np.diag(cal.matrix_array), 1 / scale, rtol=1e-9)
    assert cal.residual_rms_mps2 < 1e-9


def test_bias_only_on_a_flat_board():
    raw = np.array([0.0, 0.0, G]) + B_TRUE
    cal = fit_bias_only(raw, G)
    np.testing.assert_allclose(cal.bias_array, B_TRUE, atol=1e-12)
    np.testing.assert_array_equal(cal.matrix_array, np.eye(3))
    np.testing.assert_allclose(cal.apply(raw), [0, 0, G], atol=1e-12)
    # samples (n, 3) are averaged; upside down works too
    rng = np.random.default_rng(3)
    samples = np.array([0.0, -G, 0.0]) + B_TRUE + rng.normal(0, 0.01, (500, 3))
    cal = fit_bias_only(samples, G)
    np.testing.assert_allclose(cal.bias_array, samples.mean(axis=0) - [0, -G, 0], atol=1e-12)


def test_gravity_is_configurable():
    g_local = 9.7803
    raw = distort(directions() * g_local)
    cal = fit_full(raw, g_local)
    assert cal.gravity_mps2 == g_local
    np.testing.assert_allclose(np.linalg.norm(cal.apply(raw), axis=1), g_local, rtol=1e-12)


def simulate_tumble(rng, dirs, T=T_TRUE, b=B_TRUE, rate=100.0, still_s=8.0, turn_s=2.0):
    """One long capture: still in each orientation, turning in between (noisy
    MinIMU-9 class part: 0.02 m/s^2 white noise, 0.061 mg quantisation)."""
    chunks = []
    for k, d in enumerate(dirs):
        chunks.append(np.repeat(d[None, :] * G, int(still_s * rate), axis=0))
        if k + 1 < len(dirs):
            s = np.linspace(0, 1, int(turn_s * rate))[:, None]
            path = (1 - s) * d + s * dirs[k + 1] + 0.3 * np.sin(np.pi * s) * rng.normal(size=3)
            path /= np.linalg.norm(path, axis=1, keepdims=True)
            shake = 2.0 * np.sin(2 * np.pi * 3 * s)  # hands: ±2 m/s^2 at 3 Hz
            chunks.append(path * G + shake)
    a_true = np.vstack(chunks)
    raw = distort(a_true, T, b) + rng.normal(0, 0.02, a_true.shape)
    q = 0.061 * MG
    raw = np.round(raw / q) * q
    t = np.arange(len(raw)) / rate
    return t, raw


def poses_of(t, raw):
    segs = detect_static_segments(t, raw, window_s=0.5, min_duration_s=2.0)
    return np.array([p.mean_mps2 for p in group_poses(segs)])


def test_full_fit_with_seeded_noise_from_one_long_capture():
    rng = np.random.default_rng(42)
    dirs = directions(4, seed=1)
    t, raw = simulate_tumble(rng, dirs)
    poses = poses_of(t, raw)
    assert len(poses) == len(dirs)
    cal = fit_full(poses, G)
    assert np.max(np.abs(cal.bias_array - B_TRUE)) < 1 * MG  # bias within 1 mg
    U = triangular_equivalent(T_TRUE)
    assert np.max(np.abs(np.diag(cal.matrix_array) / np.diag(U) - 1)) < 1e-3  # scale 0.1 %
    assert np.max(np.abs(cal.matrix_array - U)) < 1e-3
    assert cal.residual_rms_mps2 < 0.5 * MG


def test_six_position_with_seeded_noise():
    rng = np.random.default_rng(7)
    scale = np.array([1.03, 0.96, 1.012])
    t, raw = simulate_tumble(rng, directions()[:6], T=np.diag(1 / scale))
    poses = poses_of(t, raw)
    assert len(poses) == 6
    cal = fit_six_position(poses, G)
    assert np.max(np.abs(cal.bias_array - B_TRUE)) < 1 * MG
    assert np.max(np.abs(np.diag(cal.matrix_array) * scale - 1)) < 1e-3


def test_full_fit_refuses_too_few_orientations_and_says_what_to_capture():
    raw = distort(directions()[:8] * G)
    with pytest.raises(DataError, match="8 distinct orientation.*needs 9.*capture next: corner"):
        fit_full(raw, G)
    # repeats of the same orientations do not count
    with pytest.raises(DataError, match="6 distinct"):
        fit_full(np.vstack([distort(directions()[:6] * G)] * 3), G)


def test_full_fit_refuses_orientations_that_do_not_fix_the_model():
    # centre + a ring of 8 about +z: 9 distinct directions, but on one circle
    th = np.radians(40)
    ring = [
        [np.sin(th) * np.cos(p), np.sin(th) * np.sin(p), np.cos(th)]
        for p in np.radians(np.arange(0, 360, 45))
    ]
    dirs = np.array([[0, 0, 1.0]] + ring)
    assert distinct_orientations(dirs).max() + 1 == 9
    raw = distort(dirs * G) + np.random.default_rng(0).normal(0, 1e-3, (9, 3))
    with pytest.raises(DataError, match="too similar.*capture next: .*-z up"):
        fit_full(raw, G)


def test_six_position_names_the_missing_pose():
    raw = distort(directions()[[0, 1, 2, 3, 4]] * G)  # no -z up
    with pytest.raises(DataError, match=r"missing: -z.*-z axis pointing up"):
        fit_six_position(raw, G)


def test_bias_only_refuses_a_tilted_board():
    tilt = np.radians(20)
    with pytest.raises(DataError, match="tilted 20.0 deg"):
        fit_bias_only([0, G * np.sin(tilt), G * np.cos(tilt)], G)


def test_pose_far_from_g_is_refused_as_units_trouble():
    with pytest.raises(DataError, match=r"pose 1 reads \|a\| = 1 m/s\^2.*units"):
        fit_bias_only([0, 0, 1.0], G)
    with pytest.raises(DataError, match="not finite"):
        fit_six_position(np.full((6, 3), np.nan), G)


def test_suggest_next_lists_uncovered_orientations_only():
    assert suggest_next(directions(), n=20) == []
    missing = suggest_next(directions()[:5] * G, n=20)
    assert missing[0] == "-z up"
    assert "corner +x+y-z up" in missing and "+z up" not in missing


def test_json_round_trip(tmp_path):
    cal = fit_full(distort(directions(3) * G), G, source_files=["a.csv", "b.csv"])
    path = tmp_path / "cal.json"
    cal.save(path)
    back = Calibration.load(path)
    assert back == cal
    d = json.loads(path.read_text())
    assert d["format_version"] == 1 and FORMAT_VERSION == 2  # no gyro block: format 1
    assert d["units"] == "m/s^2" and d["kind"] == "full"
    assert set(d) == {
        "format_version",
        "kind",
        "units",
        "gravity_mps2",
        "bias",
        "matrix",
        "residual_rms_mps2",
        "orientations",
        "created",
        "source_files",
    }
    assert Calibration.from_dict(cal.to_dict()) == cal
    assert d["created"].endswith("Z")


def write(tmp_path, d, name="cal.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d) if not isinstance(d, str) else d)
    return p


@pytest.mark.parametrize(
    "change, message",
    [
        ({"format_version": 3}, "format_version 3 is newer"),
        ({"gyro": {"kind": "bias-only"}}, "needs format_version 2"),
        ({"units": "g"}, "units 'g'"),
        ({"matrix": [[1, 0], [0, 1]]}, "matrix must be 3x3"),
        ({"kind": "magic"}, "kind must be one of"),
        ({"bias": [0, 0, "x"]}, "bad calibration"),
        ({"format_version": "1"}, "format_version must be an integer"),
    ],
)
def test_bad_calibration_files_are_refused_with_the_file_named(tmp_path, change, message):
    d = {**Calibration.identity().to_dict(), **change}
    p = write(tmp_path, d)
    with pytest.raises(DataError, match=message) as exc:
        Calibration.load(p)
    assert str(exc.value).startswith(str(p))


def test_unreadable_calibration_files(tmp_path):
    with pytest.raises(DataError, match="not found"):
        Calibration.load(tmp_path / "nope.json")
    with pytest.raises(DataError, match=r"cal.json:3: not valid JSON"):
        Calibration.load(write(tmp_path, '{\n"kind": "full",\n oops}'))
    with pytest.raises(DataError, match="lacks bias, matrix"):
        Calibration.load(write(tmp_path, {"format_version": 1, "kind": "full", "units": "m/s^2"}))


def test_apply_shapes_and_inverse():
    cal = fit_full(distort(directions() * G), G)
    a = np.random.default_rng(0).normal(size=(10, 3))
    assert cal.apply(a).shape == (10, 3)
    assert cal.apply(a[0]).shape == (3,)
    np.testing.assert_allclose(cal.invert(cal.apply(a)), a, atol=1e-12)
    a[2, 1] = np.nan
    out = cal.apply(a)
    assert np.isnan(out[2]).any() and np.isfinite(out[3]).all()
    with pytest.raises(ValueError, match="3 columns"):
        cal.apply(np.zeros((4, 2)))
    assert Calibration.identity().apply(a[3]) == pytest.approx(a[3])


def test_calibration_is_frozen():
    cal = Calibration.identity()
    with pytest.raises(AttributeError):
        cal.bias = (1.0, 2.0, 3.0)


def test_static_segments_lie_inside_the_still_stretches_and_cover_most_of_them():
    rng = np.random.default_rng(11)
    dirs = directions()[:6]
    t, raw = simulate_tumble(rng, dirs, still_s=6.0, turn_s=2.0)
    segs = detect_static_segments(t, raw, window_s=0.5, min_duration_s=2.0)
    assert len(segs) == 6
    for k, s in enumerate(segs):
        lo, hi = k * 8.0, k * 8.0 + 6.0  # truth: still in [8k, 8k + 6) s
        assert lo <= s.t_start_s and s.t_stop_s < hi
        assert s.duration_s > 6.0 - 1.0
        assert np.max(s.std_mps2) < 0.03
        np.testing.assert_allclose(s.mean_mps2, distort(dirs[k] * G), atol=5 * MG)


def test_one_orientation_captured_twice_is_one_pose():
    rng = np.random.default_rng(5)
    dirs = directions()[[0, 2, 0, 4]]
    t, raw = simulate_tumble(rng, dirs)
    poses = group_poses(detect_static_segments(t, raw))
    assert len(poses) == 3
    assert poses[0].members == (0, 2)
    assert poses[0].n > 1.5 * poses[1].n


def test_a_slowly_tilting_board_shows_as_drift_and_motion_as_no_segment():
    rate = 100.0
    t = np.arange(0, 10, 1 / rate)
    rng = np.random.default_rng(2)
    tilt = np.radians(3.0) * t / t[-1]  # 3 deg over 10 s: window std stays tiny
    a = np.column_stack([G * np.sin(tilt), 0 * t, G * np.cos(tilt)]) + rng.normal(
        0, 0.01, (len(t), 3)
    )
    (seg,) = detect_static_segments(t, a, threshold_mps2=0.05)
    assert seg.drift_mps2 > 0.2  # half-means differ by ~g·1.5 deg
    shaking = a + 3.0 * np.sin(2 * np.pi * 2 * t)[:, None]
    assert detect_static_segments(t, shaking, threshold_mps2=0.05) == []
    with pytest.raises(ValueError, match="window_s"):
        detect_static_segments(t, a, window_s=0)


@settings(max_examples=60, deadline=None)
@given(
    bias=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    scale=st.lists(st.floats(0.93, 1.07), min_size=3, max_size=3),
    mis=st.lists(st.floats(-0.03, 0.03), min_size=6, max_size=6),
)
def test_full_fit_recovers_any_moderate_distortion(bias, scale, mis):
    T = np.diag(scale) + np.array([[0, mis[0], mis[1]], [mis[2], 0, mis[3]], [mis[4], mis[5], 0]])
    raw = distort(directions() * G, T, np.array(bias))
    cal = fit_full(raw, G)
    np.testing.assert_allclose(cal.bias_array, bias, atol=1e-8)
    np.testing.assert_allclose(cal.matrix_array, triangular_equivalent(T), atol=1e-8)
    back = Calibration.from_dict(json.loads(cal.to_json()))
    assert back == cal
    np.testing.assert_allclose(back.invert(back.apply(raw)), raw, atol=1e-9)
