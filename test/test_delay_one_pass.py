"""The compiled one-pass delay path (``DelayCompensator.fused``) equals the numpy reference.

``observe_and_predict`` with ``fast`` (answered by ``fused``: the model calls and the
horizon in vsa_controller.chain_kernel, the rest in delay_kernel) against ``observe`` then
``predict`` of a
``DelayCompensator(fast=False)`` (numpy, ``integrate_reference``) on random states: delays
0..3, one to three sub-steps, in and out of contact, with and without a previous sample and
an estimate, the paper's rotating plane, static planes of a spatial arm and a surface the
closed forms do not know; to 1e-12. Against the split fast calls (``observe`` then
``predict`` on Pinocchio's calls, the path the node took before) to 1e-12 too. The tool
pass made ahead gives the same numbers, the normal force from its placement
(``DelayCompensator.normal_force``) is ``force_from_wrench``'s bit for bit (both from the
compiled pass's placement) and the compiled errors are ``errors_at``'s. ROS-free.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_delay_fused import TOL, _Plane, assert_same_measurement, paper, random_measurement, spatial
from vsa_controller.controller import Measurement
from vsa_controller.delay import DelayCompensator, errors_at

STEPS = 80


def _inputs(rng: np.random.Generator, ctrl, i: int) -> tuple:
    n, m = ctrl.dims.n, ctrl.dims.m
    meas = random_measurement(rng, ctrl)
    if i % 6 == 0:              # out of contact: f_n + tau f_n' crosses zero within the horizon
        meas = Measurement(meas.t, meas.q, meas.qd, np.abs(meas.f_n) * (rng.random(m) - 0.5))
    d = i % 4
    sent = [3.0 * rng.standard_normal(n) for _ in range(d)]
    first = i % 7 == 0
    qd_prev = None if first else meas.qd + 0.01 * rng.standard_normal(n)
    tau_prev = None if first else 3.0 * rng.standard_normal(n)
    f_prev = None if i % 5 == 0 else meas.f_n + 3.0 * rng.standard_normal(m)
    return meas, sent, qd_prev, tau_prev, f_prev


@pytest.mark.parametrize('make, generic', [(paper, False), (spatial, False), (paper, True)],
                         ids=['rotating_plane', 'static_planes', 'generic_surface'])
@pytest.mark.parametrize('substeps', [1, 2, 3])
@pytest.mark.parametrize('ahead', [False, True], ids=['own_pass', 'tool_pass_given'])
def test_the_one_pass_path_equals_the_numpy_reference(make, generic, substeps, ahead):
    ctrl, gains = make()
    if generic:
        ctrl.surface = _Plane(ctrl.surface)
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(100 + substeps)
    fused, ref = DelayCompensator(ctrl, substeps=substeps), DelayCompensator(ctrl, substeps=substeps, fast=False)
    w_fused = w_ref = None
    moved = 0
    for i in range(STEPS):
        meas, sent, qd_prev, tau_prev, f_prev = _inputs(rng, ctrl, i)
        tool = fused.tool_pass(meas.q) if ahead else None
        pred, w_fused, x = fused.observe_and_predict(gains, meas, qd_prev, tau_prev, sent, f_prev, w_fused, state,
                                                     tool)
        w_ref = ref.observe(meas, qd_prev, tau_prev, f_prev, w_ref)
        assert_same_measurement(pred, ref.predict(gains, meas, sent, len(sent), f_prev, state, w_ref))
        if w_ref is None:
            assert w_fused is None
        else:
            np.testing.assert_allclose(w_fused, w_ref, rtol=0, atol=TOL)
        np.testing.assert_allclose(x, ctrl.model.tool_pose(meas.q)[0], rtol=0, atol=TOL)
        moved += bool(sent) and not np.array_equal(pred.q, meas.q)
    assert fused.fused_calls == STEPS, 'every call was answered by the compiled path'
    assert w_ref is not None and moved > STEPS // 2, 'the estimate and the prediction were exercised'


@pytest.mark.parametrize('make', [paper, spatial], ids=['paper_arm', 'spatial_arm'])
@pytest.mark.parametrize('substeps', [1, 2])
def test_the_one_pass_path_is_the_split_fast_calls(make, substeps):
    ctrl, gains = make()
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(200 + substeps)
    fused, split = DelayCompensator(ctrl, substeps=substeps), DelayCompensator(ctrl, substeps=substeps)
    w = None
    for i in range(STEPS):
        meas, sent, qd_prev, tau_prev, f_prev = _inputs(rng, ctrl, i)
        pred, w_fused, _x = fused.observe_and_predict(gains, meas, qd_prev, tau_prev, sent, f_prev, w, state,
                                                      fused.tool_pass(meas.q))
        w_split = split.observe(meas, qd_prev, tau_prev, f_prev, w)
        ref = split.predict(gains, meas, sent, len(sent), f_prev, state, w_split)
        assert_same_measurement(pred, ref)
        assert (w_fused is None) == (w_split is None), i
        if w_fused is not None:
            np.testing.assert_allclose(w_fused, w_split, rtol=0, atol=TOL)
        w = w_fused
    assert fused.fused_calls == STEPS and split.fused_calls == 0


def test_inputs_the_kernels_do_not_take_are_answered_by_the_general_path():
    """int vectors, a non-finite previous force or estimate, a malformed measurement: the
    general path answers (the reference's own handling), with the reference's numbers."""
    ctrl, gains = paper()
    comp, ref = DelayCompensator(ctrl), DelayCompensator(ctrl, fast=False)
    meas = Measurement(1.0, np.array([0.6, -2.0]), np.array([0.1, -0.3]), np.array([-8.0]))
    cases = [
        (Measurement(1.0, np.array([1, -2]), np.array([0, 0]), np.array([-8])), np.array([0.1, 0.2]), None),
        (meas, np.array([0.1, np.nan]), None),                     # a non-finite estimate: not used
        (meas, np.array([0.1, 0.2]), np.array([np.inf])),           # a non-finite previous force: no trend
        (Measurement(1.0, np.array([np.nan, 0.0]), np.zeros(2), np.array([-5.0])), None, None),
    ]
    for m_i, w, f_prev in cases:
        pred, w_out, _x = comp.observe_and_predict(gains, m_i, m_i.qd, np.ones(2), [np.ones(2)], f_prev, w)
        w_ref = ref.observe(m_i, m_i.qd, np.ones(2), f_prev, w)
        got, want = pred, ref.predict(gains, m_i, [np.ones(2)], 1, f_prev, None, w_ref)
        assert got.t == want.t
        for label in ('q', 'qd', 'f_n'):
            np.testing.assert_allclose(getattr(got, label), getattr(want, label), rtol=0, atol=TOL, equal_nan=True)
    assert comp.fused_calls == 0


def test_a_tool_pass_of_another_q_is_not_used():
    ctrl, gains = paper()
    comp, ref = DelayCompensator(ctrl), DelayCompensator(ctrl, fast=False)
    meas = Measurement(1.0, np.array([0.6, -2.0]), np.array([0.1, -0.3]), np.array([-8.0]))
    other = comp.tool_pass(np.array([0.1, -1.0]))
    pred, _w, x = comp.observe_and_predict(gains, meas, None, None, [np.ones(2)], np.array([-8.1]), None, None,
                                           other)
    assert_same_measurement(pred, ref.predict(gains, meas, [np.ones(2)], 1, np.array([-8.1])))
    np.testing.assert_allclose(x, ctrl.model.tool_pose(meas.q)[0], rtol=0, atol=TOL)
    assert comp.tool_pass(np.zeros(3)) is None and comp.tool_pass(np.array([1, 2])) is None
    nan = Measurement(1.0, np.array([np.nan, 0.0]), np.zeros(2), np.array([-5.0]))
    pred, w, x = comp.observe_and_predict(gains, nan, None, None, [np.ones(2)], None, None, None, comp.tool_pass(nan.q))
    assert x is None and w is None and pred.q is nan.q, 'a non-finite q is passed on, tool pass or not'
    assert comp.fused_calls == 1, 'the first call only (with its own pass)'


@pytest.mark.parametrize('make', [paper, spatial], ids=['paper_arm', 'spatial_arm'])
def test_the_force_from_the_tool_pass_placement_is_force_from_wrench(make):
    """The delay model and the fast path's kinematics model come from the same URDF
    kinematics (only the inertias differ) and one compiled placement pass: the same
    rotation, bit for bit, so the same f_n; Pinocchio's rotation to 1e-12."""
    ctrl, _gains = make()
    comp = DelayCompensator(ctrl)
    rng = np.random.default_rng(5)
    for _ in range(STEPS):
        meas = random_measurement(rng, ctrl)
        force = 20.0 * rng.standard_normal(3)
        tool = comp.tool_pass(meas.q)
        np.testing.assert_allclose(tool.R, ctrl.model.tool_pose(meas.q)[1], rtol=0, atol=TOL)
        got = comp.normal_force(tool, force, meas.t)
        assert np.array_equal(got, ctrl.force_from_wrench(meas.q, force, meas.t))
        np.testing.assert_allclose(got, ctrl.force_from_wrench_reference(meas.q, force, meas.t), rtol=0, atol=TOL)
    assert comp.normal_force(tool, [1, 2, 3], 0.0) is None
    ctrl.surface = _Plane(ctrl.surface)          # no kernel for it: the caller's force_from_wrench
    assert comp.normal_force(comp.tool_pass(meas.q), force, meas.t) is None
    ctrl.fast = False
    assert DelayCompensator(ctrl).normal_force(tool, force, meas.t) is None

@pytest.mark.parametrize('make, generic', [(paper, False), (spatial, False), (paper, True)],
                         ids=['rotating_plane', 'static_planes', 'generic_surface'])
def test_the_errors_at_the_tool_pass_are_errors_at(make, generic):
    ctrl, _gains = make()
    if generic:
        ctrl.surface = _Plane(ctrl.surface)
    comp = DelayCompensator(ctrl)
    rng = np.random.default_rng(11)
    for _ in range(STEPS):
        meas = random_measurement(rng, ctrl)
        tool = comp.tool_pass(meas.q)
        f_nd = ctrl.f_nd(meas.t)[0]
        e_p, e_f = comp.errors(tool, meas.t, meas.f_n, f_nd)
        ref_p, ref_f = errors_at(ctrl, ctrl.model.tool_pose(meas.q)[0], meas.t, meas.f_n)
        assert e_p.shape == ref_p.shape and e_f.shape == ref_f.shape
        assert np.array_equal(e_p, ref_p) and np.array_equal(e_f, ref_f)      # the same operations


def test_warm_up_runs_the_one_pass_kernel_and_counts_nothing(monkeypatch):
    """What the scripts' warm-up calls (a cold compile takes seconds): the compiled kernel
    itself, with and without a horizon, and fused_calls left as it was."""
    from vsa_controller import chain_kernel
    ctrl, gains = paper()
    comp = DelayCompensator(ctrl)
    calls = []
    kernel = chain_kernel.observe_predict

    def counted(*args):
        status = kernel(*args)
        calls.append((args[16].shape[0], status))           # (d, status)
        return status
    monkeypatch.setattr(chain_kernel, 'observe_predict', counted)
    comp.warm_up(gains)
    assert [d for d, _ in calls] == [0, 1] and all(status & 1 for _, status in calls)
    assert calls[1][1] & 4, 'the horizon was integrated'
    assert comp.fused_calls == 0
