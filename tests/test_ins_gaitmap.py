"""The strapdown filter on real foot-mounted IMUs (../shared/data/gaitmap-foot-imu-mocap):
stride lengths against the motion-capture heel markers, and where the walk ends."""

from pathlib import Path

import numpy as np
import pytest

from imu_tui.estimation import FilterConfig
from imu_tui.estimation.ins import InsBank, InsConfig
from imu_tui.estimation.shoe import shoe

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "gaitmap-foot-imu-mocap"
RATE = 204.8  # Hz (the data's SOURCE.md)
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data is not here")


def two_row_header(path: Path) -> tuple[list[tuple[str, str]], np.ndarray]:
    lines = path.read_text().splitlines()
    names = list(zip(lines[0].split(",")[1:], lines[1].split(",")[1:], strict=True))
    return names, np.genfromtxt(path, delimiter=",", skip_header=2)[:, 1:]


@pytest.fixture(scope="module")
def data():
    imu_cols, imu = two_row_header(DATA / "imu_sample.csv")
    moc_cols, moc = two_row_header(DATA / "mocap_sample.csv")
    events = np.genfromtxt(
        DATA / "stride_events_sample.csv", delimiter=",", names=True, dtype=None, encoding=None
    )
    return imu_cols, imu, moc_cols, moc, events


@pytest.mark.parametrize("side", ["left", "right"])
def test_stride_lengths_and_walk_end_against_mocap(data, side):
    imu_cols, imu, moc_cols, moc, events = data

    def col(name):
        return imu[:, imu_cols.index((f"{side}_sensor", name))]

    f = np.c_[col("acc_x"), col("acc_y"), col("acc_z")]  # m/s^2
    w = np.radians(np.c_[col("gyr_x"), col("gyr_y"), col("gyr_z")])  # deg/s -> rad/s
    dt = np.full(len(f), 1.0 / RATE)
    still, _ = shoe(f, w, RATE)
    bank = InsBank(InsConfig(), [FilterConfig("kf")])
    p = bank.process(dt, f, w, still)["kf"].p
    k0 = bank.aligned_at
    assert k0 is not None and k0 < RATE  # aligned within the first second
    heel = "L_FCC" if side == "left" else "R_FCC"
    mp = moc[:, [moc_cols.index((heel, a)) for a in "xyz"]] / 1000.0  # mm -> m, 100 Hz

    def at(k):  # mocap row of IMU sample k
        return min(int(round(k / RATE * 100.0)), len(mp) - 1)

    ins, ref = [], []
    for e in events[events["foot"] == side]:
        a, b = int(e["start"]), int(e["end"])  # mid-stance to mid-stance
        if a < k0:
            continue
        ins.append(np.linalg.norm(p[b, :2] - p[a, :2]))
        ref.append(np.linalg.norm(mp[at(b), :2] - mp[at(a), :2]))
    ins, ref = np.array(ins), np.array(ref)
    rel = (ins - ref) / ref
    print(
        f"\n{side}: {len(ins)} strides, mean {ins.mean():.3f} m (mocap {ref.mean():.3f} m), "
        f"mean error {100 * rel.mean():+.2f} %, median |error| {100 * np.median(np.abs(rel)):.2f} %"
    )
    assert len(ins) >= 25
    assert abs(rel.mean()) < 0.03  # the walk's scale
    assert np.median(np.abs(rel)) < 0.08
    end_ins = np.linalg.norm(p[-1, :2] - p[k0, :2])
    end_moc = np.linalg.norm(mp[-1, :2] - mp[at(k0), :2])
    path = np.sum(np.linalg.norm(np.diff(mp[at(k0) :, :2], axis=0), axis=1))
    print(f"{side}: ends {end_ins:.3f} m from the start (mocap {end_moc:.3f} m), path {path:.1f} m")
    assert end_ins < 0.03 * path
