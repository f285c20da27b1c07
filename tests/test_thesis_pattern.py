"""The thesis's pattern (KF vs adaptive fading KF) on a white-noise-acceleration run.

Wrong model (Q × 1e-4, and separately Φ = 0.9): the MSE between the estimate and
the *measured* velocity of ``afkf1`` is below 0.1 × that of ``kf`` (thesis: 1.698
vs ≈ 0.05). Right model: ``afkf1``'s RMSE against the *true* velocity is within
5 % of ``kf``'s. Two data sources: a plain numpy simulation inside this test, and
the project's simulator (scenario ``white-accel``).
"""

import numpy as np
import pytest

from imu_tui.estimation import FilterBank, FilterConfig, ModelError, ModelSpec
from imu_tui.simulation import SensorModel, simulate

RATE_HZ = 100.0
DT = 1.0 / RATE_HZ
SIGMA_A = 1.0  # m/s^2: the white acceleration (= √q of the right model)


def numpy_run(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """True a ~ N(0, σa²) on x, y → true v; measured v = cumsum of noisy a · Δt."""
    rng = np.random.default_rng(seed)
    a_true = rng.normal(scale=SIGMA_A, size=(n, 2))
    a_meas = a_true + rng.normal(scale=0.01, size=(n, 2))  # ~ 100 µg/√Hz at 100 Hz
    return np.cumsum(a_true * DT, axis=0), np.cumsum(a_meas * DT, axis=0)


def simulator_run(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The project's simulator: white-accel, a sensor with white noise and
    quantisation only (no bias, scale or misalignment: the model is right)."""
    base = SensorModel()
    sensor = SensorModel.ideal(profile=base.profile).with_(noise_density=base.noise_density)
    rec = simulate("white-accel", duration_s=n / RATE_HZ, rate_hz=RATE_HZ, seed=seed,
                       sensor=sensor)  # fmt: skip
    assert rec.accel_mps2.shape[0] == n
    a = rec.accel_mps2[:, :2]
    # trapezoid integral, as the simulator's truth and the pipeline's measured velocity
    v_meas = np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (a[1:] + a[:-1]) * DT, axis=0)])
    return rec.vel_true_mps[:, :2], v_meas


SOURCES = {"numpy": numpy_run, "simulator": simulator_run}


def run_filters(v_meas: np.ndarray, error: ModelError, model: str = "velocity") -> dict:
    spec = ModelSpec(model, n_axes=2, q=SIGMA_A**2, r=1e-4, error=error)
    bank = FilterBank(spec, FilterConfig.parse_list("kf,afkf1"))
    return bank.process(np.full(len(v_meas), DT), v_meas)


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize(
    "error", [ModelError(q=1e-4), ModelError(phi=0.9)], ids=["q1e-4", "phi0.9"]
)
def test_wrong_model_afkf_follows_the_measurement(source, error):
    v_true, v_meas = SOURCES[source](seed=21, n=30_000)
    out = run_filters(v_meas, error)
    mse = {k: float(np.mean((o.x - v_meas) ** 2)) for k, o in out.items()}
    assert mse["afkf1"] < 0.1 * mse["kf"], mse
    assert np.mean(out["afkf1"].lam > 1.0) > 0.05  # the fading is what does it
    # against the truth it is no worse than the wrong-model KF either
    rmse = {k: float(np.sqrt(np.mean((o.x - v_true) ** 2))) for k, o in out.items()}
    assert rmse["afkf1"] <= 1.05 * rmse["kf"], rmse


@pytest.mark.parametrize("model", ["velocity", "joint"])
@pytest.mark.parametrize("source", SOURCES)
def test_right_model_afkf_costs_at_most_five_percent(source, model):
    v_true, v_meas = SOURCES[source](seed=22, n=30_000)
    out = run_filters(v_meas, ModelError(), model)
    rmse = {k: float(np.sqrt(np.mean((o.x - v_true) ** 2))) for k, o in out.items()}
    assert rmse["afkf1"] <= 1.05 * rmse["kf"], rmse
    assert np.mean(out["afkf1"].lam > 1.0) < 0.1  # λ > 1 only on a few percent of steps
