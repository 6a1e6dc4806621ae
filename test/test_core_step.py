"""The discrete step (Section 4 sampling): closed loop on the ideal plant, gains swapped
between steps, and the safety of the command."""
import numpy as np
import pytest

from core_support import paper_initial_q, run_closed_loop
from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.gains import make_gains


@pytest.fixture(scope='module')
def case1():
    ctrl, gains = build({})
    return ctrl, gains, run_closed_loop(ctrl, gains, duration=2.0)


def test_paper_case_1_on_the_ideal_plant_tracks_motion_and_force(case1):
    _, gains, (rows, diags) = case1
    e_p, e_f, f_n, beta = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4]
    assert np.all(f_n < 0)                                  # contact kept (Section 4)
    # Inside the boundary layer |s_p| <= Delta_p = 0.015 m/s, e_p' + D_p e_p = -s_p keeps
    # |e_p| <= Delta_p / D_p = 0.75 mm once it is in; it starts at 0.
    assert np.abs(e_p).max() < gains.Delta[1] / gains.D_p[0, 0]
    # |s_f| <= Delta_f gives K_f f_n' = z_f + s_f: e_f below ~ Delta_f / D_f = 0.5 N
    assert np.abs(e_f).max() < gains.Delta[0] / gains.D_f[0, 0]
    assert beta[-1] < 0.5 * beta[0]                         # k_f_hat moves from 0.002 toward 0.0002
    assert not any(d.fault or d.saturated or d.contact_lost for d in diags)


def test_live_gain_change_takes_effect_next_step_and_keeps_the_estimate():
    ctrl, gains = build({})
    q = paper_initial_q()
    meas = Measurement(0.3, q, np.array([0.05, -0.1]), np.array([-6.0]))
    state = ctrl.initial_state(gains)
    first = ctrl.step(gains, state, meas)
    softer = make_gains({'K_s': [50.0, 50.0]}, ctrl.dims)
    a = ctrl.step(gains, first.state, meas)
    b = ctrl.step(softer, first.state, meas)
    np.testing.assert_array_equal(a.state.beta_hat, b.state.beta_hat)
    # only the -K_s s term changes: T_r differs by exactly (K_s - K_s') s
    np.testing.assert_allclose(b.diagnostics.T_r - a.diagnostics.T_r, 50.0 * a.diagnostics.s, atol=1e-9)


def test_fixed_adaptation_holds_the_estimate_case_3():
    ctrl, gains = build({'adaptation': 'fixed'})
    res = ctrl.step(gains, ctrl.initial_state(gains),
                    Measurement(0.4, paper_initial_q(), np.zeros(2), np.array([-2.0])))
    assert res.state.beta_hat[0] == 0.002


@pytest.mark.parametrize('q, qd, f_n', [
    (np.array([np.nan, -2.1]), np.zeros(2), np.array([-5.0])),
    (np.array([0.67, -2.1]), np.array([np.inf, 0.0]), np.array([-5.0])),
    (np.array([0.67]), np.zeros(2), np.array([-5.0])),
    (np.array([0.67, 0.0]), np.zeros(2), np.array([-5.0])),  # elbow straight: J_q singular
])
def test_bad_measurements_give_a_finite_bounded_command_and_a_fault(q, qd, f_n):
    ctrl, gains = build({})
    res = ctrl.step(gains, ctrl.initial_state(gains), Measurement(0.1, q, qd, f_n))
    assert res.diagnostics.fault and res.diagnostics.fault_reason
    assert np.all(np.isfinite(res.tau)) and np.all(np.abs(res.tau) <= ctrl.effort_limits)
    assert res.state.beta_hat[0] == gains.beta_hat_0[0]


def test_command_is_saturated_and_reported():
    ctrl, gains = build({'K_s': [1e6, 1e6]})
    res = ctrl.step(gains, ctrl.initial_state(gains),
                    Measurement(0.5, paper_initial_q(), np.array([1.0, -1.0]), np.array([-5.0])))
    assert res.diagnostics.saturated
    np.testing.assert_array_equal(np.abs(res.tau), ctrl.effort_limits)


def test_contact_loss_is_detected():
    ctrl, gains = build({})
    res = ctrl.step(gains, ctrl.initial_state(gains),
                    Measurement(0.5, paper_initial_q(), np.zeros(2), np.array([0.0])))
    assert res.diagnostics.contact_lost


def test_wrench_to_normal_force_uses_the_tool_frame_and_the_surface_normal():
    ctrl, _ = build({})
    q = paper_initial_q()
    _, R = ctrl.model.tool_pose(q)
    t = 0.0  # phi = pi/4: outward normal (-sin, cos)
    n_hat = np.array([-np.sin(np.pi / 4), np.cos(np.pi / 4), 0.0])
    t_hat = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0])
    F_world = -7.0 * n_hat + 1.4 * t_hat      # pressing with 7 N, friction along the surface
    f_n = ctrl.force_from_wrench(q, R.T @ F_world, t)
    np.testing.assert_allclose(f_n, [-7.0], atol=1e-12)


def _step_at(gains_over: dict, beta_hat: float, f_n: float = -6.0, t: float = 0.3, qd=(0.05, -0.1)):
    from vsa_controller.controller import ControllerState
    ctrl, gains = build(gains_over)
    res = ctrl.step(gains, ControllerState(np.array([beta_hat])),
                    Measurement(t, paper_initial_q(), np.array(qd), np.array([f_n])))
    return ctrl, gains, res


def test_K_e_hat_from_the_adapted_compliance_enters_z1_dot_21():
    ctrl, g, const = _step_at({}, 0.0005)
    _, _, adapted = _step_at({'K_e_hat_mode': 'from_K_f'}, 0.0005)
    r_f_dot = const.diagnostics.r_dot[0]
    # z_1f' contains -D_f ^K_e r_f': only that term differs, ^K_e 500 -> 1/0.0005 = 2000 N/m
    expected = -g.D_f[0, 0] * (2000.0 - 500.0) * r_f_dot
    assert abs(r_f_dot) > 1e-4
    np.testing.assert_allclose(adapted.diagnostics.z_1_dot - const.diagnostics.z_1_dot, [expected, 0.0],
                               atol=1e-12)


def test_sigma_modification_pulls_the_estimate_toward_beta_hat_0():
    # at t = 0, f_nd' = 0: (17) alone gives no change; sigma adds -Gamma sigma (beta_hat - beta_hat_0)
    ctrl, g, plain = _step_at({}, 0.001, t=0.0)
    _, gs, mod = _step_at({'sigma': 2.0}, 0.001, t=0.0)
    assert plain.state.beta_hat[0] == 0.001
    expected = 0.001 - ctrl.T * gs.Gamma[0, 0] * 2.0 * (0.001 - 0.002)
    assert mod.state.beta_hat[0] == pytest.approx(expected, rel=1e-12)


def test_projection_keeps_the_estimate_inside_its_bounds():
    # e_f > 0 with f_nd' > 0 drives beta_hat down (17); at beta_min the projection stops it
    t = 1.5  # f_nd' = -5 pi sin(1.5 pi) = 5 pi > 0, and e_f = -2 - f_nd(1.5) = 8 N > 0
    _, _, free = _step_at({'projection': False, 'Gamma': [10.0]}, 0.0004, f_n=-2.0, t=t)
    _, _, held = _step_at({'beta_min': [0.0004], 'Gamma': [10.0]}, 0.0004, f_n=-2.0, t=t)
    assert free.state.beta_hat[0] < 0.0004            # without projection it would leave the box
    assert held.state.beta_hat[0] == 0.0004
