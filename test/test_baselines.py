"""The baseline laws against closed forms, on a static plane pressed by the true arm.

The truth: the URDF's arm (every body at its nominal inertia, so the controller's model is
off by its 20 % and the missing tool), gravity along -z (G = 0 in the plane), a linear spring
f_n = k_e (r_f - r_fe) (8) without friction and a constant joint torque disturbance f~;
semi-implicit Euler at h = T / 5, the law sampled at T with zero-order hold. At rest the
plant obeys T_r = J_q^-T tau = F_r + F~ with F_r = [f_n; 0], which gives each law's
equilibrium in closed form (module docstrings of vsa_controller.baselines.*).
"""
from __future__ import annotations

import numpy as np
import pytest
from core_support import paper_initial_q
from numpy.testing import assert_allclose

from vsa_controller.baselines.arc import KAPPA, robust_term
from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.laws import build_law

S2 = np.sqrt(0.5)
PHI = np.pi / 4
STATIC = {'surface.type': 'static_planes', 'surface.m': 1, 'surface.normals': [-S2, S2],
          'surface.tangents': [S2, S2], 'surface.origin': [0.0, 0.0],
          'r_pd.offset': [0.05], 'r_pd.amplitude': [0.0], 'f_nd.offset': [-10.0], 'f_nd.amplitude': [0.0]}
K_E, R_FE = 5000.0, 0.0008
D_JOINT = np.array([0.4, -0.25])          # [N m] constant unmodelled joint torque f~
#: Settled to round-off after the slowest pole (PI: K_I / (1 + K_P) = 10 1/s) has decayed e^-30.
ATOL_F = 1e-6    # [N]
ATOL_P = 1e-9    # [m]


def simulate(law, duration: float, f_tilde=D_JOINT, r_f0: float = R_FE - 0.001, h_per_T: int = 5):
    """The true arm on the static spring under ``law``; returns the final (q, qd, state, diag, f_n)."""
    model = law.ctrl.model
    q = paper_initial_q(r_f0, 0.05, PHI)
    qd = np.zeros(2)
    surface = law.ctrl.surface
    ones = np.ones(len(model.body_names))
    state = law.initial_state()
    h = law.T / h_per_T
    for k in range(round(duration / law.T)):
        t = k * law.T
        f_n = np.array([K_E * (surface.evaluate(model.tool_pose(q)[0], np.zeros(2), t).r[0] - R_FE)])
        res = law.step(state, Measurement(t, q, qd, f_n))
        state = res.state
        for _ in range(h_per_T):
            x, _ = model.tool_pose(q)
            J = model.kinematics(q, qd)[1]
            geo = surface.evaluate(x, J @ qd, t)
            F = geo.N[:, 0] * K_E * (geo.r[0] - R_FE)
            M, C, G = model.dynamics(q, qd, scale=ones)
            qd = qd + h * np.linalg.solve(M, res.tau - C @ qd - G - J.T @ F - f_tilde)
            q = q + h * qd
    return q, qd, state, res.diagnostics, f_n


def task_matrices(law, q):
    """^H and J_q^-T at rest at q."""
    js = law.ctrl.model.evaluate(q, np.zeros(2))
    geo = law.ctrl.surface.evaluate(js.x, np.zeros(2), 0.0)
    J_q = geo.J_r @ js.J
    J_inv = np.linalg.inv(J_q)
    return J_inv.T @ js.M @ J_inv, J_inv.T


def test_hybrid_pi_integral_removes_the_force_error_and_holds_the_disturbance():
    """Equilibrium: a_p = ^H_pp^-1 F~_p, e_p = -a_p / K_p_p, e_f = 0, K_I xi = (^H a)_f - F~_f."""
    law = build_law('hybrid_pi', STATIC)
    q, qd, state, d, _ = simulate(law, 4.0)
    assert np.abs(qd).max() < 1e-9
    H, JiT = task_matrices(law, q)
    F_tilde = JiT @ D_JOINT
    a_p = F_tilde[1] / H[1, 1]
    assert_allclose(d.e_f, 0.0, atol=ATOL_F)
    assert_allclose(d.e_p, -a_p / 1600.0, atol=ATOL_P)
    assert_allclose(20.0 * state.xi, H[0, 1] * a_p - F_tilde[0], atol=ATOL_F)
    assert abs(F_tilde[0]) > 0.1                                           # the disturbance matters


def test_hybrid_pi_without_integral_action_leaves_the_proportional_error():
    """K_I_f -> 0: e_f = ((^H a)_f - F~_f) / (1 + K_P_f)."""
    law = build_law('hybrid_pi', {**STATIC, 'hybrid_pi.K_I_f': [1e-12], 'hybrid_pi.K_P_f': [3.0]})
    q, _, _, d, _ = simulate(law, 1.5)
    H, JiT = task_matrices(law, q)
    F_tilde = JiT @ D_JOINT
    a_p = F_tilde[1] / H[1, 1]
    assert_allclose(d.e_f, (H[0, 1] * a_p - F_tilde[0]) / 4.0, atol=ATOL_F)
    assert abs(d.e_f[0]) > 0.05


def test_hybrid_pi_integrator_is_frozen_on_request_and_clamped():
    law = build_law('hybrid_pi', {**STATIC, 'hybrid_pi.integral_limit': [0.5]})
    meas = Measurement(0.0, paper_initial_q(R_FE - 0.001, 0.05, PHI), np.zeros(2), np.array([-2.0]))
    s0 = law.initial_state()
    assert_allclose(law.step(s0, meas, freeze_adaptation=True).state.xi, 0.0)
    assert_allclose(law.step(s0, meas).state.xi, law.T * 8.0)              # xi' = e_f = -2 + 10
    state = s0
    for _ in range(200):
        state = law.step(state, meas).state
    assert_allclose(20.0 * state.xi, 0.5)                                  # |K_I xi| <= limit


def test_impedance_with_a_virtual_spring_settles_at_the_series_spring_equilibrium():
    """K_a > 0: e_f = (k_e (r_f0 - r_fe) - f_nd) / (1 + k_e / K_a); r_f = r_f0 + delta exactly."""
    K_a = 2000.0
    law = build_law('impedance', {**STATIC, 'impedance.K_a': [K_a]})
    _, qd, state, d, _ = simulate(law, 3.0, f_tilde=np.zeros(2))
    r_f0 = R_FE - 0.001
    assert np.abs(qd).max() < 1e-9
    expected = (K_E * (r_f0 - R_FE) + 10.0) / (1.0 + K_E / K_a)
    assert_allclose(d.e_f, expected, atol=ATOL_F)
    assert_allclose(state.r_f0, r_f0, atol=1e-12)
    assert_allclose(d.r[0], r_f0 + state.delta[0], atol=ATOL_P)
    assert_allclose(K_a * state.delta, -d.e_f, atol=ATOL_F)


def test_pure_admittance_tracks_the_force_exactly_despite_the_disturbance():
    """K_a = 0: the admittance integrates e_f, so e_f = 0 at rest whatever f~ is."""
    law = build_law('impedance', STATIC)
    q, qd, _, d, _ = simulate(law, 3.0)
    assert np.abs(qd).max() < 1e-9
    assert_allclose(d.e_f, 0.0, atol=ATOL_F)
    H, JiT = task_matrices(law, q)
    # along the surface the PD alone holds the disturbance: ^H K_p (r - r_ref) balances F~ with
    # the normal row's offset; r_p - r_pd follows from ^H (K_p e) = -F~ with e_f = 0
    e = np.linalg.solve(H @ np.diag([2500.0, 1600.0]), -JiT @ D_JOINT)
    assert_allclose(d.e_p, e[1], atol=ATOL_P)


def test_impedance_admittance_step_is_semi_implicit_euler_and_freezes_to_zero_force_error():
    law = build_law('impedance', {**STATIC, 'impedance.K_a': [300.0]})
    meas = Measurement(0.0, paper_initial_q(R_FE - 0.001, 0.05, PHI), np.zeros(2), np.array([-4.0]))
    s1 = law.step(law.initial_state(), meas).state
    # M_a = 1, D_a = 100: delta'' = -e_f = -6 from rest; delta' = T delta'', delta = T delta'
    assert_allclose(s1.delta_dot, -6.0 * law.T)
    assert_allclose(s1.delta, -6.0 * law.T ** 2)
    s2 = law.step(s1, meas, freeze_adaptation=True).state
    dd = -100.0 * s1.delta_dot - 300.0 * s1.delta
    assert_allclose(s2.delta_dot, s1.delta_dot + law.T * dd)


def test_smooth_robust_term_meets_its_performance_bound_and_slope_cap():
    """|x| - x tanh(x / e) <= kappa e with the max attained (kappa = 0.2785), so
    s (d - h tanh(h s / eps)) <= kappa eps for |d| <= h; the slope at 0 is min(h^2/eps, g_max)."""
    e = 0.7
    x = np.linspace(-20, 20, 400001)
    gap = np.abs(x) - x * np.tanh(x / e)
    assert gap.max() <= KAPPA * e and gap.max() > 0.999 * KAPPA * e
    h, s = np.array([6.0, 3.0]), np.array([1e-7, -1e-7])
    term, eps = robust_term(h, s, np.array([0.05, 0.05]), np.array([600.0, 400.0]))
    assert_allclose(eps, [36.0 / 600.0, 0.05])                     # capped, not capped
    assert_allclose(term / s, [600.0, 9.0 / 0.05], rtol=1e-9)


def test_arc_shares_the_vsa_model_compensation_and_only_swaps_the_robust_term():
    """Same state and measurement: T_r(arc) - T_r(vsa) = (eps + delta_r) sat(s / Delta) - h tanh(h s / eps_h)."""
    law = build_law('arc', {})
    ctrl, gains = build({})
    meas = Measurement(0.7, paper_initial_q(-0.0004, 0.02, ctrl.surface.phi(0.7)[0]), np.array([0.1, -0.2]),
                       np.array([-7.0]))
    a = law.step(law.initial_state(), meas).diagnostics
    v = ctrl.step(gains, ctrl.initial_state(gains), meas).diagnostics
    assert_allclose(a.s, v.s, rtol=1e-12)
    assert_allclose(a.delta_r, v.delta_r, rtol=1e-12)
    smooth, _ = robust_term(v.delta_r, v.s, np.array([0.05, 0.05]), np.array([600.0, 400.0]))
    vsa_switch = (gains.epsilon + v.delta_r) * np.clip(v.s / gains.Delta, -1, 1)
    assert_allclose(a.T_r - v.T_r, vsa_switch - smooth, rtol=1e-9, atol=1e-9)


def test_arc_projection_keeps_the_estimate_in_its_bounds():
    law = build_law('arc', {'beta_max': [0.0021], 'Gamma': [10.0]})
    # e_f = -1 - f_nd(0.25) = 5.46 N and f_nd' < 0: the rate -Gamma f_nd' e_f pushes beta_hat up
    meas = Measurement(0.25, paper_initial_q(), np.zeros(2), np.array([-1.0]))
    state = law.initial_state()
    for _ in range(50):
        state = law.step(state, meas).state
    assert_allclose(state.beta_hat, [0.0021])
    frozen = law.step(law.initial_state(), meas, freeze_adaptation=True).state
    assert_allclose(frozen.beta_hat, [0.002])


@pytest.mark.parametrize('name', ['hybrid_pi', 'impedance', 'arc'])
def test_each_baseline_holds_the_static_contact_from_the_papers_start(name):
    law = build_law(name, STATIC)
    _, _, _, d, f_n = simulate(law, 1.0)
    assert f_n[0] < 0 and abs(d.e_f[0]) < 0.5 and not d.saturated
