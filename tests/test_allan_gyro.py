"""``--allan`` on the gyro channels (``gyro_axes``) against allantools, and the strapdown
model taking its gyro noise from them (``--noise-from``)."""

import json
import subprocess
import sys
from pathlib import Path

import allantools
import numpy as np
import pytest

from imu_tui.calibration.noisefile import noise_from_allan

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "recordings" / "static.csv"  # 120 s at 50 Hz, gyro noise 7 mdps/√Hz


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    proc = subprocess.run([sys.executable, "-m", "imu_tui", "--allan", str(STATIC), "--json"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    path = tmp_path_factory.mktemp("allan") / "allan.json"
    path.write_text(proc.stdout)
    return json.loads(proc.stdout), path


def test_gyro_deviations_equal_allantools(summary):
    doc, _ = summary
    data = np.genfromtxt(STATIC, delimiter=",", names=True)
    assert doc["gyro_units"]["white_noise_density"] == "rad/s/sqrt(Hz)"
    for a in "xyz":
        g = doc["gyro_axes"][a]
        taus, adev, *_ = allantools.oadev(data[f"g{a}_radps"], rate=doc["rate_hz"],
                                          data_type="freq", taus=np.array(g["tau_s"]))  # fmt: skip
        np.testing.assert_allclose(g["adev"], adev, rtol=1e-9)


def test_gyro_white_noise_is_the_simulated_density(summary):
    doc, _ = summary
    true = 7e-3 * np.pi / 180.0  # rad/s/√Hz (recordings/README.md)
    for a in "xyz":
        g = doc["gyro_axes"][a]
        assert g["white_noise_density"] == pytest.approx(true, rel=0.05)
        arw = g["datasheet"]["angle_random_walk_deg_per_sqrt_h"]
        assert arw == pytest.approx(g["white_noise_density"] * 180 / np.pi * 60, rel=1e-12)


def test_ins_takes_the_gyro_noise_from_the_summary(summary, tmp_path):
    doc, path = summary
    ng2, kg2, notes = noise_from_allan(path, ("x", "y", "z"), key="gyro_axes")
    assert ng2 == max(doc["gyro_axes"][a]["white_noise_density"] ** 2 for a in "xyz")
    proc = subprocess.run(
        [sys.executable, "-m", "imu_tui", "--batch", str(ROOT / "recordings" / "walk.csv"),
         "--model", "ins", "--noise-from", str(path), "--filter", "kf"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("ins noise:"))
    assert f"N_g {np.sqrt(ng2):.3g} rad/s" in line, line
    assert f"K_g {np.sqrt(kg2):.3g} rad/s^2" in line, line
    # and the accelerometer's N and K from the same summary
    na2, ka2, _ = noise_from_allan(path, ("x", "y", "z"))
    assert na2 == max(doc["axes"][a]["white_noise_density"] ** 2 for a in "xyz")
    assert f"N_a {np.sqrt(na2):.3g} m/s^2" in line, line
    assert f"K_a {np.sqrt(ka2):.3g} m/s^3" in line, line
    # a summary without the gyro block sets only the accelerometer's noise
    doc2 = {k: v for k, v in doc.items() if not k.startswith("gyro")}
    p2 = tmp_path / "accel_only.json"
    p2.write_text(json.dumps(doc2))
    with pytest.raises(LookupError):
        noise_from_allan(p2, ("x",), key="gyro_axes")
