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


@pytest.mark.parametrize(
    "spec, counts_per_g, counts_per_dps",
    [
        ("mpu6050", 16384, 131.0),
        ("mpu6500:accel=4g,gyro=500dps", 8192, 65.5),
        ("mpu9250:accel=±8g,gyro=1000dps", 4096, 32.8),
        ("icm20948:accel=16g,gyro=2000°/s", 2048, 16.4),
        ("bmi160", 16384, 16.4),
        ("bmi160:gyro=125dps", 16384, 262.4),
        ("bmi270:gyro=250dps", 16384, 131.072),
        ("lsm6dsox", 1 / 0.061e-3, 1 / 8.75e-3),
        ("lsm6dsl:accel=16g,gyro=2000dps", 1 / 0.488e-3, 1 / 70e-3),
    ],
)
def test_digital_imus_datasheet_sensitivity(spec, counts_per_g, counts_per_dps):
    p = get_profile(spec)
    assert p.accel_to_si(np.array([counts_per_g]))[0] == pytest.approx(STANDARD_GRAVITY, rel=1e-9)
    assert p.gyro_to_si(np.array([counts_per_dps]))[0] == pytest.approx(math.pi / 180, rel=1e-9)
    assert (p.count_min, p.count_max, p.gyro_count_max) == (-32768, 32767, 32767)


def test_mpu6050_gyro_differs_from_the_lsm6_scale():
    # the LSM6 at 245 dps reads 8.75 mdps/LSB; an MPU-6050 at 250 dps 1/131 dps/LSB
    ratio = get_profile("minimu9v5").gyro_scale / get_profile("mpu6050").gyro_scale
    assert ratio == pytest.approx(8.75e-3 * 131.0) and abs(ratio - 1) > 0.14


def test_lsm303_is_unshifted_and_adxl345_is_3_9_mg():
    lsm = get_profile("lsm303:accel=4g")
    assert lsm.accel_shift == 0 and lsm.accel_to_si(np.array([500]))[0] == pytest.approx(
        STANDARD_GRAVITY
    )
    adxl = get_profile("adxl345")
    assert adxl.accel_to_si(np.array([256]))[0] == pytest.approx(0.9984 * STANDARD_GRAVITY)
    assert (adxl.count_min, adxl.count_max) == (-512, 511)


def test_offset_binary_adc_zero_and_counts_per_unit():
    p = get_profile("adc:bits=12,zero=2048,per_g=400,per_dps=10")
    assert p.accel_to_si(np.array([2048, 2448]))[0] == pytest.approx(0.0, abs=1e-12)
    assert p.accel_to_si(np.array([2448]))[0] == pytest.approx(STANDARD_GRAVITY)
    assert p.gyro_to_si(np.array([2058]))[0] == pytest.approx(math.pi / 180)
    assert p.gyro_from_si(p.gyro_to_si(np.array([3000])))[0] == 3000
    assert p.count_max == 4095 and p.gyro_count_max == 4095
    with pytest.raises(ValueError, match="per_g"):
        get_profile("adc:zero=512")


def test_out_of_range_counts_are_named():
    p = get_profile("minimu9v2")
    accel = np.array([[2047 * 16, 0, 0], [2048 * 16, 0, 0]])
    assert p.out_of_range(accel, np.zeros((2, 3))) == "1 accelerometer count(s) outside -2048..2047"
    gyro = np.array([[40000.0, np.nan, 0.0], [0.0, 0.0, 0.0]])
    assert p.out_of_range(np.zeros((2, 3)), gyro) == "1 gyro count(s) outside -32768..32767"
    assert p.out_of_range(np.zeros((2, 3)), np.zeros((2, 3))) is None
