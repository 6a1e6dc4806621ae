"""Property test of the core: for any finite measurement (plausible or absurd) and any valid
gain set, VSAController.step returns a finite tau within the effort limits and never
raises (an impossible step takes the fault path instead)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.gains import make_gains

CTRL, _ = build({})
N, M, K = CTRL.dims.n, CTRL.dims.m, CTRL.dims.k
LIMIT = CTRL.effort_limits

plain = st.floats(-10.0, 10.0, allow_nan=False)
extreme = st.one_of(plain, st.floats(allow_nan=False, allow_infinity=False),
                    st.sampled_from([1e20, -1e20, 1e300, -1e300, 5e-324, 0.0]))


def vec(size: int, elems=extreme):
    return st.lists(elems, min_size=size, max_size=size).map(np.array)


def pos(size: int, lo: float = 1e-6, hi: float = 1e6):
    return st.lists(st.floats(lo, hi), min_size=size, max_size=size)


@st.composite
def gains(draw):
    beta_min = draw(st.floats(1e-7, 1e-3))
    beta_max = draw(st.floats(beta_min * 1.01, 1.0))
    values = {
        'K_s': draw(pos(N, 1e-3, 1e5)), 'epsilon': draw(pos(N, 1e-3, 1e3)), 'D_f': draw(pos(M, 1e-4, 10.0)),
        'D_p': draw(pos(N - M, 1e-2, 1e3)), 'Gamma': draw(pos(K, 1e-6, 10.0)), 'Delta': draw(pos(N, 1e-4, 1.0)),
        'switching': draw(st.sampled_from(['sat', 'sgn'])), 'adaptation': draw(st.sampled_from(['adaptive', 'fixed'])),
        'beta_min': [beta_min] * K, 'beta_max': [beta_max] * K,
        'beta_hat_0': [draw(st.floats(beta_min, beta_max))] * K,
        'sigma': draw(st.floats(0.0, 100.0)), 'projection': draw(st.booleans()),
        'K_e_hat_mode': draw(st.sampled_from(['constant', 'from_K_f'])), 'K_e_hat': draw(pos(M, 1.0, 1e6)),
        'delta_Ke': draw(pos(M, 0.0, 1e6)), 'mu_max': draw(pos(M, 0.0, 2.0)),
        'joint_viscous_bound': draw(pos(N, 0.0, 10.0)), 'joint_coulomb_bound': draw(pos(N, 0.0, 10.0)),
        'disturbance_bound': draw(pos(N, 0.0, 10.0)), 'contact_threshold': draw(st.floats(1e-3, 10.0)),
    }
    return make_gains(values, CTRL.dims)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')  # overflow inside the law on absurd inputs
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gains(), st.floats(0.0, 1e6), vec(N), vec(N), vec(M), vec(K, st.floats(-1e3, 1e3)), st.booleans())
def test_step_never_raises_and_tau_is_finite_and_within_limits(g, t, q, qd, f_n, beta, freeze):
    state = CTRL.initial_state(g).__class__(beta_hat=beta)
    res = CTRL.step(g, state, Measurement(t, q, qd, f_n), freeze_adaptation=freeze)
    assert res.tau.shape == (N,)
    assert np.all(np.isfinite(res.tau))
    assert np.all(np.abs(res.tau) <= LIMIT)
    if res.diagnostics.fault:
        assert res.diagnostics.fault_reason
        np.testing.assert_array_equal(res.state.beta_hat, beta)   # a fault keeps the estimate
    else:
        assert np.all(np.isfinite(res.state.beta_hat))
