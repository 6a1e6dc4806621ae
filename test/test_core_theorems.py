"""The paper's theorems on the ideal models: Theorem 1 (the force sliding mode (14) with
(16)-(17)) and Theorem 2 (reaching in finite time, bounds (26) and (28))."""
import numpy as np
import pytest

from core_support import IdealPlant, paper_initial_q
from vsa_controller import law
from vsa_controller.adaptation import ComplianceParameterization, adaptation_rate
from vsa_controller.config import build
from vsa_controller.controller import Measurement


def integrate_force_sliding_mode(P, K_f, beta_hat0, D_f, Gamma, f_nd, f_n0, T_end, h=1e-3):
    """RK4 of K_f f_n' = z_f (14), z_f of (16), beta_hat' of (17). Returns t, e_f, V_1."""
    beta = P.beta_of(K_f)
    K_f_inv = np.linalg.inv(K_f)
    Gamma_inv = np.linalg.inv(Gamma)

    def rhs(t, y):
        f_n, b = y[:P.m], y[P.m:]
        f, f_dot, _ = f_nd(t)
        e_f = f_n - f
        Y_1 = P.Y_1(f_dot)
        z_f = Y_1 @ b + P.Y_2(f_dot) - D_f @ e_f
        return np.concatenate([K_f_inv @ z_f, adaptation_rate(Gamma, Y_1, e_f, b)])

    y = np.concatenate([f_n0, beta_hat0])
    ts, ef, V = [], [], []
    t = 0.0
    for _ in range(int(round(T_end / h)) + 1):
        e = y[:P.m] - f_nd(t)[0]
        db = beta - y[P.m:]
        ts.append(t)
        ef.append(e)
        V.append(0.5 * (e @ K_f @ e + db @ Gamma_inv @ db))
        k1 = rhs(t, y)
        k2 = rhs(t + h / 2, y + h / 2 * k1)
        k3 = rhs(t + h / 2, y + h / 2 * k2)
        k4 = rhs(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return np.array(ts), np.array(ef), np.array(V)


def cosines(offset, amp, omega):
    offset, amp, omega = map(np.asarray, (offset, amp, omega))
    return lambda t: (offset + amp * np.cos(omega * t), -amp * omega * np.sin(omega * t),
                      -amp * omega ** 2 * np.cos(omega * t))


#: V_1 may rise by RK4 round-off only; its decrease per step is ~1e-6 of V_1.
V1_RISE_TOL = 1e-12


@pytest.mark.parametrize('case', ['scalar', 'full_2x2'])
def test_theorem_1_V1_non_increasing_and_force_error_vanishes(case):
    if case == 'scalar':
        P = ComplianceParameterization.diagonal(1)
        K_f, b0 = np.array([[2e-4]]), np.array([2e-3])
        D_f, Gamma = np.array([[0.02]]), np.array([[5e-4]])
        f_nd = cosines([-10.0], [5.0], [np.pi])
        f_n0 = np.array([-3.0])
    else:
        P = ComplianceParameterization.full_symmetric(2)
        K_f = np.array([[2e-4, 5e-5], [5e-5, 3e-4]])
        b0 = np.array([2e-3, 0.0, 1e-3])
        D_f, Gamma = np.diag([0.02, 0.03]), np.diag([5e-4, 5e-4, 5e-4])
        f_nd = cosines([-10.0, -8.0], [5.0, 3.0], [np.pi, 2.3])
        f_n0 = np.array([-3.0, -9.0])
    t, e_f, V = integrate_force_sliding_mode(P, K_f, b0, D_f, Gamma, f_nd, f_n0, T_end=8.0)
    assert np.all(np.diff(V) <= V1_RISE_TOL * max(V[0], 1.0))
    # V_1' = -e_f^T D_f e_f (20): the decrease equals the integrated dissipation. The
    # trapezoid rule at h = 1 ms on the initial transient (rate D_f / K_f ~ 150 1/s) is
    # good to ~(h rate)^2 / 12 ~ 0.2 %.
    dissipation = np.trapezoid(np.einsum('ti,ij,tj->t', e_f, D_f, e_f), t)
    assert V[0] - V[-1] == pytest.approx(dissipation, rel=1e-2)
    # e_f -> 0: the last second's force error is a small fraction of the initial one
    late = np.abs(e_f[t > 7.0]).max()
    assert late < 0.05 * np.abs(e_f[0]).max()
    assert V[-1] < 0.5 * V[0]


def test_theorem_2_reaching_time_and_envelope():
    """The true arm on the paper's surface, the law (23) with sgn evaluated every H_CTRL
    (near continuous time), model errors inside the bounds, s(0) != 0."""
    H_CTRL = 2e-5
    ctrl, gains = build({'switching': 'sgn', 'sample_time': H_CTRL})
    plant = IdealPlant(ctrl, h=H_CTRL)
    q = paper_initial_q()
    js = ctrl.model.evaluate(q, np.zeros(2))
    geo = ctrl.surface.evaluate(js.x, np.zeros(2), 0.0)
    J_q = geo.J_r @ js.J
    s0 = np.array([-0.005, 0.05])           # z(0) = 0 and v_t(0) = 0, so s(0) = r'(0) = J_q q'(0)
    qd = np.linalg.solve(J_q, s0)

    # Property 1 bounds of the TRUE H over the whole task sector (conservative)
    ones = np.ones(len(ctrl.model.body_names))
    eig = []
    for phi in np.linspace(np.pi / 4, np.pi / 2, 7):
        for r_p in np.linspace(0.0, 0.28, 8):
            qq = paper_initial_q(-0.0002, r_p, phi)
            jj = ctrl.model.evaluate(qq, np.zeros(2))
            gg = ctrl.surface.evaluate(jj.x, np.zeros(2), 0.0)
            Jq = gg.J_r @ jj.J
            M = ctrl.model.dynamics(qq, np.zeros(2), scale=ones)[0]
            eig.extend(np.linalg.eigvalsh(np.linalg.inv(Jq).T @ M @ np.linalg.inv(Jq)))
    k_lo, k_hi = min(eig), max(eig)
    M0 = ctrl.model.dynamics(q, qd, scale=ones)[0]
    H0 = np.linalg.inv(J_q).T @ M0 @ np.linalg.inv(J_q)
    V_0 = 0.5 * s0 @ H0 @ s0
    lam = np.linalg.eigvalsh(gains.K_s).min()
    eps = gains.epsilon.min()
    t_r = law.reaching_time_bound(lam, eps, k_hi, V_0)

    state, t, s_norm, times = ctrl.initial_state(gains), 0.0, [], []
    while t < 1.5 * t_r:
        f_n = plant.contact(q, qd, t)[0]
        res = ctrl.step(gains, state, Measurement(t, q, qd, np.array([f_n])))
        assert not res.diagnostics.fault
        s_norm.append(np.linalg.norm(res.diagnostics.s))
        times.append(t)
        state = res.state
        q, qd, t = plant.advance(q, qd, t, res.tau, H_CTRL)
    s_norm, times = np.array(s_norm), np.array(times)
    # sgn switching at step H_CTRL leaves a chattering band of about (eps + delta_r) H_CTRL / k'
    band = 20.0 * H_CTRL / k_lo
    envelope = law.reaching_envelope(times, lam, eps, k_lo, k_hi, V_0)
    assert s_norm[0] == pytest.approx(np.linalg.norm(s0), rel=1e-9)
    assert np.all(s_norm <= envelope + band)
    reached = times[np.argmax(s_norm <= band)]
    assert s_norm.min() <= band and reached <= t_r
    assert np.all(s_norm[times >= reached] <= band)  # and it stays in the sliding band
