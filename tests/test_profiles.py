"""Sensor profiles: datasheet scale factors and the counts <-> SI round trip."""

import math

import numpy as np
import pytest

from imu_tui.io.profiles import STANDARD_GRAVITY, get_profile


def test_minimu9v5_default_is_2g_245dps():
    p = get_profile("minimu9v5")
    assert p.name == "minimu9v5:accel=2g,gyro=245dps"
    # 1 g ~ 16 393 counts at 0.061 mg/LSB
    assert p.accel_to_si(np.array([16393]))[0] == pytest.approx(STANDARD_GRAVITY, rel=1e-4)
    assert p.gyro_to_si(np.array([1000]))[0] == pytest.approx(8.75 * math.pi / 180, rel=1e-12)


def test_minimu9v2_left_aligned_12_bit():
    p = get_profile("minimu9v2:accel=4g,gyro=500dps")
    # 1000 counts of 2 mg = 2 g, printed left-aligned (x16); negative values shift arithmetically
    raw = np.array([1000 * 16, -1000 * 16, -1])
    si = p.accel_to_si(raw)
    assert si[0] == pytest.approx(2 * STANDARD_GRAVITY)
    assert si[1] == pytest.approx(-2 * STANDARD_GRAVITY)
    assert si[2] == pytest.approx(-1 * 2e-3 * STANDARD_GRAVITY)  # -1 >> 4 == -1
    assert p.gyro_to_si(np.array([100]))[0] == pytest.approx(1.75 * math.pi / 180)


def test_analog_thesis_formula():
    p = get_profile("analog:vref=3.3,zero_g=1.65,sens=0.33")
    adc = np.array([0, 512, 1023])
    expected = (adc * 3.3 / 1023 - 1.65) / 0.33 * STANDARD_GRAVITY
    assert np.allclose(p.accel_to_si(adc), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("spec", ["minimu9v2", "minimu9v5:accel=16g", "minimu9-ahrs", "si"])
def test_round_trip_within_one_count(spec):
    p = get_profile(spec)
    a = np.linspace(-15.0, 15.0, 101)
    back = p.accel_to_si(p.accel_from_si(a))
    step = p.accel_scale
    inside = np.abs(a) < (p.accel_range_mps2 or np.inf) - step
    assert np.all(np.abs(back - a)[inside] <= step / 2 + 1e-12)


@pytest.mark.parametrize(
    "spec, words",
    [
        ("minimu9v5:accel=3g", "accel=3g"),
        ("nope", "unknown sensor profile"),
        ("minimu9v2:foo=1", "unknown option"),
        ("analog:vref=x", "analog"),
    ],
)
def test_bad_profile_names_the_fault(spec, words):
    with pytest.raises(ValueError, match=words):
        get_profile(spec)


@pytest.mark.parametrize("spec, lo, hi", [("minimu9v5", -32768, 32767), ("analog", 0, 1023)])
def test_counts_stay_inside_the_register(spec, lo, hi):
    p = get_profile(spec)
    counts = p.accel_from_si(np.array([-1e4, 1e4]))
    assert counts.tolist() == [lo, hi]
