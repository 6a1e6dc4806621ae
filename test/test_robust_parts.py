"""The robust VSA law's parts against closed forms: the delayed-loop margin (M2), the layer
(M3), the filters' lag bound (L), the contact phase and the stiffness identification,
the settings table, and one step's invariants."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vsa_controller import conditioning as cond
from vsa_controller.contact_phase import (
    APPROACH,
    RAMP,
    TRACK,
    PhaseSettings,
    PhaseState,
    advance,
    desired_force,
    smoothstep,
)
from vsa_controller.controller import Measurement
from vsa_controller.margin import choose_layer, delay_gain_limit, loop_gain
from vsa_controller.robust import RobustState, build_robust
from vsa_controller.robust_gains import (
    ROBUST_NAMES,
    ROBUST_TABLE,
    RobustGains,
    make_robust_gains,
    robust_defaults,
    spec_markdown,
)
from vsa_tools.fast_run import load_params

T = 0.0025


def spectral_radius_delayed(a: float, d: int) -> float:
    """Largest |root| of z^(d+1) - z^d + a, the loop x_k+1 = x_k - a x_k-d."""
    return float(np.max(np.abs(np.roots([1.0, -1.0] + [0.0] * (d - 1) + [a] if d else [1.0, a - 1.0]))))


@pytest.mark.parametrize('d', [0, 1, 2, 3])
def test_delay_gain_limit_is_where_the_delayed_loop_loses_stability(d):
    a = delay_gain_limit(d)
    assert spectral_radius_delayed(0.98 * a, d) < 1.0 < spectral_radius_delayed(1.02 * a, d)
    assert np.isclose(spectral_radius_delayed(a, d), 1.0, atol=1e-6)
    assert np.isclose(delay_gain_limit(0), 2.0) and np.isclose(delay_gain_limit(1), 1.0)


def random_spd(rng, n, scale):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.5 * np.eye(n))


def test_layer_keeps_the_in_layer_gain_below_its_bound_and_is_never_thinner():
    rng = np.random.default_rng(1)
    for _ in range(200):
        H = random_spd(rng, 2, rng.uniform(0.3, 5.0))
        K_s = np.diag(rng.uniform(1.0, 400.0, 2)) if rng.uniform() < 0.5 else random_spd(rng, 2, rng.uniform(1, 200))
        eps, delta_r, Delta_0 = rng.uniform(0.1, 2.0, 2), rng.uniform(0.0, 60.0, 2), rng.uniform(1e-3, 0.05, 2)
        g_max = rng.uniform(0.2, 1.6)
        L = choose_layer(H, K_s, eps, delta_r, Delta_0, T, g_max)
        assert np.all(L.Delta >= Delta_0)
        exact = loop_gain(H, L.K_s + np.diag((eps + delta_r) / L.Delta), T)
        assert np.isclose(L.gain, exact) and exact <= g_max * (1 + 1e-12)
        assert np.all(np.linalg.eigvalsh(L.K_s) > 0)


def test_layer_is_the_configured_one_when_that_is_inside_the_margin():
    H, K_s = np.diag([4.0, 6.0]), np.diag([100.0, 100.0])
    eps, delta_r, Delta_0 = np.ones(2), np.array([2.0, 3.0]), np.array([0.05, 0.05])
    L = choose_layer(H, K_s, eps, delta_r, Delta_0, T, 1.0)
    np.testing.assert_array_equal(L.Delta, Delta_0)
    np.testing.assert_array_equal(L.K_s, K_s)
    # closed form for diagonal H: T max_i (K_i + (eps_i + delta_r_i)/Delta_i) / H_ii
    assert np.isclose(L.gain, T * max((100 + 3 / 0.05) / 4.0, (100 + 4 / 0.05) / 6.0))


def test_filter_lag_bound_is_reached_by_a_ramp_and_never_exceeded():
    f_c, rate = 20.0, 3.0
    a = cond.smoothing(f_c, T)
    assert np.isclose(a, 1 - np.exp(-2 * np.pi * f_c * T))
    t = np.arange(400) * T
    rng = np.random.default_rng(2)
    walk = np.cumsum(rng.uniform(-1, 1, 400)) * rate * T
    for x in (rate * t, rate / (2 * np.pi * 4.0) * np.sin(2 * np.pi * 4.0 * t), walk):
        y, err = x[0], []
        for xk in x:
            y = cond.low_pass(y, xk, a)
            err.append(abs(y - xk))
        assert max(err) <= cond.lag_bound(f_c, T, rate) * (1 + 1e-9)
    y = 0.0
    for xk in rate * t:
        y = cond.low_pass(y, xk, a)
    assert np.isclose(rate * t[-1] - y, cond.lag_bound(f_c, T, rate), rtol=1e-6)
    assert cond.lag_bound(f_c, T, rate) <= cond.time_constant(f_c) * rate


def test_filter_reduces_white_noise_as_stated():
    a = cond.smoothing(20.0, T)
    x = np.random.default_rng(3).normal(size=200_000)
    y, out = 0.0, np.empty_like(x)
    for k, xk in enumerate(x):
        y = y + a * (xk - y)
        out[k] = y
    assert np.isclose(out[1000:].std(), np.sqrt(a / (2 - a)), rtol=0.02)


def test_smoothstep_derivatives_and_ramp_continuity():
    for s in np.linspace(0.05, 0.95, 7):
        _, h1, h2 = smoothstep(s)
        e = 1e-6
        assert np.isclose(h1, (smoothstep(s + e)[0] - smoothstep(s - e)[0]) / (2 * e), atol=1e-6)
        assert np.isclose(h2, (smoothstep(s + e)[1] - smoothstep(s - e)[1]) / (2 * e), atol=1e-5)
    assert smoothstep(0.0) == (0.0, 0.0, 0.0) and smoothstep(1.0) == (1.0, 0.0, 0.0)
    def f_nd(t):
        return (np.array([-10 + 5 * np.cos(np.pi * t)]), np.array([-5 * np.pi * np.sin(np.pi * t)]),
                np.array([-5 * np.pi ** 2 * np.cos(np.pi * t)]))
    ps = phase_state(RAMP, 0.3, np.nan, f_start=-1.0)
    start = desired_force(ps, 0.3, f_nd(0.3), 1.0, 0.25)
    np.testing.assert_allclose([v[0] for v in start], [-1.0, 0.0, 0.0], atol=1e-12)
    end = desired_force(ps, 0.55, f_nd(0.55), 1.0, 0.25)
    np.testing.assert_allclose([v[0] for v in end], [v[0] for v in f_nd(0.55)], atol=1e-9)
    e = 1e-6   # f_d' and f_d'' are the derivatives of f_d
    def mid(t):
        return desired_force(ps, t, f_nd(t), 1.0, 0.25)
    assert np.isclose(mid(0.4)[1][0], (mid(0.4 + e)[0][0] - mid(0.4 - e)[0][0]) / (2 * e), rtol=1e-6)
    assert np.isclose(mid(0.4)[2][0], (mid(0.4 + e)[1][0] - mid(0.4 - e)[1][0]) / (2 * e), rtol=1e-5)


def phase_state(phase, t_c, k_e_id, f_start=-1.0, f_0=0.0):
    return PhaseState(phase, np.nan, np.nan, t_c, np.zeros(1), np.full(1, f_0), np.full(1, k_e_id),
                      np.full(1, f_start), np.zeros((1, 6)))


def settings(**kw):
    base = {'detect_force': 0.5, 'detect_time': 0.005, 'lost_time': 0.05, 'ramp_time': 0.25, 'id_force': 2.0,
            'contact_threshold': 0.2, 'k_lo': np.array([10.0]), 'k_hi': np.array([1e5])}
    return PhaseSettings(**{**base, **kw})


def test_phase_detects_ramps_identifies_tracks_and_falls_back_on_loss():
    cfg, k_e, r_fe = settings(), 12345.0, 0.0007
    ps, t = PhaseState.initial(1), 0.0
    def force(r):
        return np.array([min(0.0, k_e * (r - r_fe))])
    for r in (0.002, 0.001):                       # free: stays in APPROACH
        ps = advance(ps, t, force(r), np.array([r]), cfg)
        t += T
        assert ps.phase == APPROACH
    r = r_fe - 0.6 / k_e                           # 0.6 N: above detect_force
    ps = advance(ps, t, force(r), np.array([r]), cfg)
    assert ps.phase == APPROACH                    # not yet for detect_time
    for _ in range(2):
        t += T
        ps = advance(ps, t, force(r), np.array([r]), cfg)
    assert ps.phase == RAMP and np.isnan(ps.k_e_id[0])
    assert ps.f_start[0] == -1.0                   # a light touch ramps from the touch force
    t_c = ps.t_c
    for j in range(6):                              # pressing in: a line through (r, f), r_fe unknown
        r = r_fe - (1.0 + 0.5 * j) / k_e
        ps = advance(ps, t_c + (j + 1) * T, force(r), np.array([r]), cfg)
        assert np.isnan(ps.k_e_id[0]) == (j < 4)   # N >= 5 samples and |df| >= id_force
    assert np.isclose(ps.k_e_id[0], k_e, rtol=1e-9)
    ps = advance(ps, t_c + 0.25, force(r), np.array([r]), cfg)
    assert ps.phase == TRACK
    k_held = ps.k_e_id[0]
    ps = advance(ps, t_c + 0.3, np.array([-5.0]), np.array([r_fe]), cfg)
    assert ps.k_e_id[0] == k_held                   # no identification in TRACK
    for j in range(25):                             # contact lost for lost_time: back to APPROACH
        ps = advance(ps, t_c + 0.4 + j * T, np.zeros(1), np.array([0.01]), cfg)
    assert ps.phase == APPROACH and ps.k_e_id[0] == k_held


def test_every_start_ramps_from_the_force_it_reads():
    cfg, ps = settings(detect_time=0.0), PhaseState.initial(1)
    f_nd = (np.array([-5.0]), np.array([2.0]), np.array([0.0]))
    for f_read, f_s in ((-50.0, -50.0), (-3.0, -3.0), (-0.6, -1.0)):   # overloaded, between, light touch
        ps = advance(PhaseState.initial(1), 0.0, np.array([f_read]), np.array([-1e-3]), cfg)
        assert ps.phase == RAMP and ps.f_start[0] == f_s
        f_d, f_d_dot, _ = desired_force(ps, 0.0, f_nd, cfg.touch_force, cfg.ramp_time)
        assert f_d[0] == f_s and f_d_dot[0] == 0.0          # no step and no kink at t_c
        # the release of an overload: f_d within the two ends, at f_nd after t_ramp
        ts = np.linspace(0.0, cfg.ramp_time, 41)
        f = np.array([desired_force(ps, t, f_nd, cfg.touch_force, cfg.ramp_time)[0][0] for t in ts])
        assert np.all(f >= min(f_s, -5.0) - 1e-12) and np.all(f <= max(f_s, -5.0) + 1e-12)
        assert f[-1] == pytest.approx(-5.0)


def test_noisy_identification_waits_for_a_sure_fit():
    cfg, k_e, rng = settings(ramp_time=1.0), 5000.0, np.random.default_rng(4)
    ps = phase_state(RAMP, 0.0, np.nan, f_0=-1.0)
    ks = []
    for j in range(200):
        dr = -4e-6 * j
        ps = advance(ps, j * T, np.array([-1.0 + k_e * dr + rng.normal(0, 0.5)]), np.array([dr]), cfg)
        ks.append(ps.k_e_id[0])
    ks = np.array(ks)
    ok = ~np.isnan(ks)
    assert ok.any() and not ok[:20].any()           # not from the first noisy samples
    assert np.all(np.abs(ks[ok] / k_e - 1) <= 0.3)


def test_identified_stiffness_is_clipped_to_the_prior():
    cfg = settings(k_hi=np.array([1000.0]))
    ps = phase_state(RAMP, 0.0, np.nan, f_0=-1.0)
    for j in range(1, 8):                           # slope 1e5 > k_hi
        ps = advance(ps, j * T, np.array([-1.0 - 1e5 * 1e-5 * j]), np.array([-1e-5 * j]), cfg)
    assert ps.k_e_id[0] == 1000.0


def test_robust_settings_table():
    assert [f for f in RobustGains.__dataclass_fields__] == [s.name for s in ROBUST_TABLE]
    assert all(n.startswith('robust.') for n in ROBUST_NAMES)
    rg = make_robust_gains(robust_defaults())
    assert rg == make_robust_gains({})
    for spec in ROBUST_TABLE:
        spec.check(spec.default)
    for key, bad in (('robust.gain_fraction', 1.0), ('robust.f_cutoff', 0.0), ('robust.dead_zone', -0.1),
                     ('robust.ramp_time', float('nan')), ('robust.k_e_rel_error', 'x'),
                     ('robust.qd_cutoff', [1.0, 2.0])):
        with pytest.raises(ValueError, match=f'^{key}:'):
            make_robust_gains({key: bad})
    for key in ('robust.nope', 'gain_fraction'):
        with pytest.raises(ValueError, match=f'^{key}:'):
            make_robust_gains({key: 0.5})
    with pytest.raises(ValueError, match='^robust.k_e_min:'):
        make_robust_gains({'robust.k_e_min': 7e4, 'robust.k_e_max': 6e4})
    rows = spec_markdown().splitlines()[2:]
    assert [r.split('|')[1].strip(' `') for r in rows] == list(ROBUST_NAMES)
    assert all(r.count('|') == 6 for r in rows)           # no stray '|' inside a cell


@pytest.fixture(scope='module')
def law():
    return build_robust(load_params('config/robust_case1.yaml')['vsa_controller'])


def test_one_step_reports_its_margin_and_freezing_keeps_beta(law):
    q0 = np.array([1.0, -2.0])
    state = law.initial_state()
    meas = Measurement(0.0, q0, np.array([0.05, -0.1]), np.array([-3.0]))
    res = law.step(state, meas)
    d = res.diagnostics
    assert np.all(np.isfinite(res.tau)) and np.all(np.abs(res.tau) <= law.effort_limits)
    assert d.loop_gain <= d.loop_gain_max * (1 + 1e-12) and d.phase == 'approach'
    assert np.all(d.Delta >= law.gains.Delta) and np.all(d.delta_lag >= 0)
    # e_f against the task (like every law); in the approach no force is tracked: f_d, e_f_d NaN
    np.testing.assert_allclose(d.e_f, -3.0 - (-5.0))
    assert np.all(np.isnan(d.f_d)) and np.all(np.isnan(d.e_f_d))
    # the margin counts the low-pass's lag whatever the velocity source (robust.qd_from_q)
    assert np.isclose(d.loop_gain_max, 0.8 * delay_gain_limit(2.0 + cond.lag_periods(40.0, T)))
    st = RobustState(np.array([1.8e-4]), res.state.qd_f, res.state.f_f, phase_state(TRACK, -1.0, 5000.0))
    big = Measurement(0.01, q0, np.array([0.05, -0.1]), np.array([-12.0]))
    moved = law.step(st, big)
    frozen = law.step(st, big, freeze_adaptation=True)
    assert moved.diagnostics.adapting and not frozen.diagnostics.adapting
    np.testing.assert_array_equal(frozen.state.beta_hat, st.beta_hat)
    assert not np.array_equal(moved.state.beta_hat, st.beta_hat)
    # the projection box the identification guarantees: 1/(k (1 +- rho))
    assert 1 / (1.3 * 5000) - 1e-15 <= moved.state.beta_hat[0] <= 1 / (0.7 * 5000) + 1e-15


def test_dead_zone_stops_adaptation_on_small_force_errors(law):
    q0 = np.array([1.0, -2.0])
    st = law.initial_state()
    st = law.step(st, Measurement(0.0, q0, np.zeros(2), np.array([-5.0]))).state
    st = RobustState(np.array([1.8e-4]), st.qd_f, np.array([-10.0]), phase_state(TRACK, -1.0, 5000.0))
    t = 0.7            # f_nd(0.7) = -10 + 5 cos(0.7 pi); a measured force 0.1 N off it
    f = -10 + 5 * np.cos(0.7 * np.pi) + 0.1
    st = RobustState(st.beta_hat, st.qd_f, np.array([f]), st.phase)
    res = law.step(st, Measurement(t, q0, np.zeros(2), np.array([f])))
    assert res.diagnostics.adapting and abs(res.diagnostics.e_f_d[0]) < law.robust.dead_zone
    np.testing.assert_array_equal(res.state.beta_hat, st.beta_hat)


def test_a_release_without_k_e_holds_its_feedforward_to_the_approach_speed(law):
    """(R5): at the touch of a start pressing harder than the task, beta_hat becomes
    v_a / f_d'_max (f_d'_max = 15/8 |f_s - f_nd| / t_ramp + max |f_nd'|), so |Y_1 beta_hat|
    <= v_a over the whole ramp; a light touch keeps beta_hat_0."""
    q0, rb, t = np.array([1.0, -2.0]), law.robust, 0.0
    f_nd0 = law.core.f_nd(t)[0][0]                               # -10 N at t = 0
    for f_read, releases in ((-40.0, True), (-0.8, False)):
        st = law.initial_state()
        st = law.step(st, Measurement(t, q0, np.zeros(2), np.array([f_read]))).state    # filters start here
        ps = st.phase
        armed = PhaseState(APPROACH, t - rb.detect_time, np.nan, np.nan, ps.r_f0, ps.f_0, ps.k_e_id, ps.f_start,
                           ps.sums)
        res = law.step(RobustState(st.beta_hat, st.qd_f, st.f_f, armed), Measurement(t, q0, np.zeros(2),
                                                                                      np.array([f_read])))
        d = res.diagnostics
        assert d.phase == 'ramp' and np.isnan(d.k_e_id[0])
        f_s = min(f_read, -rb.touch_force)
        rate_max = 15 / 8 * abs(f_s - f_nd0) / rb.ramp_time + 5.0 * np.pi       # max |f_nd'| = 5 pi N/s
        expected = rb.approach_speed / rate_max if releases else law.gains.beta_hat_0[0]
        assert res.state.beta_hat[0] == pytest.approx(expected, rel=1e-12), (f_read, res.state.beta_hat)
        if releases:    # the ramp's feedforward speed |f_d'| beta_hat stays at most v_a all along it
            ts = np.linspace(0.0, rb.ramp_time, 201)
            speeds = [abs(desired_force(res.state.phase, tt, law.core.f_nd(tt), rb.touch_force, rb.ramp_time)[1][0])
                      * expected for tt in ts]
            assert 0.5 * rb.approach_speed < max(speeds) <= rb.approach_speed * (1 + 1e-9)


def test_build_robust_refuses_bad_input():
    p = load_params('config/robust_case1.yaml')['vsa_controller']
    with pytest.raises(ValueError, match='^robust.ramp_time:'):
        build_robust({**p, 'robust.ramp_time': -1.0})
    with pytest.raises(ValueError, match='^robust.Delta:'):
        build_robust({**p, 'robust.Delta': [0.1, 0.1]})
    with pytest.raises(ValueError, match='^K_s:'):
        build_robust({**p, 'K_s': [-1.0, 1.0]})


def continuous_part(d) -> np.ndarray:
    """T_r of (23) without its feedback on s: T_r + (delta_r + eps) sat(s/Delta) + K_s s."""
    return d.T_r + (d.delta_r + 1.0) * np.clip(d.s / d.Delta, -1, 1) + d.K_s @ d.s


@pytest.mark.parametrize('w', [0.0, 1.0])
@pytest.mark.parametrize('accel', [[4.0, -3.0], [-5.0, 5.0], [0.5, 2.0]])
def test_lag_bound_covers_what_the_filtered_velocity_changes(accel, w):
    """(R1): the same state seen through the lagging velocity (the blend of (D) and (F),
    w = robust.qd_from_q) and through one already at the true q' differs, in T_r's
    continuous part plus K_s s, by no more than delta_lag."""
    law = build_robust({**load_params('config/robust_case1.yaml')['vsa_controller'], 'robust.qd_from_q': w})
    assert np.all(law.gains.epsilon == 1.0)
    q0, a = np.array([1.0, -2.0]), np.array(accel)          # |q''| <= robust.qdd_max = 5 rad/s^2
    st = RobustState(np.array([1.8e-4]), None, None, phase_state(TRACK, -1.0, 5000.0))
    K = 120

    def meas(k: int) -> Measurement:                       # constant acceleration from rest
        return Measurement(k * T, q0 + 0.5 * a * (k * T) ** 2, a * k * T, np.array([-8.0]))

    for k in range(K):
        st = law.step(st, meas(k), freeze_adaptation=True).state
    mK = meas(K)
    lagging = law.step(st, mK, freeze_adaptation=True)
    # the same state with the velocity conditioning at the true q'(t_K): filter state q'(t_K)
    # and a previous position whose difference is q'(t_K)
    at_true = dataclasses.replace(st, qd_f=mK.qd.copy(), q=mK.q - T * mK.qd)
    exact = law.step(at_true, mK, freeze_adaptation=True).diagnostics
    qd_c = w * (mK.q - st.q) / T + (1 - w) * lagging.state.qd_f
    lag = np.abs(qd_c - mK.qd)
    assert np.all(lag <= law.e_qd * (1 + 1e-9)) and np.all(lag > 0.5 * law.e_qd * np.abs(a) / 5.0)   # a real lag
    d = lagging.diagnostics
    diff = np.abs(continuous_part(d) - continuous_part(exact)) + np.abs(d.K_s) @ np.abs(d.s - exact.s)
    assert np.all(diff <= d.delta_lag), (diff, d.delta_lag)


def test_reset_adaptation_forgets_the_surface(law):
    st = RobustState(np.array([1.8e-4]), np.zeros(2), np.array([-5.0]), phase_state(TRACK, -1.0, 5000.0))
    reset = law.reset_adaptation(st)
    np.testing.assert_array_equal(reset.beta_hat, law.gains.beta_hat_0)
    assert np.isnan(reset.phase.k_e_id[0]) and reset.phase.phase == TRACK
    res = law.step(reset, Measurement(0.0, np.array([1.0, -2.0]), np.zeros(2), np.array([-5.0])))
    assert np.isnan(res.diagnostics.k_e_id[0])            # the prior holds until identified anew
    np.testing.assert_array_equal(res.diagnostics.K_f_hat[0], law.gains.beta_hat_0)
