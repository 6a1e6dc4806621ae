"""The fast path (fast_step + the numba kernel) equals the reference path step by step.

For every gain variant (sgn / sat, adaptive / fixed / frozen, projection on / off,
sigma > 0, ^K_e constant / from ^K_f), for the paper arm (n = 2, m = 1), the spatial arm
(n = 3, m = 2, diagonal and full K_f), a permuted joint order, bodies without uncertainty
and a surface the kernel does not know: on seeded random states near the task and far
from it, every output of VSAController.step equals VSAController.step_reference to
TOL, and the fast path answered the step itself exactly when the reference did not
fault. The fault paths (singular J_q, non-finite or misshapen input, non-finite torque)
give the reference's own hold, flag and reason.

How equal: each output array agrees to TOL relative to its own size (assert_allclose
with rtol = TOL and atol = TOL max(1, max |reference|)): a component that is small
because large terms cancel (tau_raw = J_q^T T_r, s = r' - z) carries the rounding of
those terms in either path. Rounding grows with the condition number kappa of J_q (the
step inverts it), so the random states keep kappa <= KAPPA_MAX (far states are drawn
anywhere in joint space, with any speed, force, time and estimate, and redrawn only
inside that neighbourhood of a singularity); the ill-conditioned states between
KAPPA_MAX and the singularity test agree to TOL_PER_KAPPA * kappa.
"""
from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from core_support import IdealPlant, paper_initial_q
from numpy.testing import assert_allclose
from test_core_spatial import params as spatial_params

from vsa_controller.config import build
from vsa_controller.controller import ControllerState, Measurement, StepResult
from vsa_controller.fast_step import pack_gains

#: Fast vs reference, relative and absolute: the kernel sums in another order than numpy
#: (and inverts by Gauss-Jordan, not LAPACK), so results differ by rounding only.
TOL = 1e-12
KAPPA_MAX = 100.0
TOL_PER_KAPPA = 1e-13   # measured: below 6e-15 kappa over 2000 states with kappa in [10, 1e4]
STATES = 150            # random states per (case, variant, near/far)
ARRAYS = ('e_p', 'e_f', 's', 'z', 'z_1_dot', 'delta_r', 'r', 'r_dot', 'T_r', 'tau_raw', 'K_f_hat')

VARIANTS = {
    'paper': {},
    'sgn': {'switching': 'sgn'},
    'fixed': {'adaptation': 'fixed'},
    'no_projection': {'projection': False},
    'sigma': {'sigma': 2.0},
    'K_e_from_K_f': {'K_e_hat_mode': 'from_K_f'},
    'sgn_sigma_no_projection_from_K_f': {'switching': 'sgn', 'sigma': 0.5, 'projection': False,
                                         'K_e_hat_mode': 'from_K_f'},
}


def assert_close(actual, desired, tol: float, name: str) -> None:
    """Equal to tol relative to the size of the reference array (module docstring)."""
    assert np.shape(actual) == np.shape(desired), name
    scale = max(1.0, float(np.max(np.abs(desired), initial=0.0)))
    assert_allclose(actual, desired, rtol=tol, atol=tol * scale, equal_nan=True, err_msg=name)


def assert_same(fast: StepResult, ref: StepResult, tol: float = TOL) -> None:
    assert_close(fast.tau, ref.tau, tol, 'tau')
    assert_close(fast.state.beta_hat, ref.state.beta_hat, tol, 'beta_hat')
    a, b = fast.diagnostics, ref.diagnostics
    for name in ARRAYS:
        assert_close(getattr(a, name), getattr(b, name), tol, name)
    assert (a.saturated, a.contact_lost, a.fault, a.fault_reason) == (b.saturated, b.contact_lost, b.fault,
                                                                      b.fault_reason)
    assert_close(a.sigma_min, b.sigma_min, tol, 'sigma_min')


def kappa(ctrl, meas: Measurement) -> float:
    """Condition number of J_q = J_r J at the state (inf where it is not finite)."""
    x, J, _, _ = ctrl.model.kinematics(meas.q, meas.qd)
    J_q = ctrl.surface.evaluate(x, J @ meas.qd, meas.t).J_r @ J
    return float(np.linalg.cond(J_q)) if np.all(np.isfinite(J_q)) else np.inf


def check(ctrl, gains, meas: Measurement, beta: np.ndarray, freeze: bool, tol: float = TOL) -> bool:
    """One state through both paths; returns whether the reference faulted."""
    fast = ctrl.fast_path()
    before = fast.fallbacks
    state = ControllerState(beta_hat=beta)
    got = ctrl.step(gains, state, meas, freeze_adaptation=freeze)
    ref = ctrl.step_reference(gains, state, meas, freeze_adaptation=freeze)
    assert_same(got, ref, tol)
    # the kernel answered every step the reference answers, and no fault itself
    assert fast.fallbacks - before == (1 if ref.diagnostics.fault else 0)
    return ref.diagnostics.fault


def random_beta(rng, gains, far: bool) -> np.ndarray:
    lo, hi = gains.beta_min, gains.beta_max
    beta = rng.uniform(lo, hi)
    if far:      # outside the projection box too
        beta = rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo))
    pick = rng.random(beta.shape)
    return np.where(pick < 0.1, lo, np.where(pick > 0.9, hi, beta))    # on the bounds: projection's cases


def conditioned(draw):
    """A state generator that redraws the states with kappa(J_q) > KAPPA_MAX."""
    def states(ctrl, rng, far: bool):
        count = 0
        while count < STATES:
            meas = draw(ctrl, rng, far)
            if kappa(ctrl, meas) <= KAPPA_MAX:
                count += 1
                yield meas
    return states


@conditioned
def paper_states(ctrl, rng, far: bool) -> Measurement:
    if far:
        t = rng.uniform(0.0, 20.0)
        return Measurement(t, rng.uniform(-np.pi, np.pi, 2), 3.0 * rng.standard_normal(2),
                           rng.uniform(-60.0, 10.0, 1))
    t = rng.uniform(0.0, 4.0)
    phi = getattr(ctrl.surface, 'inner', ctrl.surface).phi(t)[0]
    q = paper_initial_q(rng.uniform(-0.002, 0.001), rng.uniform(-0.05, 0.3), phi) + 1e-3 * rng.standard_normal(2)
    return Measurement(t, q, 0.2 * rng.standard_normal(2), ctrl.f_nd(t)[0] + rng.standard_normal(1))


def spatial_q0(ctrl) -> np.ndarray:
    """On the edge of the two planes, pressing slightly (Newton on x(q))."""
    model, S = ctrl.model, ctrl.surface
    x_goal = S.origin + np.linalg.solve(S.J_r, np.array([-0.0005, -0.0005, 0.0]))
    q = np.array([0.0, 0.6, -1.2])
    for _ in range(30):
        q = q + np.linalg.solve(model.kinematics(q, np.zeros(3))[1], x_goal - model.tool_pose(q)[0])
    return q


@conditioned
def spatial_states(ctrl, rng, far: bool) -> Measurement:
    if far:
        t = rng.uniform(0.0, 20.0)
        return Measurement(t, rng.uniform(-np.pi, np.pi, 3), 3.0 * rng.standard_normal(3),
                           rng.uniform(-60.0, 10.0, 2))
    t = rng.uniform(0.0, 4.0)
    q = spatial_q0(ctrl) + 0.02 * rng.standard_normal(3)
    return Measurement(t, q, 0.2 * rng.standard_normal(3), ctrl.f_nd(t)[0] + rng.standard_normal(2))


def run_cases(ctrl, gains, states, seed: int, far: bool) -> None:
    rng = np.random.default_rng(seed)
    faults = 0
    for i, meas in enumerate(states(ctrl, rng, far)):
        faults += check(ctrl, gains, meas, random_beta(rng, gains, far), freeze=bool(i % 4 == 3))
    assert faults < STATES // 5      # the states exercise the kernel, not mostly the fault path


@pytest.mark.parametrize('far', [False, True], ids=['near', 'far'])
@pytest.mark.parametrize('variant', list(VARIANTS), ids=list(VARIANTS))
def test_paper_arm_fast_equals_reference(variant, far):
    ctrl, gains = build(VARIANTS[variant])
    run_cases(ctrl, gains, paper_states, seed=2 * list(VARIANTS).index(variant) + far, far=far)


@pytest.mark.parametrize('far', [False, True], ids=['near', 'far'])
@pytest.mark.parametrize('variant', ['paper', 'sgn', 'fixed', 'K_e_from_K_f', 'sgn_sigma_no_projection_from_K_f'])
@pytest.mark.parametrize('kind', ['diagonal', 'full'])
def test_spatial_arm_fast_equals_reference(kind, variant, far):
    p = spatial_params(kind)
    p.update(VARIANTS[variant])
    if kind == 'full':   # a coupled compliance estimate: off-diagonal beta and K_f0 = 0
        p['beta_hat_0'] = [0.002, 0.0005, 0.002]
    ctrl, gains = build(p)
    run_cases(ctrl, gains, spatial_states, seed=17 + len(variant) + 100 * far, far=far)


@pytest.mark.parametrize('over', [
    {'joints': ['joint2', 'joint1']},                                          # Pinocchio order != ours
    {'inertia_scale': [0.8, 0.9, 0.0], 'inertia_uncertainty': [0.3, 0.0, 1.0]},  # one body in the certain rest
    {'inertia_scale': [0.9, 1.1, 0.5], 'inertia_uncertainty': [0.0, 0.0, 0.0]},  # no uncertain body at all
    {'effort_limits': [5.0, 3.0]},
], ids=['permuted', 'one_certain_body', 'all_certain', 'effort_limits'])
def test_model_layouts_fast_equal_reference(over):
    ctrl, gains = build(over)
    if over.get('joints') == ['joint2', 'joint1']:
        def states(c, rng, far):
            for meas in paper_states(c, rng, far):
                yield dataclasses.replace(meas, q=meas.q[::-1].copy(), qd=meas.qd[::-1].copy())
    else:
        states = paper_states
    for far in (False, True):
        run_cases(ctrl, gains, states, seed=5 + far, far=far)


class Wrapped:
    """A surface the kernel does not know (the fast path asks its evaluate every step)."""

    def __init__(self, inner) -> None:
        self.inner, self.m, self.d = inner, inner.m, inner.d

    def evaluate(self, x, x_dot, t):
        return self.inner.evaluate(x, x_dot, t)


def test_any_surface_fast_equals_reference():
    ctrl, gains = build({})
    wrapped = dataclasses.replace(ctrl, surface=Wrapped(ctrl.surface))
    for far in (False, True):
        run_cases(wrapped, gains, paper_states, seed=11 + far, far=far)
    q = paper_initial_q()
    assert_allclose(wrapped.force_from_wrench(q, np.array([1.0, -7.0, 0.3]), 0.2),
                    ctrl.force_from_wrench_reference(q, np.array([1.0, -7.0, 0.3]), 0.2), rtol=TOL, atol=TOL)


@pytest.mark.parametrize('variant', ['paper', 'sgn_sigma_no_projection_from_K_f'])
def test_ill_conditioned_states_agree_to_rounding_times_kappa(variant):
    """Near the elbow singularities (q_2 near 0 or pi), kappa(J_q) from KAPPA_MAX up to
    the singularity test: both paths answer, equal to TOL_PER_KAPPA * kappa."""
    ctrl, gains = build(VARIANTS[variant])
    rng = np.random.default_rng(23)
    answered = 0
    for i in range(STATES):
        q_2 = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-3.5, -2.0)
        q = np.array([rng.uniform(-np.pi, np.pi), q_2 if i % 2 else np.pi - q_2])
        meas = Measurement(rng.uniform(0.0, 20.0), q, 3.0 * rng.standard_normal(2), rng.uniform(-60.0, 10.0, 1))
        k = kappa(ctrl, meas)
        if k > KAPPA_MAX:       # (the better conditioned ones are the other tests' states)
            answered += not check(ctrl, gains, meas, random_beta(rng, gains, True), freeze=False,
                                  tol=TOL_PER_KAPPA * k)
    assert answered > STATES // 2


@pytest.mark.parametrize('q, qd, f_n', [
    ([np.nan, -2.1], [0.0, 0.0], [-5.0]),
    ([0.67, -2.1], [np.inf, 0.0], [-5.0]),
    ([0.67, -2.1], [0.0, 0.0], [np.nan]),
    ([0.67], [0.0, 0.0], [-5.0]),
    ([0.67, -2.1], [0.0, 0.0], [-5.0, 1.0]),
    ([0.67, 0.0], [0.0, 0.0], [-5.0]),        # elbow straight: J_q singular
    ([0.67, 1e-6], [0.3, 0.0], [-5.0]),       # sigma_min below SIGMA_MIN_SINGULAR
], ids=['nan_q', 'inf_qd', 'nan_f_n', 'short_q', 'long_f_n', 'singular', 'near_singular'])
def test_fault_paths_are_the_reference_hold(q, qd, f_n):
    ctrl, gains = build({})
    meas = Measurement(0.1, np.array(q), np.array(qd), np.array(f_n))
    assert check(ctrl, gains, meas, gains.beta_hat_0.copy(), freeze=False)


@pytest.mark.filterwarnings('ignore:overflow:RuntimeWarning', 'ignore:invalid value:RuntimeWarning')
def test_non_finite_torque_is_the_reference_fault():
    import dataclasses
    ctrl, gains = build({})
    # beyond what make_gains accepts (|gain| <= 1e9), set directly: the step must still fault
    gains = dataclasses.replace(gains, K_s=np.diag([1e308, 1e308]))
    meas = Measurement(0.5, paper_initial_q(), np.array([50.0, -50.0]), np.array([-5.0]))
    assert check(ctrl, gains, meas, gains.beta_hat_0.copy(), freeze=False)


def test_force_from_wrench_and_hold_torque_equal_reference():
    rng = np.random.default_rng(3)
    for ctrl, _ in (build({}), build(spatial_params('full')), build({'joints': ['joint2', 'joint1']})):
        n = ctrl.dims.n
        for _ in range(100):
            q, qd = rng.uniform(-np.pi, np.pi, n), 3.0 * rng.standard_normal(n)
            F, t, damping = 20.0 * rng.standard_normal(3), rng.uniform(0.0, 10.0), rng.uniform(0.0, 5.0)
            assert_allclose(ctrl.force_from_wrench(q, F, t), ctrl.force_from_wrench_reference(q, F, t),
                            rtol=TOL, atol=TOL)
            assert_allclose(ctrl.hold_torque(q, qd, damping), ctrl.hold_torque_reference(q, qd, damping),
                            rtol=TOL, atol=TOL)
        assert ctrl.fast_path().fallbacks == 0
        bad = np.array([np.nan, np.inf, -np.inf][:n])            # nan -> 0, +-inf -> the limits
        assert_allclose(ctrl.hold_torque(np.zeros(n), bad, 1.0), ctrl.hold_torque_reference(np.zeros(n), bad, 1.0),
                        rtol=TOL, atol=TOL)


def test_closed_loop_states_fast_equals_reference():
    """Along a closed loop on the ideal plant driven by the fast path (its own outputs
    as the next state), each step equals the reference from the same input."""
    ctrl, gains = build({})
    plant = IdealPlant(ctrl)
    q, qd, t, state = paper_initial_q(), np.zeros(2), 0.0, ctrl.initial_state(gains)
    for _ in range(200):
        f_n = np.array([plant.contact(q, qd, t)[0]])
        meas = Measurement(t, q, qd, f_n)
        res = ctrl.step(gains, state, meas)
        assert_same(res, ctrl.step_reference(gains, state, meas))
        state = res.state
        q, qd, t = plant.advance(q, qd, t, res.tau, ctrl.T)
    assert ctrl.fast_path().fallbacks == 0


def test_a_pickled_controller_rebuilds_its_fast_path():
    """(e.g. sent to a Monte Carlo worker) the work data is not pickled, the copy builds its own."""
    ctrl, gains = build({})
    meas = Measurement(0.3, paper_initial_q(), np.array([0.05, -0.1]), np.array([-6.0]))
    a = ctrl.step(gains, ctrl.initial_state(gains), meas)
    copy = pickle.loads(pickle.dumps(ctrl))
    b = copy.step(gains, copy.initial_state(gains), meas)
    assert copy.fast_path() is not ctrl.fast_path() and copy.fast_path().fallbacks == 0
    np.testing.assert_array_equal(a.tau, b.tau)


def test_a_changed_controller_field_reaches_the_fast_path():
    ctrl, gains = build({})
    meas = Measurement(0.5, paper_initial_q(), np.array([1.0, -1.0]), np.array([-5.0]))
    ctrl.step(gains, ctrl.initial_state(gains), meas)
    ctrl.effort_limits = np.array([5.0, 3.0])
    assert check(ctrl, gains, meas, gains.beta_hat_0.copy(), freeze=False) is False
    assert np.all(np.abs(ctrl.step(gains, ctrl.initial_state(gains), meas).tau) <= [5.0, 3.0])


@pytest.mark.parametrize('kind', ['paper', 'spatial_full'])
def test_warm_up_builds_every_kernel_for_the_controllers_sizes(kind):
    ctrl, gains = build({}) if kind == 'paper' else build(spatial_params('full'))
    ctrl.warm_up()
    fast = ctrl.fast_path()
    assert fast.n_gains == pack_gains(gains).size and fast.fallbacks == 0


def test_fast_off_is_the_reference():
    ctrl, gains = build({})
    slow = dataclasses.replace(ctrl, fast=False)
    meas = Measurement(0.3, paper_initial_q(), np.array([0.05, -0.1]), np.array([-6.0]))
    a = slow.step(gains, slow.initial_state(gains), meas)
    b = ctrl.step_reference(gains, ctrl.initial_state(gains), meas)
    assert slow.fast_path() is None
    np.testing.assert_array_equal(a.tau, b.tau)
