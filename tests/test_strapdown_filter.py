"""The strapdown pieces composed into a minimal 15-state ZUPT Kalman filter on a noisy
simulated walk: a check that the conventions of Φ, Q, H and the injection agree with
each other in closed loop (not the project's filter loop, which lives elsewhere)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu_tui.estimation import strapdown as sd
from imu_tui.estimation.shoe import shoe
from imu_tui.simulation import NavMotion, SensorModel, simulate

G = 9.80665
N_A = 90e-6 * G  # accelerometer white noise, m/s²/√Hz (the simulator's default)
N_G = 7e-3 * math.pi / 180  # gyro white noise, rad/s/√Hz
K_A, K_G = 5e-5, 1e-5  # bias random walks


@pytest.fixture(scope="module")
def walk():
    """A calibrated (no bias, scale or misalignment error) but noisy, quantised board."""
    sensor = SensorModel(profile="minimu9v5:accel=4g,gyro=1000dps").with_(
        bias_mps2=0.0,
        scale_error=0.0,
        misalignment_rad=0.0,
        gyro_bias_radps=0.0,
        gyro_scale_error=0.0,
        gyro_misalignment_rad=0.0,
    )
    return simulate("walk", duration_s=60, rate_hz=100.0, seed=2, sensor=sensor)


def _zupt_filter(rec, rate, flip_attitude_coupling=False):
    f, w = rec.accel_mps2, rec.gyro_radps
    still, _ = shoe(f, w, rate)
    n_rest = int(NavMotion().rest_s * rate)
    q0, b_g = sd.alignment(f[:n_rest].mean(axis=0), w[:n_rest].mean(axis=0))
    p, v, q, b_a = np.zeros(3), np.zeros(3), q0.copy(), np.zeros(3)
    # P0: tilt from the rest mean, heading 0 by definition, b_g known to N_g/√T_rest
    bg_var = N_G**2 / (n_rest / rate)
    P = np.diag([0.0] * 6 + [1e-6, 1e-6, 1e-10] + [0.05**2] * 3 + [bg_var] * 3)
    na2, ng2 = np.full(3, N_A**2), np.full(3, N_G**2)
    ka2, kg2 = np.full(3, K_A**2), np.full(3, K_G**2)
    Phi, Q, c = np.empty((15, 15)), np.empty((15, 15)), np.empty((3, 3))
    H, y = np.empty((3, 15)), np.empty(3)
    R = np.eye(3) * 0.01**2
    dt = 1.0 / rate
    pos = np.empty((len(rec), 3))
    pos[0] = p
    for k in range(1, len(rec)):
        sd.nominal_step(p, v, q, f[k], w[k], b_a, b_g, dt, G, p, v, q, c)
        sd.error_transition(c, f[k], b_a, dt, Phi)
        if flip_attitude_coupling:
            Phi[3:6, 6:9] *= -1.0
        sd.process_noise(c, dt, na2, ng2, ka2, kg2, Q)
        P = Phi @ P @ Phi.T + Q
        if still[k]:
            sd.zupt_measurement(v, H, y)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            ikh = np.eye(15) - K @ H
            P = ikh @ P @ ikh.T + K @ R @ K.T
            P = 0.5 * (P + P.T)
            sd.inject(p, v, q, b_a, b_g, K @ y)
        pos[k] = p
    return pos


def _loop_ends(rec, rate):
    e = np.diff(np.concatenate([[0], rec.still.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(e == 1), np.flatnonzero(e == -1)
    return starts[1:][(ends - starts)[1:] / rate > 1.0]


def test_zupt_filter_closes_the_loop(walk):
    """Two 28.7 m loops: the estimate returns to within a few cm of the start (measured
    3.2 and 6.1 cm) and never strays more than 10 cm from the truth (measured 6.6 cm)."""
    pos = _zupt_filter(walk, 100.0)
    ends = _loop_ends(walk, 100.0)
    assert len(ends) >= 2
    assert max(np.linalg.norm(pos[k]) for k in ends) < 0.10
    assert np.linalg.norm(pos - walk.pos_true_m, axis=1).max() < 0.10


def test_a_wrong_sign_in_phi_breaks_it(walk):
    """The check above can fail: with the sign of Φ_vθ flipped, the ZUPTs correct the
    tilt the wrong way and the loop no longer closes."""
    pos = _zupt_filter(walk, 100.0, flip_attitude_coupling=True)
    ends = _loop_ends(walk, 100.0)
    assert max(np.linalg.norm(pos[k]) for k in ends) > 0.3
