"""The robust law's force observer (O), its error bound (B) and loop condition (O2), and the
velocity from the joint positions (D), against closed forms and independent computations;
then the same inside one law step."""
from __future__ import annotations

import numpy as np
import pytest

from vsa_controller import conditioning as cond
from vsa_controller import force_observer as obs
from vsa_controller.contact_phase import TRACK, PhaseState
from vsa_controller.controller import Measurement
from vsa_controller.robust import RobustState, build_robust
from vsa_tools.fast_run import load_params

T = 0.0025
K_E, R_FE = 8000.0, 0.0012          # [N/m], [m] the spring the tests press


def spring(r_f: np.ndarray, k_e: float = K_E) -> np.ndarray:
    """f_n of (8) for a penetration history r_f (N,) [m] (always in contact here)."""
    return k_e * (r_f - R_FE)


def r_f_paths(N: int = 600) -> list[np.ndarray]:
    """A ramp, a sine and a random walk of r_f [m], all below r_fe (in contact)."""
    t = np.arange(N) * T
    walk = np.cumsum(np.random.default_rng(4).uniform(-1, 1, N)) * 0.02 * T
    return [-0.001 - 0.01 * t, -0.002 + 0.001 * np.sin(2 * np.pi * 3.0 * t), -0.002 + walk]


def run_observer(r_f: np.ndarray, f_n: np.ndarray, k_hat: float, alpha: float, f0: float) -> np.ndarray:
    f, out = np.array([f0]), []
    for k in range(len(r_f)):
        if k:
            f = obs.predict_correct(f, r_f[k:k + 1], r_f[k - 1:k], np.array([k_hat]), f_n[k:k + 1], alpha)
        out.append(f[0])
    return np.array(out)


@pytest.mark.parametrize('cutoff', [2.0, 10.0, 50.0])
def test_observer_is_exact_on_a_noiseless_linear_spring(cutoff):
    """(O) with ^k_e = k_e, started at the true force: ^f_k = f_n,k at every step, whatever
    the motion and however slow the correction (no lag); started off by e_0 the error decays
    as (1 - alpha)^k exactly."""
    a = cond.smoothing(cutoff, T)
    for r_f in r_f_paths():
        f_n = spring(r_f)
        np.testing.assert_allclose(run_observer(r_f, f_n, K_E, a, f_n[0]), f_n, rtol=0, atol=1e-9)
        err = run_observer(r_f, f_n, K_E, a, f_n[0] + 1.0) - f_n
        np.testing.assert_allclose(err, (1 - a) ** np.arange(len(r_f)), rtol=1e-9, atol=1e-12)


def test_observer_is_the_complementary_filter_for_a_constant_model():
    """For a constant ^k_e, (O) equals ^k_e r_f + LP(f_n - ^k_e r_f) with LP the low-pass (F),
    computed independently through conditioning.low_pass."""
    a, k_hat = cond.smoothing(10.0, T), 6500.0
    rng = np.random.default_rng(5)
    for r_f in r_f_paths():
        f_n = spring(r_f) + rng.normal(0.0, 0.3, r_f.size)
        res = f_n[0] - k_hat * r_f[0]
        comp = []
        for k in range(r_f.size):
            if k:
                res = cond.low_pass(res, f_n[k] - k_hat * r_f[k], a)
            comp.append(k_hat * r_f[k] + res)
        np.testing.assert_allclose(run_observer(r_f, f_n, k_hat, a, f_n[0]), comp, rtol=0, atol=1e-9)


@pytest.mark.parametrize('k_hat', [0.7 * K_E, 1.3 * K_E])
def test_error_bound_holds_and_is_reached_by_a_ramp(k_hat):
    """(B) with delta_k = |k_e - ^k_e| bounds |^f - f_n| along every path, and a ramp drives
    the error to its steady value (1 - alpha)/alpha T delta_k |r_f'| (the lag bound (L) with
    the stiffness error in place of the stiffness)."""
    a, delta_k = cond.smoothing(10.0, T), abs(K_E - k_hat)
    for r_f in r_f_paths():
        f_n = spring(r_f)
        err = np.abs(run_observer(r_f, f_n, k_hat, a, f_n[0]) - f_n)
        b, bounds = np.zeros(1), [0.0]
        for k in range(1, r_f.size):
            b = obs.error_bound(b, r_f[k:k + 1], r_f[k - 1:k], np.array([delta_k]), a)
            bounds.append(b[0])
        assert np.all(err <= np.array(bounds) * (1 + 1e-9) + 1e-12)
    ramp = r_f_paths()[0]
    err = np.abs(run_observer(ramp, spring(ramp), k_hat, a, spring(ramp)[0]) - spring(ramp))
    steady = obs.steady_bound(a, T, delta_k, 0.01)
    assert err[-1] == pytest.approx(steady, rel=1e-6)
    assert steady == pytest.approx(cond.lag_periods(10.0, T) * T * delta_k * 0.01)


def test_observer_passes_less_noise_than_the_filter_on_f_n():
    """The innovation passes (F) at f_o: white noise leaves sigma sqrt(alpha_o / (2 - alpha_o))."""
    a = cond.smoothing(10.0, T)
    noise = np.random.default_rng(6).normal(size=100_000)
    r_f = np.full(noise.size, -0.002)
    f_n = spring(r_f) + noise
    est = run_observer(r_f, f_n, 0.9 * K_E, a, f_n[0])
    assert np.isclose((est - spring(r_f))[1000:].std(), np.sqrt(a / (2 - a)), rtol=0.03)


def test_loop_condition_makes_the_error_recursion_a_contraction():
    """(O2): alpha = max(alpha_o, 2x/(1+2x)) gives (1 - alpha)(1 + x) < 1 for every x > 0 and
    leaves alpha_o alone where that already holds."""
    a_o = cond.smoothing(10.0, T)
    for x in np.geomspace(1e-4, 1e3, 50):
        a = obs.loop_alpha(a_o, 1.0, np.array([x]), np.array([1.0]))[0]
        assert (1 - a) * (1 + x) < 1.0 and a >= a_o
    x_small = 0.5 * a_o / (1 - a_o)          # 2x/(1+2x) < a_o here
    assert obs.loop_alpha(a_o, T, np.array([x_small / T]), np.array([1.0]))[0] == a_o


def test_backward_difference_lag_bound_is_reached_by_a_constant_acceleration():
    """(D): |(q_k - q_k-1)/T - q'(t_k)| <= T/2 q''_max, with equality for a constant q''."""
    t = np.arange(200) * T
    acc = 4.0
    q = 0.5 * acc * t ** 2
    v = cond.backward_difference(q[:-1], q[1:], T)
    np.testing.assert_allclose(np.abs(v - acc * t[1:]), 0.5 * T * acc, rtol=1e-6)
    w = 2 * np.pi * 5.0
    q = np.sin(w * t) / w ** 2 * acc                      # |q''| <= acc
    v = cond.backward_difference(q[:-1], q[1:], T)
    assert np.all(np.abs(v - np.cos(w * t[1:]) * acc / w) <= 0.5 * T * acc * (1 + 1e-9))
    assert cond.blend_lag_periods(1.0, 40.0, T) == 0.5
    assert cond.blend_lag_periods(0.0, 40.0, T) == cond.lag_periods(40.0, T)
    assert cond.blend_lag_periods(0.25, 40.0, T) == pytest.approx(0.25 * 0.5 + 0.75 * cond.lag_periods(40.0, T))


def test_blend_delay_is_the_dc_group_delay_of_the_blend():
    """The blend w D + (1 - w) F has phase -omega T l at low omega, l = blend_lag_periods."""
    w, f_c = 0.6, 40.0
    a = cond.smoothing(f_c, T)
    om = 2 * np.pi * 0.05                                   # [rad/s], far below both
    z = np.exp(1j * om * T)
    H = w * (1 - 1 / z) / (1j * om * T) + (1 - w) * a / (1 - (1 - a) / z)
    assert -np.angle(H) / (om * T) == pytest.approx(cond.blend_lag_periods(w, f_c, T), rel=1e-4)


# --- inside the law ---------------------------------------------------------------------------
PARAMS = load_params('config/robust_case1.yaml')['vsa_controller']


def tracking_state(law, f_n: float) -> RobustState:
    """In TRACK with k_e identified at 5000 N/m, observer and position history started."""
    m = law.dims.m
    ps = PhaseState(TRACK, np.nan, np.nan, -1.0, np.full(m, -1e-3), np.full(m, -1.0), np.full(m, 5000.0),
                    np.full(m, -1.0), np.zeros((m, 6)))
    st = RobustState(np.array([1 / 5000.0]), None, None, ps)
    q = np.array([1.0, -2.0])
    return law.step(st, Measurement(0.5, q, np.zeros(2), np.array([f_n])), freeze_adaptation=True).state


def test_law_observes_the_force_through_its_model_once_k_e_is_identified():
    """robust.observer_cutoff > 0: a step of the measured force moves ^f by alpha_o of it
    (the model sees no motion), the bound (B) decays from the filter's lag bound; 0: the
    law works on the filtered f_n, as before."""
    on = build_robust({**PARAMS, 'robust.observer_cutoff': 10.0})
    off = build_robust({**PARAMS, 'robust.observer_cutoff': 0.0})
    q = np.array([1.0, -2.0])
    for law in (on, off):
        st = tracking_state(law, -8.0)
        res = law.step(st, Measurement(0.5 + T, q, np.zeros(2), np.array([-9.0])), freeze_adaptation=True)
        d = res.diagnostics
        if law is on:      # the surface turns: r_f moves although q does not
            a, dr = cond.smoothing(10.0, T), d.r[0] - st.r_f[0]
            k_low, k_up = max(law.robust.k_e_min, 0.7 * 5000.0), min(law.robust.k_e_max, 1.3 * 5000.0)
            f_pred = st.f_hat[0] + 0.5 * (k_low + k_up) * dr
            assert dr != 0.0 and d.f_hat[0] == pytest.approx(f_pred + a * (-9.0 - f_pred), rel=1e-12)
            assert d.f_hat_bound[0] == pytest.approx((1 - a) * (st.f_hat_bound[0] + 0.5 * (k_up - k_low) * abs(dr)),
                                                     rel=1e-12)
        else:
            np.testing.assert_array_equal(d.f_hat, res.state.f_f)
        np.testing.assert_allclose(d.e_f_d, d.f_hat - d.f_d)


def test_law_with_velocity_from_positions_ignores_the_measured_velocity():
    """robust.qd_from_q = 1: after the first sample q' enters only through (q_k - q_k-1)/T,
    so any measured q' (noise) leaves the torque unchanged; 0 feeds it through (F). The lag
    bound in (R1) is the blend's, the margins' gain budget the same for both."""
    q0, q1 = np.array([1.0, -2.0]), np.array([1.0005, -2.0004])
    margins = set()
    for w in (1.0, 0.0):
        law = build_robust({**PARAMS, 'robust.qd_from_q': w})
        margins.add((law.gain_max, law.force_gain_max))
        st = tracking_state(law, -8.0)
        taus = [law.step(st, Measurement(0.5 + T, q1, qd, np.array([-8.0])), freeze_adaptation=True).tau
                for qd in (np.zeros(2), np.array([0.3, -0.2]))]
        if w == 1.0:
            np.testing.assert_allclose(taus[0], taus[1], rtol=0, atol=1e-12)
            # and the law moves with the position difference: q_k = q_k-1 gives another torque
            still = law.step(st, Measurement(0.5 + T, q0, np.zeros(2), np.array([-8.0])), freeze_adaptation=True)
            assert not np.allclose(still.tau, taus[0])
        else:
            assert not np.allclose(taus[0], taus[1])
        assert law.e_qd == pytest.approx(cond.blend_lag_periods(w, law.robust.qd_cutoff, T) * T
                                         * law.robust.qdd_max)
    assert len(margins) == 1          # the margins count the low-pass's lag whatever the source


def test_observer_restarts_from_the_filtered_force_after_a_reset():
    """reset_adaptation clears k_e: the law works on the filtered f_n until it is identified anew."""
    law = build_robust({**PARAMS, 'robust.observer_cutoff': 10.0})
    st = law.reset_adaptation(tracking_state(law, -8.0))
    res = law.step(st, Measurement(0.5 + T, np.array([1.0, -2.0]), np.zeros(2), np.array([-9.0])))
    np.testing.assert_array_equal(res.diagnostics.f_hat, res.state.f_f)


def test_an_irregular_sample_falls_back_to_the_filtered_velocity():
    """(D) needs the previous sample one period back (within [T/2, 3T/2]); after a gap of
    3 T the law uses LP(q') and its bound (L) for that step, so the measured q' counts again."""
    law = build_robust({**PARAMS, 'robust.qd_from_q': 1.0})
    st = tracking_state(law, -8.0)
    q1 = np.array([1.0005, -2.0004])
    for dt, uses_qd in ((T, False), (1.4 * T, False), (3 * T, True)):
        taus = [law.step(st, Measurement(0.5 + dt, q1, qd, np.array([-8.0])), freeze_adaptation=True).tau
                for qd in (np.zeros(2), np.array([0.3, -0.2]))]
        assert np.allclose(taus[0], taus[1], rtol=0, atol=1e-12) != uses_qd, dt
