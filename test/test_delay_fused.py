"""The controller node's one-pass delay path equals the two calls it replaces.

``DelayCompensator.observe_and_predict`` against ``observe`` then ``predict`` (random
states, delays 0..3, one and two sub-steps, with and without a previous sample), and
``errors_at`` against ``measured_errors`` (the paper's rotating plane, static planes of a
spatial arm, and a surface the closed forms do not know), to 1e-12. ROS-free.
"""
from __future__ import annotations

import numpy as np
import pytest

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.controller import Measurement
from vsa_controller.delay import DelayCompensator, errors_at, measured_errors, trajectory_value
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.surfaces import RotatingPlane
from vsa_tools.fast_run import load_params

from test_core_spatial import params as spatial_params

TOL = 1e-12
STEPS = 60


def paper() -> tuple:
    p = load_params('config/paper_case1.yaml')['vsa_controller']
    return build({k: v for k, v in p.items() if k in set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)})


def spatial() -> tuple:
    """The three-joint arm pressing into a floor and a wall (test_core_spatial's set-up),
    with non-zero joint friction and disturbance bounds."""
    return build({**spatial_params('diagonal'), 'joint_viscous_bound': [0.1] * 3,
                  'joint_coulomb_bound': [0.2] * 3, 'disturbance_bound': [0.3] * 3})


def random_measurement(rng: np.random.Generator, ctrl) -> Measurement:
    n, m = ctrl.dims.n, ctrl.dims.m
    q0 = np.array([0.67, -2.1]) if n == 2 else np.array([0.1, 0.6, -1.2])
    return Measurement(float(rng.uniform(0.0, 4.0)), q0 + 0.2 * rng.standard_normal(n), rng.standard_normal(n),
                       -np.abs(10.0 * rng.standard_normal(m)))


def assert_same_measurement(a: Measurement, b: Measurement) -> None:
    assert abs(a.t - b.t) <= TOL
    for label in ('q', 'qd', 'f_n'):
        np.testing.assert_allclose(getattr(a, label), getattr(b, label), rtol=0, atol=TOL, err_msg=label)


@pytest.mark.parametrize('make', [paper, spatial], ids=['paper_arm', 'spatial_arm'])
@pytest.mark.parametrize('substeps', [1, 2])
def test_observe_and_predict_equals_observe_then_predict(make, substeps):
    ctrl, gains = make()
    state = ctrl.initial_state(gains)
    n, m = ctrl.dims.n, ctrl.dims.m
    rng = np.random.default_rng(substeps)
    fused, split = DelayCompensator(ctrl, substeps=substeps), DelayCompensator(ctrl, substeps=substeps)
    w_fused = w_split = None
    for i in range(STEPS):
        meas = random_measurement(rng, ctrl)
        d = i % 4
        sent = [3.0 * rng.standard_normal(n) for _ in range(d)]
        first = i % 7 == 0             # no previous sample: nothing to observe
        qd_prev = None if first else meas.qd + 0.01 * rng.standard_normal(n)
        tau_prev = None if first else 3.0 * rng.standard_normal(n)
        f_prev = None if i % 5 == 0 else meas.f_n + 0.1 * rng.standard_normal(m)
        pred, w_fused, x = fused.observe_and_predict(gains, meas, qd_prev, tau_prev, sent, f_prev, w_fused, state)
        w_split = split.observe(meas, qd_prev, tau_prev, f_prev, w_split)
        ref = split.predict(gains, meas, sent, d, f_prev, state, w_split)
        assert_same_measurement(pred, ref)
        if w_split is None:
            assert w_fused is None
        else:
            np.testing.assert_allclose(w_fused, w_split, rtol=0, atol=TOL)
        np.testing.assert_allclose(x, ctrl.model.tool_pose(meas.q)[0], rtol=0, atol=TOL)
    assert w_split is not None, 'the estimate was exercised'


def test_a_malformed_measurement_is_passed_on_as_predict_does():
    ctrl, gains = paper()
    comp = DelayCompensator(ctrl)
    bad = Measurement(1.0, np.array([np.nan, 0.0]), np.zeros(2), np.array([-5.0]))
    w = np.array([0.1, -0.2])
    pred, w_out, x = comp.observe_and_predict(gains, bad, np.zeros(2), np.zeros(2), [np.zeros(2)], None, w)
    ref = comp.predict(gains, bad, [np.zeros(2)], 1)
    assert x is None and w_out is w
    assert pred.t == ref.t and pred.q is bad.q
    with pytest.raises(ValueError, match='sent'):
        comp.observe_and_predict(gains, bad, None, None, [np.zeros(3)], None, None)


class _Plane:
    """The paper's plane behind the generic Surface protocol (no closed form for it in errors_at)."""

    def __init__(self, plane: RotatingPlane) -> None:
        self.plane, self.m, self.d = plane, plane.m, plane.d

    def evaluate(self, x, x_dot, t):
        return self.plane.evaluate(x, x_dot, t)


@pytest.mark.parametrize('make, generic', [(paper, False), (spatial, False), (paper, True)],
                         ids=['rotating_plane', 'static_planes', 'generic_surface'])
def test_errors_at_the_tool_position_equal_measured_errors(make, generic):
    ctrl, _gains = make()
    if generic:
        ctrl.surface = _Plane(ctrl.surface)
    rng = np.random.default_rng(7)
    for _ in range(STEPS):
        meas = random_measurement(rng, ctrl)
        x = ctrl.model.tool_pose(meas.q)[0]
        e_p, e_f = errors_at(ctrl, x, meas.t, meas.f_n)
        ref_p, ref_f = measured_errors(ctrl, meas)
        assert e_p.shape == ref_p.shape and e_f.shape == ref_f.shape
        np.testing.assert_allclose(e_p, ref_p, rtol=0, atol=TOL)
        np.testing.assert_allclose(e_f, ref_f, rtol=0, atol=TOL)


def test_trajectory_value_is_the_trajectorys_own_first_output():
    ctrl, _gains = spatial()
    for t in np.random.default_rng(3).uniform(0.0, 10.0, 50):
        assert np.array_equal(trajectory_value(ctrl.f_nd, t), ctrl.f_nd(t)[0])
        assert np.array_equal(trajectory_value(ctrl.r_pd, t), ctrl.r_pd(t)[0])


@pytest.mark.parametrize('make', [paper, spatial], ids=['paper_arm', 'spatial_arm'])
@pytest.mark.parametrize('substeps', [1, 2, 3])
def test_the_compiled_sub_steps_equal_the_numpy_reference(make, substeps):
    """DelayCompensator(fast=True) integrates with delay_kernel; fast=False is the reference."""
    ctrl, gains = make()
    n, m = ctrl.dims.n, ctrl.dims.m
    rng = np.random.default_rng(10 + substeps)
    fast, ref = DelayCompensator(ctrl, substeps=substeps), DelayCompensator(ctrl, substeps=substeps, fast=False)
    for i in range(STEPS):
        meas = random_measurement(rng, ctrl)
        if i % 6 == 0:          # out of contact: f_n + tau f_n' crosses zero within the horizon
            meas = Measurement(meas.t, meas.q, meas.qd, np.abs(meas.f_n) * (rng.random(m) - 0.5))
        d = 1 + i % 3
        sent = [3.0 * rng.standard_normal(n) for _ in range(d)]
        f_prev = meas.f_n + 3.0 * rng.standard_normal(m)
        w = None if i % 4 == 0 else 0.5 * rng.standard_normal(n)
        got = fast.predict(gains, meas, sent, d, f_prev, None, w)
        assert_same_measurement(got, ref.predict(gains, meas, sent, d, f_prev, None, w))
        assert not np.array_equal(got.q, meas.q), 'predicted ahead'
