"""zupt's initial covariance: p0 on the velocity, --p0-bias (default p0) on the bias."""

import numpy as np
import pytest

from imu_tui.estimation import FilterBank, FilterConfig, ModelSpec, init_state, matrices, step
from imu_tui.estimation.models import initial_covariance


def test_p0_bias_sets_the_bias_variance_and_defaults_to_p0():
    np.testing.assert_array_equal(
        initial_covariance(ModelSpec("zupt", n_axes=1, p0=0.3)), np.diag([0.3, 0.3])
    )
    np.testing.assert_array_equal(
        initial_covariance(ModelSpec("zupt", n_axes=1, p0=0.3, p0_bias=1e-4)), np.diag([0.3, 1e-4])
    )
    with pytest.raises(ValueError, match="p0_bias"):
        ModelSpec("zupt", p0_bias=-1.0)


def test_the_bank_starts_from_it():
    rng = np.random.default_rng(2)
    n = 200
    dt = np.full(n, 0.01)
    u = rng.normal(scale=0.1, size=(n, 1)) + 0.05
    still = (np.arange(n) // 40) % 2 == 0
    spec = ModelSpec("zupt", n_axes=1, p0=0.5, p0_bias=1e-3, qa=1e-4, qb=1e-6)
    out = FilterBank(spec, [FilterConfig("kf")]).process(dt, np.zeros((n, 1)), u=u, has_meas=still)
    st = init_state(np.zeros(2), np.diag([0.5, 1e-3]), 1, FilterConfig("kf"))
    for k in range(n):
        m = matrices(spec, dt[k])
        st, d = step(st, np.zeros(1), m.Phi, m.G, m.Q, m.H, m.R, FilterConfig("kf"), B=m.B,
                     u=u[k], has_meas=bool(still[k]))  # fmt: skip
        assert out["kf"].bias[k, 0] == pytest.approx(d.x[1], rel=1e-10, abs=1e-14)
