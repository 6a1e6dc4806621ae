"""Delay compensation (vsa_controller.delay): the prediction against a closed-form arm and
the plant's physics, the loop's characteristic roots of the module docstring, and the
paper's case 1 with its own Delta = [0.01, 0.015] under 0, 1, 2 periods of command delay
and under a delay jittering between 1 and 2 periods. ROS-free (vsa_tools.fast_run). The
uncompensated contrast (two periods lose contact) is test/test_delay_margin.py."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from core_support import closed_form_dynamics, paper_initial_q, two_link_params

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.controller import Measurement
from vsa_controller.delay import (
    DELAY_PARAMS,
    DelayCompensator,
    check_loop_delay,
    estimated_pinocchio_model,
)
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.task_space import ModelErrorBounds, task_space
from vsa_tools.fast_run import jittered_delays, load_params, run_scenario

CASE1 = 'config/paper_case1.yaml'
DURATION = 2.0
SETTLE = 0.05
"""Contact may be flagged lost only in the first 0.05 s (none is in practice)."""


def controller(**overrides):
    p = load_params(CASE1)['vsa_controller']
    core = {k: v for k, v in p.items() if k in set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)}
    return build({**core, **overrides})


def rms_truth_e_f(rec) -> float:
    """rms of the true f_n - f_nd(t) [N] (independent of what the controller predicted)."""
    f_nd = -10.0 + 5.0 * np.cos(np.pi * rec['t'])
    return float(np.sqrt(np.mean((rec['truth_f_n'] - f_nd) ** 2)))


# --- the prediction model -------------------------------------------------------------

def test_prediction_model_is_the_estimate_or_the_upper_bound():
    ctrl, _ = controller()
    rng = np.random.default_rng(3)
    model = ctrl.model
    for scale in (model.s, model.s + model.rho):
        est, perm, _ = estimated_pinocchio_model(model, scale)
        data = est.createData()
        for _ in range(5):
            q, qd = rng.normal(size=2), rng.normal(size=2)
            M, C, G = model.dynamics(q, qd, scale=scale)
            M_pin = pin.crba(est, data, q[perm])
            M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
            np.testing.assert_allclose(M_pin, M, rtol=0, atol=1e-12)
            np.testing.assert_allclose(pin.nonLinearEffects(est, data, q[perm], qd[perm]), C @ qd + G,
                                       rtol=0, atol=1e-12)


def test_free_arm_prediction_against_the_closed_form():
    """A free arm (f_n = 0) with in-plane gravity, the model exact (scales 1, no uncertainty):
    the prediction against the closed-form two-link dynamics integrated by RK4 with 1000
    steps per period. Constant-acceleration sub-steps of h leave |dq'| <= (d T) (h / 2) j
    and |dq| <= (d T)^2 (h / 2) j with j = max |q^(3)| (from the reference), doubled."""
    g = np.array([0.0, -9.81])
    ctrl, gains = controller(inertia_scale=[1.0, 1.0, 1.0], inertia_uncertainty=[0.0, 0.0, 0.0],
                             gravity=[0.0, -9.81, 0.0])
    comp = DelayCompensator(ctrl, substeps=2, disturbance_gain=0.0)
    p = two_link_params()
    q0, qd0 = paper_initial_q(r_f=0.05), np.array([0.4, -0.7])
    T, h_ref = ctrl.T, ctrl.T / 1000

    def f(x, tau):
        M, C, G = closed_form_dynamics(p, x[:2], x[2:], g)
        return np.r_[x[2:], np.linalg.solve(M, tau - C @ x[2:] - G)]

    for d in (1, 2):
        sent = [np.array([1.5, -0.8]), np.array([-0.5, 0.9])][:d]
        x, jerk = np.r_[q0, qd0], 0.0
        for tau in sent:
            qdd = []                                   # within one period (tau jumps between periods)
            for _ in range(1000):
                k1 = f(x, tau)
                k2 = f(x + 0.5 * h_ref * k1, tau)
                k3 = f(x + 0.5 * h_ref * k2, tau)
                k4 = f(x + h_ref * k3, tau)
                x = x + h_ref / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                qdd.append(k1[2:])
            jerk = max(jerk, np.abs(np.diff(np.array(qdd), axis=0) / h_ref).max())
        pred = comp.predict(gains, Measurement(0.0, q0, qd0, np.zeros(1)), sent, d)
        h = T / comp.substeps
        tol_qd, tol_q = 2 * d * T * h / 2 * jerk, 2 * (d * T) ** 2 * h / 2 * jerk
        np.testing.assert_allclose(pred.qd, x[2:], rtol=0, atol=tol_qd)
        np.testing.assert_allclose(pred.q, x[:2], rtol=0, atol=tol_q)
        hold_qd = np.abs(qd0 - x[2:]).max()
        assert tol_qd < 0.01 * hold_qd, (tol_qd, hold_qd)        # the tolerance is far tighter than "no change"
        assert pred.t == pytest.approx(d * T)


@pytest.fixture(scope='module')
def exact_plant_run():
    """Case 1 on a plant the model knows exactly (no joint or surface friction, no
    disturbance; controller inertia = the URDF's): the recording and the controller."""
    plant = {'joint_viscous_friction': [0.0, 0.0], 'joint_coulomb_friction': [0.0, 0.0],
             'disturbance': {'amplitude': [0.0, 0.0]}, 'surface': {'mu': 0.0}}
    exact = {'inertia_scale': [1.0, 1.0, 1.0], 'inertia_uncertainty': [0.0, 0.0, 0.0]}
    rec = run_scenario(CASE1, 1.0, {'vsa_plant_sim': plant, 'vsa_controller': exact})
    return rec, controller(**exact)


def test_prediction_against_the_plant_physics(exact_plant_run):
    """Over each of 1 and 2 periods along a closed-loop run in contact (PyBullet, K = 5
    physics steps per period, the analytic contact (8)): both integrators are first order
    in their step, so |dq'| <= (d T)(h_pred + h_plant)/2 j + (d T) |M^-1 J^T N| |df|
    + (d T) |M^-1| r with df <= (d T)^2 max|f_n''| / 2 the force trend's error, j = max |q^(3)|
    and f_n'' from the recording (finite differences) and r the largest one-period residual
    of (1) with the URDF model in the recording itself (Bullet's multibody departs from it
    by about 1e-3 N m), the bound doubled."""
    rec, (ctrl, gains) = exact_plant_run
    comp = DelayCompensator(ctrl, substeps=2, disturbance_gain=0.0)
    t, q, qd, f_n, tau = rec['t'], rec['q'], rec['qd'], rec['f_n'], rec['tau']
    T = ctrl.T
    resid = 0.0
    for k in range(40, len(t) - 1):
        qm, vm = 0.5 * (q[k] + q[k + 1]), 0.5 * (qd[k] + qd[k + 1])
        M, C, G = ctrl.model.dynamics(qm, vm)
        x, J = ctrl.model.kinematics(qm, vm)[:2]
        N = ctrl.surface.evaluate(x, J @ vm, t[k] + T / 2).N
        F = N @ (0.5 * (f_n[k] + f_n[k + 1]))
        resid = max(resid, np.abs(M @ (qd[k + 1] - qd[k]) / T + C @ vm + G - tau[k] + J.T @ F).max())
    assert resid < 5e-3                                      # small against torques of a few N m
    qdd = np.diff(qd, axis=0) / T
    jerk = np.abs(np.diff(qdd, axis=0) / T)[40:].max()       # after the start-up transient
    f_dd = np.abs(np.diff(f_n[:, 0], 2) / T ** 2)[40:].max()
    for d in (1, 2):
        errs, holds, bounds = [], [], []
        for k in range(40, len(t) - d, 7):
            pred = comp.predict(gains, Measurement(t[k], q[k], qd[k], f_n[k]), list(tau[k:k + d]), d, f_n[k - 1])
            M = ctrl.model.dynamics(q[k], qd[k])[0]
            x, J = ctrl.model.kinematics(q[k], qd[k])[:2]
            N = ctrl.surface.evaluate(x, J @ qd[k], t[k]).N
            gain_f = np.abs(np.linalg.solve(M, J.T @ N)).max()
            df = (d * T) ** 2 * f_dd / 2
            bounds.append(2 * (d * T * (T / 2 + T / 5) / 2 * jerk + d * T * gain_f * df
                               + d * T * np.abs(np.linalg.inv(M)).sum(axis=1).max() * resid))
            errs.append(np.abs(pred.qd - qd[k + d]).max())
            holds.append(np.abs(qd[k] - qd[k + d]).max())
            assert abs(pred.f_n[0] - f_n[k + d, 0]) <= 2 * df + 1e-9
        assert np.all(np.array(errs) <= np.array(bounds)), max(e / b for e, b in zip(errs, bounds))
        assert np.median(errs) < 0.2 * np.median(holds)


def test_prediction_arguments():
    ctrl, gains = controller()
    comp = DelayCompensator(ctrl)
    meas = Measurement(0.1, paper_initial_q(), np.zeros(2), np.array([-10.0]))
    assert comp.predict(gains, meas, [], 0) is meas
    with pytest.raises(ValueError, match='^sent:'):
        comp.predict(gains, meas, [np.zeros(2)], 2)
    for bad in (-1, 1.5, True, 'one', 21):
        with pytest.raises(ValueError, match='^loop_delay:'):
            check_loop_delay(bad)
    assert check_loop_delay(2.0) == 2 and DELAY_PARAMS['loop_delay'][0] == 0
    for bad in ({'substeps': 0}, {'inertia': 'light'}, {'disturbance_gain': 1.5}):
        with pytest.raises(ValueError, match=f'^{next(iter(bad))}:'):
            DelayCompensator(ctrl, **bad)
    with pytest.raises(ValueError, match='^sent:'):
        comp.predict(gains, meas, [np.zeros(3)], 1)
    for garbage in (Measurement(0.1, np.array([np.nan, 0.0]), np.zeros(2), np.array([-10.0])),
                    Measurement(0.1, np.zeros(3), np.zeros(2), np.array([-10.0])),
                    Measurement(0.1, np.zeros(2), np.array([np.inf, 1.0]), np.array([np.nan]))):
        res = comp.step(gains, ctrl.initial_state(gains), garbage, [np.zeros(2)])
        assert res.diagnostics.fault and np.all(np.isfinite(res.tau))
        w = comp.observe(garbage, np.zeros(2), np.zeros(2), None, np.ones(2))
        np.testing.assert_array_equal(w, np.ones(2))                  # the old estimate kept
    # without f_n_prev the force trend is ^K_e r_f' (21)
    moving = Measurement(0.1, paper_initial_q(), np.array([0.3, -0.2]), np.array([-10.0]))
    x, J = ctrl.model.kinematics(moving.q, moving.qd)[:2]
    geo = ctrl.surface.evaluate(x, J @ moving.qd, 0.1)
    r_f_dot = (geo.J_r @ J @ moving.qd + geo.v_t)[0]
    pred = comp.predict(gains, moving, [np.zeros(2)], 1)
    assert pred.f_n[0] == pytest.approx(-10.0 + ctrl.T * 500.0 * r_f_dot, rel=1e-12)


# --- the loop's roots (module docstring) ----------------------------------------------

def _spectral_radius(A: np.ndarray, A_hat: np.ndarray | None, d: int) -> float:
    """The in-layer loop s_{k+1} = s_k - A u_{k-d}, u = s (uncompensated, A_hat None) or
    u_k = s^_k = s_k - A_hat (s^_{k-1} + ... + s^_{k-d}) (compensated), as one linear map of
    X_k = [s_k, u_{k-1}, ..., u_{k-d}]; its spectral radius."""
    n = A.shape[0]
    Id, Z = np.eye(n), np.zeros((n, n))
    u_row = [Id] + ([-A_hat] * d if A_hat is not None else [Z] * d)      # u_k from X_k
    s_next = [Id] + [Z] * (d - 1) + [-A] if d else [Id - A]
    if d == 0:
        return float(np.abs(np.linalg.eigvals(Id - A)).max())
    rows = [s_next, u_row] + [[Z] * (i + 1) + [Id] + [Z] * (d - i - 1) for i in range(d - 1)]
    return float(np.abs(np.linalg.eigvals(np.block(rows))).max())


def test_roots_of_the_in_layer_loop_along_case_1():
    """A = T H^-1 K_L with the true H (scales 1), A_hat with the prediction's: along the
    paper's case 1 the uncompensated loop holds d = 1 and not d = 2 (the delay margin);
    compensated with the upper-bound inertia it holds d = 1, 2, 3 everywhere, while the
    controller's own light estimate would break d = 1 (why the prediction uses M_u)."""
    ctrl, gains = controller()
    true, _ = controller(inertia_scale=[1.0, 1.0, 1.0])
    upper, _ = controller(inertia_scale=list(ctrl.model.s + ctrl.model.rho))
    rec = run_scenario(CASE1, 1.0)
    bounds = ModelErrorBounds(gains.joint_viscous_bound, gains.joint_coulomb_bound, gains.disturbance_bound,
                              gains.mu_max)
    worst: dict[str, float] = {}
    for k in range(0, len(rec), 25):
        t, q, qd = rec['t'][k], rec['q'][k], rec['qd'][k]
        K_L = gains.K_s + np.diag((gains.epsilon + rec['delta_r'][k]) / gains.Delta)
        A = {}
        for name, c in (('true', true), ('upper', upper), ('estimate', ctrl)):
            js = c.model.evaluate(q, qd)
            H = task_space(js, c.surface.evaluate(js.x, js.J @ qd, t), qd, bounds).H
            A[name] = ctrl.T * np.linalg.solve(H, K_L)
        cases = {'plain d=0': (None, 0), 'plain d=1': (None, 1), 'plain d=2': (None, 2),
                 'upper d=1': ('upper', 1), 'upper d=2': ('upper', 2), 'upper d=3': ('upper', 3),
                 'estimate d=1': ('estimate', 1)}
        for label, (model, d) in cases.items():
            rho = _spectral_radius(A['true'], None if model is None else A[model], d)
            worst[label] = max(worst.get(label, 0.0), rho)
    for label in ('plain d=0', 'plain d=1', 'upper d=1', 'upper d=2', 'upper d=3'):
        assert worst[label] < 1.0, (label, worst)
    assert worst['plain d=2'] > 1.0 and worst['estimate d=1'] > 1.0, worst


# --- closed loop: the paper's Delta with delay ------------------------------------------

@pytest.fixture(scope='module')
def delay_runs():
    runs = {d: run_scenario(CASE1, DURATION, {'vsa_controller': {'loop_delay': d}}, command_delay=d)
            for d in (0, 1, 2)}
    steps = len(runs[0])
    runs['jitter'] = run_scenario(CASE1, DURATION, {'vsa_controller': {'loop_delay': 1}},
                                  command_delay=jittered_delays(steps, (1, 2), seed=7))
    return runs


def test_loop_delay_0_is_the_papers_law(delay_runs):
    plain = run_scenario(CASE1, 0.25)
    off = run_scenario(CASE1, 0.25, {'vsa_controller': {'loop_delay': 0}})
    np.testing.assert_array_equal(plain['tau'], off['tau'])
    np.testing.assert_array_equal(delay_runs[0]['tau'][:len(plain)], plain['tau'])


@pytest.mark.parametrize('delay', [1, 2, 'jitter'])
def test_the_papers_delta_holds_with_compensated_delay(delay_runs, delay):
    rec, ref = delay_runs[delay], delay_runs[0]
    late = rec['t'] > SETTLE
    assert not rec['contact_lost'][late].any() and np.all(rec['truth_f_n'] < 0)
    assert not rec['saturated'].any()
    assert rms_truth_e_f(rec) <= 1.5 * rms_truth_e_f(ref), (rms_truth_e_f(rec), rms_truth_e_f(ref))
    assert np.abs(rec['e_p']).max() <= 1.5 * np.abs(ref['e_p']).max()
    if delay == 'jitter':
        applied = rec['cmd_delay'][rec['t'] > 0.01]
        assert set(np.unique(applied)) == {1, 2}          # both delays really occurred
    else:
        assert np.all(rec['cmd_delay'][delay:] == delay)


def test_recorded_errors_are_at_the_measurement(delay_runs):
    rec = delay_runs[2]
    f_nd = -10.0 + 5.0 * np.cos(np.pi * rec['t'])
    np.testing.assert_allclose(rec['e_f'][:, 0], rec['f_n'][:, 0] - f_nd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec['e_p'][:, 0], rec['truth_r_p'] - 0.14 * (1 - np.cos(0.5 * np.pi * rec['t'])),
                               rtol=0, atol=1e-6)


def test_spatial_arm_in_any_joint_order_against_the_robot_model():
    """n = 3, m = 2 (the spatial arm of test_core_spatial on a floor and a wall), joints
    listed out of the URDF's order, in contact with a force trend: the prediction against
    RK4 (200 steps per period) of (1) written with RobotModel.dynamics at the upper scales
    s + rho for M and C, the estimate's ^G, and F = N f_n(t) (the same linear trend)."""
    from test_core_spatial import params
    p = params('diagonal')
    p['joints'] = ['elbow', 'yaw', 'shoulder']
    ctrl, gains = build(p)
    comp = DelayCompensator(ctrl, substeps=2, disturbance_gain=0.0)
    model = ctrl.model
    upper = model.s + model.rho
    q0 = np.array([-1.2, 0.1, 0.5])                     # elbow, yaw, shoulder
    qd0 = np.array([0.3, -0.2, 0.4])
    f_n, f_prev = np.array([-10.0, -8.0]), np.array([-10.05, -7.9])
    rate = (f_n - f_prev) / ctrl.T
    sent = [np.array([1.0, -0.5, 2.0]), np.array([-1.0, 0.7, 1.5])]
    t0 = 0.2

    def f(x, tau, t):
        q, qd = x[:3], x[3:]
        M, C, _ = model.dynamics(q, qd, scale=upper)
        G = model.dynamics(q, np.zeros(3))[2]
        xs, J = model.kinematics(q, qd)[:2]
        N = ctrl.surface.evaluate(xs, J @ qd, t).N
        F = N @ np.minimum(f_n + (t - t0) * rate, 0.0)
        return np.r_[qd, np.linalg.solve(M, tau - C @ qd - G - J.T @ F)]

    x, t, h = np.r_[q0, qd0], t0, ctrl.T / 200
    for tau in sent:
        for _ in range(200):
            k1 = f(x, tau, t)
            k2 = f(x + 0.5 * h * k1, tau, t + 0.5 * h)
            k3 = f(x + 0.5 * h * k2, tau, t + 0.5 * h)
            k4 = f(x + h * k3, tau, t + h)
            x, t = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
    pred = comp.predict(gains, Measurement(t0, q0, qd0, f_n), sent, 2, f_prev)
    change = np.abs(x[3:] - qd0).max()
    np.testing.assert_allclose(pred.qd, x[3:], rtol=0, atol=0.02 * change)     # first order in T/2
    np.testing.assert_allclose(pred.q, x[:3], rtol=0, atol=0.02 * np.abs(x[:3] - q0).max())
    np.testing.assert_allclose(pred.f_n, f_n + 2 * ctrl.T * rate, rtol=0, atol=1e-12)


# --- the delay each command will really have (the realtime node's delay_measured) ----------

def test_a_known_constant_delay_is_the_fixed_loop_delay():
    steps = round(0.5 / 0.0025)
    for d in (1, 2):
        fixed = run_scenario(CASE1, 0.5, {'vsa_controller': {'loop_delay': d}}, command_delay=d)
        known = run_scenario(CASE1, 0.5, {'vsa_controller': {'loop_delay': d}}, command_delay=[d] * steps,
                             delay_known=True)
        np.testing.assert_array_equal(known['tau'], fixed['tau'])


@pytest.mark.parametrize('choices', [(1, 2, 3), (2, 3)])
def test_the_papers_delta_holds_under_jitter_when_each_delay_is_known(delay_runs, choices):
    """Delays jittering over 1-3 periods (a loop that sometimes wakes late): predicting each
    step over its own command's delay keeps the delay-free loop; a fixed loop_delay of 1 is
    wrong whenever the delay is not 1, and with 2 or 3 it loses contact."""
    ref = delay_runs[0]
    delays = jittered_delays(len(ref), choices, seed=7)
    known = run_scenario(CASE1, DURATION, {'vsa_controller': {'loop_delay': 1}}, command_delay=delays,
                         delay_known=True)
    assert np.all(known['truth_f_n'] < 0) and not known['saturated'].any()
    assert rms_truth_e_f(known) <= 1.5 * rms_truth_e_f(ref), (rms_truth_e_f(known), rms_truth_e_f(ref))
    assert set(np.unique(known['cmd_delay'][known['t'] > 0.01])) == set(choices)
    if choices == (2, 3):
        fixed = run_scenario(CASE1, DURATION, {'vsa_controller': {'loop_delay': 1}}, command_delay=delays)
        assert np.any(fixed['truth_f_n'] >= 0) and rms_truth_e_f(fixed) > 10 * rms_truth_e_f(known)


def test_with_sensor_noise_a_known_jittering_delay_keeps_contact():
    noisy = {'vsa_plant_sim': {'noise': {'qd_std': 0.002, 'force_std': 0.1}}, 'vsa_controller': {'loop_delay': 1}}
    delays = jittered_delays(round(DURATION / 0.0025), (1, 2), seed=7)
    known = run_scenario(CASE1, DURATION, noisy, command_delay=delays, delay_known=True)
    fixed = run_scenario(CASE1, DURATION, noisy, command_delay=delays)
    late = known['t'] > SETTLE
    assert np.all(known['truth_f_n'][late] < 0)
    assert rms_truth_e_f(known) < 0.25 * rms_truth_e_f(fixed), (rms_truth_e_f(known), rms_truth_e_f(fixed))
