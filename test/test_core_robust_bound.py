"""Direct tests of z_1' (21), delta_z2 (22) and delta_r (25) against independent computations.

Yao, Chan and Wang, Automatica 30(9), 1994. Along a trajectory, z' (16) by central finite
differences must equal z_1' + z_2' with z_2' = [-D_f (K_e - ^K_e) r_f'; 0] (21)-(22). With
r' = s + z, (6) under the law (23) gives

    H s' + C_r s = -K_s s - (eps + delta_r) w + d,   w = sgn(s) or sat(s / Delta),
    d = -dH z_1' - H z_2' - dC_r z - dG_r - dF_t - F~ - dL_r f_n,

so (25) claims |d| <= delta_r elementwise. Here d is measured, not assembled: the true arm
(1) (per-body inertia scales, joint friction, disturbance, Coulomb friction (35) on the
surface, spring (8)) gives q'' for the controller's tau, hence r'' and s' = r'' - z'.
Where the bound is attained (exact inertia, |K_e - ^K_e| = delta_Ke, mu = mu_max, a joint
torque aligned with a row of J_q^-T) the test checks equality.
"""
from __future__ import annotations

import numpy as np
import pytest
from core_support import paper_initial_q
from numpy.testing import assert_allclose

from vsa_controller import law
from vsa_controller.config import build
from vsa_controller.controller import ControllerState, Measurement
from vsa_controller.task_space import transform

H_FD = 1e-5
#: Central differences with step H_FD of terms of size <= ~1e2: truncation O(H_FD^2 z''') and
#: round-off O(1e-16 |z| / H_FD) are both below 1e-6; the terms compared are >= 1e-3.
ATOL_FD = 1e-5
#: Same quantities computed along two routes (inverse, products): round-off only.
RTOL_EXACT = 1e-9
K_E_TRUE = 5000.0
R_FE = 0.0008


def in_plane(**extra):
    """The paper's case 1 with gravity in the plane of motion, so delta_G is not zero, and
    effort limits far out, so that random states give the unsaturated law (23)."""
    return build({'gravity': [0.0, -9.81, 0.0], 'effort_limits': [1e4, 1e4], **extra})


def trajectory(t: float, t0: float = 0.4):
    """A smooth joint path near the paper's start (q, q' exact)."""
    q0 = paper_initial_q(-0.0005, 0.05, np.pi / 4)
    a, w = np.array([0.03, 0.04]), np.array([1.7, 2.3])
    return q0 + a * np.sin(w * (t - t0)), a * w * np.cos(w * (t - t0))


def r_f_of(ctrl, q, t):
    return ctrl.surface.evaluate(ctrl.model.tool_pose(q)[0], np.zeros(2), t).r[:1]


@pytest.mark.parametrize('mode, adaptation', [('constant', 'fixed'), ('constant', 'adaptive'),
                                              ('from_K_f', 'adaptive')])
def test_z_prime_by_finite_differences_is_z_1_prime_plus_z_2_prime(mode, adaptation):
    """z(t) of (16) along the path, with f_n = K_e (r_f - r_fe) (8) and beta_hat following its
    rate (17); (z(t+h) - z(t-h)) / 2h = z_1' + z_2', z_2' = -D_f (K_e - ^K_e) r_f' (22)."""
    ctrl, gains = in_plane(K_e_hat_mode=mode, adaptation=adaptation, beta_hat_0=[0.0004])
    t0 = 0.4
    q, qd = trajectory(t0)
    f_n = K_E_TRUE * (r_f_of(ctrl, q, t0) - R_FE)
    beta0 = gains.beta_hat_0
    d0 = ctrl.step(gains, ControllerState(beta0), Measurement(t0, q, qd, f_n)).diagnostics
    # the rate (17), computed here: -Gamma Y_1(f_nd')^T e_f, Y_1 = f_nd' (m = 1, inside the bounds)
    f_nd_dot = -5.0 * np.pi * np.sin(np.pi * t0)
    rate = -gains.Gamma[0, 0] * f_nd_dot * d0.e_f if adaptation == 'adaptive' else np.zeros(1)

    def z_at(t):
        qt, qdt = trajectory(t)
        f = K_E_TRUE * (r_f_of(ctrl, qt, t) - R_FE)
        return ctrl.step(gains, ControllerState(beta0 + (t - t0) * rate), Measurement(t, qt, qdt, f)).diagnostics.z

    z_dot = (z_at(t0 + H_FD) - z_at(t0 - H_FD)) / (2 * H_FD)
    K_e_hat = 1.0 / beta0[0] if mode == 'from_K_f' else gains.K_e_hat[0, 0]
    z_2_dot = np.array([-gains.D_f[0, 0] * (K_E_TRUE - K_e_hat) * d0.r_dot[0], 0.0])
    assert_allclose(z_dot, d0.z_1_dot + z_2_dot, atol=ATOL_FD)
    assert abs(z_2_dot[0]) > 1e-2 and abs(d0.r_dot[0]) > 1e-3      # the unknown part is exercised
    # and the bound (22) holds with the configured delta_Ke
    assert np.all(np.abs(z_2_dot) <= law.delta_z2(gains.D_f, gains.delta_Ke, d0.r_dot[:1], 2) + 1e-12)


def test_z_1_prime_with_a_known_stiffness_is_the_whole_derivative():
    ctrl, gains = in_plane(K_e_hat=[K_E_TRUE], adaptation='fixed')
    t0 = 1.3
    z = []
    for t in (t0 - H_FD, t0, t0 + H_FD):
        q, qd = trajectory(t)
        f = K_E_TRUE * (r_f_of(ctrl, q, t) - R_FE)
        z.append(ctrl.step(gains, ControllerState(gains.beta_hat_0), Measurement(t, q, qd, f)).diagnostics)
    assert_allclose((z[2].z - z[0].z) / (2 * H_FD), z[1].z_1_dot, atol=ATOL_FD)


def test_delta_z2_bounds_every_stiffness_error_and_is_attained():
    rng = np.random.default_rng(22)
    for _ in range(200):
        m = 2
        A = rng.normal(size=(m, m))
        D_f = A @ A.T + 0.1 * np.eye(m)
        delta = np.abs(rng.normal(size=(m, m))) * 1e3
        dK = rng.uniform(-1.0, 1.0, size=(m, m)) * delta
        r_f_dot = rng.normal(size=m) * 0.01
        bound = law.delta_z2(D_f, delta, r_f_dot, 3)
        assert bound.shape == (3,) and bound[2] == 0.0
        assert np.all(np.abs(D_f @ dK @ r_f_dot) <= bound[:m] * (1 + 1e-12))
    # equality: diagonal D_f, dK_ij = delta_ij sgn(r_f'_j) gives D_f dK r_f' = |D_f| delta |r_f'|
    D_f = np.diag([0.02, 0.05])
    delta = np.array([[3000.0, 500.0], [200.0, 4000.0]])
    r_f_dot = np.array([0.004, -0.007])
    dK = delta * np.sign(r_f_dot)[None, :]
    assert_allclose(np.abs(D_f @ dK @ r_f_dot), law.delta_z2(D_f, delta, r_f_dot, 2), rtol=RTOL_EXACT)


def measured_d(ctrl, gains, meas, scale, k_e, mu, f_tilde, beta_hat):
    """d of the module docstring from the true arm, and the step's diagnostics."""
    res = ctrl.step(gains, ControllerState(beta_hat), meas)
    dg = res.diagnostics
    assert not dg.fault and not dg.saturated
    q, qd, t, f_n = meas.q, meas.qd, meas.t, meas.f_n
    js = ctrl.model.evaluate(q, qd)
    geo = ctrl.surface.evaluate(js.x, js.J @ qd, t)
    M, C, G = ctrl.model.dynamics(q, qd, scale=scale)
    J_q = geo.J_r @ js.J
    J_q_dot = geo.J_r_dot @ js.J + geo.J_r @ js.J_dot
    J_q_inv = np.linalg.inv(J_q)
    H, C_r, _, _ = transform(M, C, G, J_q, J_q_dot, J_q_inv, geo.v_t, geo.v_t_dot)
    r_dot = J_q @ qd + geo.v_t
    # contact force F (8), (35): normal part and Coulomb friction along the tangent (sgn of r_p')
    F = geo.N[:, 0] * f_n[0] + geo.J_r[1] * mu * abs(f_n[0]) * np.sign(r_dot[1])
    qdd = np.linalg.solve(M, res.tau - C @ qd - G - js.J.T @ F - f_tilde)
    r_ddot = J_q @ qdd + J_q_dot @ qd + geo.v_t_dot
    z_2_dot = np.array([-gains.D_f[0, 0] * (k_e - gains.K_e_hat[0, 0]) * r_dot[0], 0.0])
    s_dot = r_ddot - (dg.z_1_dot + z_2_dot)
    w = law.switch(dg.s, gains.Delta if gains.switching == 'sat' else None)
    d = H @ s_dot + C_r @ dg.s + gains.K_s @ dg.s + (gains.epsilon + dg.delta_r) * w
    return d, dg


def random_case(ctrl, rng, t):
    phi = ctrl.surface.phi(t)[0]
    q = paper_initial_q(rng.uniform(-0.003, 0.0), rng.uniform(0.0, 0.28), phi)
    qd = rng.uniform(-1.0, 1.0, size=2)
    return Measurement(t, q, qd, np.array([rng.uniform(-20.0, -0.5)]))


@pytest.mark.parametrize('switching', ['sat', 'sgn'])
def test_true_model_error_d_lies_inside_delta_r_on_random_states(switching):
    """Truth drawn inside every bound the controller is given (10): per-body inertia within
    s_b +- rho_b, |k_e - ^k_e| <= delta_Ke, mu <= mu_max, joint friction and disturbance
    within their bounds; and the plant's own values (URDF inertia, config friction)."""
    ctrl, gains = in_plane(switching=switching)
    rng = np.random.default_rng(25)
    s, rho = ctrl.model.s, ctrl.model.rho
    ratios = []
    for i in range(60):
        t = rng.uniform(0.0, 4.0)
        meas = random_case(ctrl, rng, t)
        if i == 0:   # the plant of config/paper_case1.yaml
            scale, k_e, mu = np.ones(3), K_E_TRUE, 0.2
            f_tilde = 0.05 * meas.qd + 0.1 * np.tanh(meas.qd / 0.01) + 0.2 * np.sin(2 * np.pi * 1.5 * t)
        else:
            scale = np.clip(s + rho * rng.uniform(-1.0, 1.0, size=3), 0.0, None)
            k_e = gains.K_e_hat[0, 0] + gains.delta_Ke[0, 0] * rng.uniform(-0.09, 1.0)
            mu = gains.mu_max[0] * rng.uniform()
            f_tilde = (gains.joint_viscous_bound * rng.uniform(0, 1, 2) * meas.qd
                       + gains.joint_coulomb_bound * rng.uniform(-1, 1, 2)
                       + gains.disturbance_bound * rng.uniform(-1, 1, 2))
        beta_hat = np.array([rng.uniform(gains.beta_min[0], gains.beta_max[0])])
        d, dg = measured_d(ctrl, gains, meas, scale, k_e, mu, f_tilde, beta_hat)
        assert np.all(np.abs(d) <= dg.delta_r * (1 + 1e-9)), (i, d, dg.delta_r)
        ratios.append(np.abs(d) / dg.delta_r)
    # the bound is not loose by orders of magnitude: some states use a good part of it
    assert np.max(ratios) > 0.3


def exact_model(**extra):
    """No inertial uncertainty (the estimate is the URDF), so only chosen terms of (25) remain."""
    return in_plane(**{'inertia_scale': [1.0, 1.0, 1.0], 'inertia_uncertainty': [0.0, 0.0, 0.0], **extra})


def test_delta_r_is_attained_by_stiffness_friction_and_an_aligned_joint_torque():
    """Exact inertia: (25) reduces to |^H| delta_z2 + delta_F~ + delta_Lr |f_n|. With
    k_e = ^k_e + delta_Ke, mu = mu_max and f~_j = delta_f~_j sgn((J_q^-T)_1j) sgn(r_p') the
    tangential row of d equals delta_r; the normal row holds |H_00 z_2'| + its own |J_q^-T f~|
    <= delta_r, equality only if its signs align too."""
    ctrl, gains = exact_model(joint_viscous_bound=[0.0, 0.0])
    rng = np.random.default_rng(7)
    for _ in range(10):
        t = rng.uniform(0.0, 4.0)
        meas = random_case(ctrl, rng, t)
        js = ctrl.model.evaluate(meas.q, meas.qd)
        geo = ctrl.surface.evaluate(js.x, js.J @ meas.qd, t)
        J_q_inv_T = np.linalg.inv(geo.J_r @ js.J).T
        r_p_dot = (geo.J_r @ js.J @ meas.qd + geo.v_t)[1]
        bound_f = gains.joint_coulomb_bound + gains.disturbance_bound
        k_e = gains.K_e_hat[0, 0] + gains.delta_Ke[0, 0]
        # tangential row: the joint torque aligned with row 1 of J_q^-T, same sign as the friction term
        f_tilde = bound_f * np.sign(J_q_inv_T[1]) * np.sign(r_p_dot)
        d, dg = measured_d(ctrl, gains, meas, np.ones(3), k_e, gains.mu_max[0], f_tilde, gains.beta_hat_0)
        H_z2 = dg.delta_r - (np.abs(J_q_inv_T) @ bound_f + np.array([0.0, gains.mu_max[0] * abs(meas.f_n[0])]))
        # the z_2' part alone: H z_2' = H_:0 z_2'_0 and |z_2'_0| = delta_z2 -> (|H| delta_z2)_i exactly
        assert np.all(H_z2 >= 0)
        # d_1 = -(H z_2')_1 - (J^-T f~)_1 - mu |f_n| sgn(r_p'): the last two add up to their bounds;
        # the first has the sign of -H_10 z_2'_0, so |d_1| = delta_r_1 when it agrees as well
        rest = -(J_q_inv_T @ f_tilde)[1] - gains.mu_max[0] * abs(meas.f_n[0]) * np.sign(r_p_dot)
        assert_allclose(abs(rest), np.abs(J_q_inv_T[1]) @ bound_f + gains.mu_max[0] * abs(meas.f_n[0]),
                        rtol=RTOL_EXACT)
        assert_allclose(abs(d[1] - rest), H_z2[1], rtol=1e-7, atol=1e-9)
        if np.sign(d[1] - rest) == np.sign(rest):
            assert_allclose(abs(d[1]), dg.delta_r[1], rtol=1e-7)
        assert np.all(np.abs(d) <= dg.delta_r * (1 + 1e-9))


def test_delta_r_with_only_the_friction_term_is_attained_exactly():
    """Exact inertia and stiffness, no joint effects: delta_r = [0, mu_max |f_n|] and, with
    mu = mu_max, d = [0, -mu_max |f_n| sgn(r_p')]: (25) holds with equality."""
    ctrl, gains = exact_model(K_e_hat=[K_E_TRUE], delta_Ke=[0.0], joint_viscous_bound=[0.0, 0.0],
                              joint_coulomb_bound=[0.0, 0.0], disturbance_bound=[0.0, 0.0])
    rng = np.random.default_rng(35)
    for _ in range(10):
        meas = random_case(ctrl, rng, rng.uniform(0.0, 4.0))
        d, dg = measured_d(ctrl, gains, meas, np.ones(3), K_E_TRUE, gains.mu_max[0], np.zeros(2),
                           gains.beta_hat_0)
        assert_allclose(dg.delta_r, [0.0, gains.mu_max[0] * abs(meas.f_n[0])], atol=1e-12)
        assert_allclose(np.abs(d), dg.delta_r, rtol=1e-7, atol=1e-8)


def test_delta_r_with_only_the_stiffness_term_is_attained_in_every_row():
    """Exact inertia, no friction: delta_r = |^H| delta_z2 and with |k_e - ^k_e| = delta_Ke,
    |d| = |H z_2'| = |H_:0| |z_2'_0| = delta_r in both rows ((22) is tight, (25) is too)."""
    ctrl, gains = exact_model(mu_max=[0.0], joint_viscous_bound=[0.0, 0.0], joint_coulomb_bound=[0.0, 0.0],
                              disturbance_bound=[0.0, 0.0])
    rng = np.random.default_rng(21)
    for sign in (1.0, -0.09):     # k_e above and below ^k_e (|dK| = delta_Ke only above; below: inside)
        meas = random_case(ctrl, rng, rng.uniform(0.0, 4.0))
        k_e = gains.K_e_hat[0, 0] + sign * gains.delta_Ke[0, 0]
        d, dg = measured_d(ctrl, gains, meas, np.ones(3), k_e, 0.0, np.zeros(2), gains.beta_hat_0)
        assert_allclose(np.abs(d), abs(sign) * dg.delta_r, rtol=1e-7, atol=1e-9)
        assert np.all(dg.delta_r > 1e-3)


@pytest.mark.parametrize('body', [0, 1, 2])
def test_inertial_part_of_delta_r_bounds_one_uncertain_body_at_its_extremes(body):
    """Only one body uncertain (rho_b = 0.3, the others exact), stiffness and joints exact:
    d = -dH z_1' - dC_r z - dG_r - dF_t with dM = (lambda_b - s_b) M_b. At lambda_b = s_b +- rho_b
    |d| stays inside delta_r and reaches most of it in some state (the |J_q^-T| |M_b| |J_q^-1|
    triangle inequality is the only slack: up to 0.999, 0.88, 0.69 of it here for link1, link2, tool)."""
    rho = np.zeros(3)
    rho[body] = 0.3
    ctrl, gains = in_plane(inertia_scale=[1.0, 1.0, 1.0], inertia_uncertainty=rho.tolist(), K_e_hat=[K_E_TRUE],
                           delta_Ke=[0.0], mu_max=[0.0], joint_viscous_bound=[0.0, 0.0],
                           joint_coulomb_bound=[0.0, 0.0], disturbance_bound=[0.0, 0.0])
    rng = np.random.default_rng(100 + body)
    ratios = []
    for i in range(40):
        meas = random_case(ctrl, rng, rng.uniform(0.0, 4.0))
        scale = np.ones(3)
        scale[body] += 0.3 if i % 2 else -0.3
        d, dg = measured_d(ctrl, gains, meas, scale, K_E_TRUE, 0.0, np.zeros(2), gains.beta_hat_0)
        assert np.all(np.abs(d) <= dg.delta_r * (1 + 1e-9)), (i, d, dg.delta_r)
        ratios.append(np.abs(d) / dg.delta_r)
    assert np.max(ratios) > 0.5
