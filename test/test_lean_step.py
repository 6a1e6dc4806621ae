"""The node's lean law calls (vsa_controller.lean_step) give the public path's numbers bit for bit.

``LeanStep.measure``, ``step`` and ``predicted_step`` against the calls the node made before
(``VSAController.force_from_wrench``, or ``DelayCompensator.tool_pass``, ``normal_force``
and ``errors``; ``VSAController.step``; ``DelayCompensator.observe_and_predict`` then
``VSAController.step``) on random states of the paper's arm (rotating plane) and the
spatial arm (static planes): delays 1..3, with and without a previous sample and an
estimate, adaptation frozen and not, in and out of contact. Equal bit for bit (the same
kernels on the same arrays, so 1e-12 holds a fortiori). Where a call would not answer it
returns None (the node then takes the public path): no previous force, arrays the kernels
are not compiled for, a non-finite measurement, a fault of the step, a controller whose
fields changed, and ``build`` refuses controllers the calls do not cover.

``LeanStep.answer`` (the whole law call in one compiled function, vsa_controller.lean_kernel)
against measure, plausibility.adaptation_allowed and step / predicted_step: the same
numbers bit for bit, the same veto of (17)'s adaptation (stale, too old, out of contact, a
non-finite force), with and without the predictor, at d = 0 (the predictor's arm measures)
and d = 1..3; None where those calls would not answer. ROS-free.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_delay_fused import _Plane, paper, random_measurement, spatial
from vsa_controller.controller import Measurement
from vsa_controller.delay import DelayCompensator
from vsa_controller.lean_step import LeanStep
from vsa_controller.plausibility import adaptation_allowed

STEPS = 60
FIELDS = [f.name for f in dataclasses.fields(__import__('vsa_controller.controller', fromlist=['Diagnostics'])
                                             .Diagnostics)]


def assert_same_result(a, b) -> None:
    assert np.array_equal(a.tau, b.tau), (a.tau, b.tau)
    assert np.array_equal(a.state.beta_hat, b.state.beta_hat)
    for name in FIELDS:
        x, y = getattr(a.diagnostics, name), getattr(b.diagnostics, name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert x == y or (x != x and y != y), name


def _wrench(rng: np.random.Generator) -> np.ndarray:
    return np.array([2.0, -10.0, 1.0]) + 3.0 * rng.standard_normal(3)


@pytest.mark.parametrize('make', [paper, spatial], ids=['rotating_plane', 'static_planes'])
def test_measure_and_step_without_prediction_equal_the_public_calls(make):
    ctrl, gains = make()
    lean = LeanStep.build(ctrl, None)
    assert lean is not None
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(5)
    for i in range(STEPS):
        meas, F = random_measurement(rng, ctrl), _wrench(rng)
        got = lean.measure(meas.q, F, meas.t, ctrl.f_nd(meas.t)[0])
        assert np.array_equal(got.f_n, ctrl.force_from_wrench(meas.q, F, meas.t))
        assert got.e_p is None and got.e_f is None
        freeze = bool(i % 3 == 0)
        ref = ctrl.step(gains, state, meas, freeze_adaptation=freeze)
        res = lean.step(gains, state, meas.q, meas.qd, meas.t, meas.f_n, freeze)
        assert_same_result(res, ref)
        state = ref.state


@pytest.mark.parametrize('make', [paper, spatial], ids=['rotating_plane', 'static_planes'])
def test_measure_and_predicted_step_equal_the_public_calls(make):
    ctrl, gains = make()
    comp = DelayCompensator(ctrl)
    lean = LeanStep.build(ctrl, comp)
    assert lean is not None
    n, m = ctrl.dims.n, ctrl.dims.m
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(6)
    w_pub = w_lean = None
    answered = 0
    for i in range(STEPS):
        meas, F = random_measurement(rng, ctrl), _wrench(rng)
        f_nd = ctrl.f_nd(meas.t)[0]
        tool = comp.tool_pass(meas.q)
        f_n = comp.normal_force(tool, F, meas.t)
        got = lean.measure(meas.q, F, meas.t, f_nd)
        assert np.array_equal(got.f_n, f_n)
        e_p, e_f = comp.errors(tool, meas.t, f_n, f_nd)
        assert np.array_equal(got.e_p, e_p) and np.array_equal(got.e_f, e_f)
        if i % 5 == 1:          # out of contact
            f_n = np.abs(f_n) + 1.0
        meas = Measurement(meas.t, meas.q, meas.qd, f_n)
        d = 1 + i % 3
        sent = [3.0 * rng.standard_normal(n) for _ in range(d)]
        first = i % 7 == 0
        qd_prev = None if first else meas.qd + 0.01 * rng.standard_normal(n)
        tau_prev = None if first else 3.0 * rng.standard_normal(n)
        f_prev = f_n + rng.standard_normal(m)
        freeze = bool(i % 4 == 0)
        if i % 11 == 0:
            w_pub = w_lean = None
        pred, w_pub, _ = comp.observe_and_predict(gains, meas, qd_prev, tau_prev, sent, f_prev, w_pub, state, tool)
        ref = ctrl.step(gains, state, pred, freeze_adaptation=freeze)
        out = lean.predicted_step(gains, state, meas.q, meas.qd, meas.t, f_n, freeze, sent, qd_prev, tau_prev,
                                  f_prev, w_lean)
        assert out is not None
        res, w_lean = out
        assert_same_result(res, ref)
        assert (w_lean is None and w_pub is None) or np.array_equal(w_lean, w_pub)
        answered += 1
        state = ref.state
    assert answered == STEPS


def test_calls_that_would_not_answer_return_none():
    ctrl, gains = paper()
    comp = DelayCompensator(ctrl)
    lean = LeanStep.build(ctrl, comp)
    n = ctrl.dims.n
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(7)
    meas = random_measurement(rng, ctrl)
    f_n, sent = meas.f_n, [np.zeros(n)]

    def predicted(**change):
        args = dict(q=meas.q, qd=meas.qd, f_n=f_n, sent=sent, qd_prev=meas.qd, tau_prev=np.zeros(n),
                    f_prev=f_n, w_hat=None)
        args.update(change)
        return lean.predicted_step(gains, state, args['q'], args['qd'], meas.t, args['f_n'], False, args['sent'],
                                   args['qd_prev'], args['tau_prev'], args['f_prev'], args['w_hat'])

    assert predicted() is not None
    assert predicted(f_prev=None) is None                           # the force trend from the stiffness
    assert predicted(sent=[]) is None                               # no horizon: the plain step
    strided = np.repeat(meas.q, 2)[::2]                             # not C-contiguous: never compiled for
    assert not strided.flags.c_contiguous
    assert predicted(q=strided) is None
    assert predicted(qd=meas.qd.astype(np.float32)) is None
    assert predicted(w_hat=np.zeros(n + 1)) is None
    assert predicted(q=np.array([np.nan, 0.0])) is None             # the kernel refuses it: public path
    assert lean.measure(strided, np.zeros(3), 0.0, f_n) is None
    assert lean.measure(meas.q, [0.0, 0.0, 0.0], 0.0, f_n) is None
    assert lean.step(gains, state, meas.q, meas.qd, meas.t, f_n.astype(np.float32), False) is None
    # a fault of the step (J_q singular: the arm stretched out) is left to the reference path
    stretched = np.zeros(n)
    assert ctrl.step(gains, state, Measurement(0.0, stretched, np.zeros(n), f_n)).diagnostics.fault
    assert lean.step(gains, state, stretched, np.zeros(n), 0.0, f_n, False) is None
    # a field assigned to the controller rebuilds its fast path: the calls stop answering
    assert lean.current()
    ctrl.effort_limits = ctrl.effort_limits.copy()
    assert not lean.current()
    assert lean.step(gains, state, meas.q, meas.qd, meas.t, f_n, False) is None
    assert predicted() is None
    assert lean.measure(meas.q, np.zeros(3), 0.0, f_n) is None
    assert LeanStep.build(ctrl, DelayCompensator(ctrl)).current()


def test_build_refuses_what_the_calls_do_not_cover():
    ctrl, gains = paper()
    assert LeanStep.build(dataclasses.replace(ctrl, fast=False), None) is None
    generic, _ = paper()
    generic.surface = _Plane(generic.surface)                       # no closed forms for it
    assert LeanStep.build(generic, None) is None
    assert LeanStep.build(generic, DelayCompensator(generic)) is None
    other, _ = paper()
    assert LeanStep.build(ctrl, DelayCompensator(other)) is None    # a predictor of another controller


def _veto_case(i: int, rng: np.random.Generator) -> tuple[bool, bool, float]:
    """stale, age_ok and contact_threshold [N] for step i: each way of freezing (17) and none."""
    return bool(i % 5 == 3), bool(i % 7 != 4), float(rng.choice([0.0, 0.5, 30.0]))


def _expected_frozen(ctrl, f_n, t, stale, age_ok, threshold) -> bool:
    """The node's veto: stale, or adaptation_allowed's on a trusted wrench whose age is fine
    (age 0) or beyond gate.wrench_max_age (an age of 1 s)."""
    limits = __import__('types').SimpleNamespace(wrench_max_age=0.5)
    return stale or not adaptation_allowed(limits, None, t - (0.0 if age_ok else 1.0), t, f_n, threshold)


@pytest.mark.parametrize('make', [paper, spatial], ids=['rotating_plane', 'static_planes'])
@pytest.mark.parametrize('predictor', [False, True], ids=['no_predictor', 'predictor'])
def test_answer_equals_measure_veto_and_step(make, predictor):
    """d = 0 (the lockstep call; with the predictor built, its arm measures): answer against
    measure, the veto and step."""
    ctrl, gains = make()
    lean = LeanStep.build(ctrl, DelayCompensator(ctrl) if predictor else None)
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(8)
    frozen_seen = set()
    for i in range(STEPS):
        meas, F = random_measurement(rng, ctrl), _wrench(rng)
        if i % 6 == 2:
            F = -F                                      # pulling: out of contact
        f_nd = ctrl.f_nd(meas.t)[0]
        stale, age_ok, threshold = _veto_case(i, rng)
        got = lean.answer(gains, state, meas.q, meas.qd, F, meas.t, f_nd, stale, age_ok, threshold)
        ref_m = lean.measure(meas.q, F, meas.t, f_nd)
        frozen = _expected_frozen(ctrl, ref_m.f_n, meas.t, stale, age_ok, threshold)
        ref = lean.step(gains, state, meas.q, meas.qd, meas.t, ref_m.f_n, frozen)
        assert got is not None and ref is not None
        assert np.array_equal(got.f_n, ref_m.f_n)
        assert got.frozen == frozen
        frozen_seen.add(frozen)
        assert_same_result(lean.result(got), ref)
        assert np.array_equal(got.tau, ref.tau) and np.array_equal(got.beta_hat, ref.state.beta_hat)
        assert np.array_equal(got.e_p, ref.diagnostics.e_p) and np.array_equal(got.e_f, ref.diagnostics.e_f)
        assert got.w_hat is None
        state = ref.state
    assert frozen_seen == {False, True}


@pytest.mark.parametrize('make', [paper, spatial], ids=['rotating_plane', 'static_planes'])
def test_predicted_answer_equals_measure_veto_and_predicted_step(make):
    ctrl, gains = make()
    comp = DelayCompensator(ctrl)
    lean = LeanStep.build(ctrl, comp)
    n, m = ctrl.dims.n, ctrl.dims.m
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(9)
    w = None
    for i in range(STEPS):
        meas, F = random_measurement(rng, ctrl), _wrench(rng)
        if i % 6 == 2:
            F = -F
        f_nd = ctrl.f_nd(meas.t)[0]
        stale, age_ok, threshold = _veto_case(i, rng)
        d = 1 + i % 3
        sent = [3.0 * rng.standard_normal(n) for _ in range(d)]
        first = i % 7 == 0
        qd_prev = None if first else meas.qd + 0.01 * rng.standard_normal(n)
        tau_prev = None if first else 3.0 * rng.standard_normal(n)
        f_prev = -np.abs(10.0 * rng.standard_normal(m))
        if i % 11 == 0:
            w = None
        got = lean.answer(gains, state, meas.q, meas.qd, F, meas.t, f_nd, stale, age_ok, threshold, sent, qd_prev,
                          tau_prev, f_prev, w)
        ref_m = lean.measure(meas.q, F, meas.t, f_nd)
        frozen = _expected_frozen(ctrl, ref_m.f_n, meas.t, stale, age_ok, threshold)
        ref = lean.predicted_step(gains, state, meas.q, meas.qd, meas.t, ref_m.f_n, frozen, sent, qd_prev, tau_prev,
                                  f_prev, w)
        assert got is not None and ref is not None
        res, w_ref = ref
        assert np.array_equal(got.f_n, ref_m.f_n)
        assert np.array_equal(got.e_p, ref_m.e_p) and np.array_equal(got.e_f, ref_m.e_f)
        assert got.frozen == frozen
        assert_same_result(lean.result(got), res)
        assert np.array_equal(got.tau, res.tau) and np.array_equal(got.beta_hat, res.state.beta_hat)
        assert (got.w_hat is None and w_ref is None) or np.array_equal(got.w_hat, w_ref)
        w = w_ref
        state = res.state


def test_answer_returns_none_where_the_calls_would_not_answer():
    ctrl, gains = paper()
    lean = LeanStep.build(ctrl, DelayCompensator(ctrl))
    n, m = ctrl.dims.n, ctrl.dims.m
    state = ctrl.initial_state(gains)
    meas = random_measurement(np.random.default_rng(10), ctrl)
    F, f_nd = np.array([0.0, -10.0, 0.0]), ctrl.f_nd(meas.t)[0]

    def call(q=meas.q, force=F, sent=(np.zeros(n),), f_prev=np.full(m, -5.0), w_hat=None):
        return lean.answer(gains, state, q, meas.qd, force, meas.t, f_nd, False, True, 0.5, list(sent),
                           meas.qd, np.zeros(n), f_prev, w_hat)

    assert call() is not None and call(sent=()) is not None
    assert call(f_prev=None) is None                                # the force trend from the stiffness
    assert call(force=[0.0, -10.0, 0.0]) is None                    # not an ndarray: never compiled for
    assert call(w_hat=np.zeros(n + 1)) is None
    assert call(q=np.array([np.nan, 0.0])) is None                  # the prediction refuses it
    assert call(q=np.array([np.nan, 0.0]), sent=()) is None         # the step refuses it
    assert call(q=np.zeros(n), sent=()) is None                     # a fault of the step (J_q singular)
    ctrl.effort_limits = ctrl.effort_limits.copy()                  # the fast path rebuilt: stale calls
    assert call() is None and call(sent=()) is None


def test_warm_up_compiles_both_calls_and_changes_nothing():
    from vsa_controller import lean_kernel as LK
    ctrl, gains = paper()
    comp = DelayCompensator(ctrl)
    comp._f_rate[:] = 3.0
    LeanStep.warm_up(ctrl, gains, comp)
    assert LK.answer.signatures and LK.predicted_answer.signatures
    assert np.all(comp._f_rate == 3.0)
    lean = LeanStep.build(ctrl, comp)
    lean.warm(gains)
    assert (lean.answered, lean.whole) == (0, 0)


def test_quiet_is_supervise_finding_nothing_holding():
    """LeanStep.quiet against supervise on input_from_step of the same step's records, for
    answers of both calls with limits, layers, flags, delays and NaNs either side of every
    condition: quiet exactly when supervise's next state has no timer running and no trip,
    and then that state is quiet_state(t)."""
    import math

    from vsa_controller.supervisor import initial_supervisor_state, input_from_step, make_limits, quiet_state, supervise
    ctrl, gains = paper()
    lean = LeanStep.build(ctrl, DelayCompensator(ctrl))
    n, m = ctrl.dims.n, ctrl.dims.m
    state = ctrl.initial_state(gains)
    rng = np.random.default_rng(11)
    outcomes = {True: 0, False: 0}
    for i in range(300):
        meas, F = random_measurement(rng, ctrl), _wrench(rng)
        f_nd = ctrl.f_nd(meas.t)[0] * rng.choice([1.0, -1.0])
        sent = [3.0 * rng.standard_normal(n)] if i % 2 else None
        got = lean.answer(gains, state, meas.q, meas.qd, F, meas.t, ctrl.f_nd(meas.t)[0], False, True, 0.5, sent,
                          meas.qd, np.zeros(n), np.full(m, -5.0), None)
        assert got is not None
        out = got.out.copy()
        out[lean._flags_at:lean._flags_at + 2] = 0.0                # (random states mostly saturate)
        if i % 9 == 4:
            out[lean._s_at + i % n] = np.nan                        # NaN: never outside the layer
        if i % 13 == 6:
            out[lean._flags_at + i % 2] = 1.0                       # saturated / contact lost
        e_p = got.e_p.copy()
        if i % 11 == 5:
            e_p[:] = np.nan
        scale = rng.choice([1e-4, 1e-2, 1.0, 1e3, 1e3, 1e3])
        limits = make_limits({'max_e_p': scale * 0.01, 'max_f_n': scale * 100.0, 'max_e_f': scale * 20.0,
                              'max_s': min(scale, 100.0), 'max_delay': float(rng.choice([0.0, 1.0, 5.0]))})
        Delta = gains.Delta * rng.choice([1.0, 1e4]) if i % 3 else None
        if i % 5 == 2:                                              # s just inside or just outside the bound
            bound = np.full(n, limits.max_s) if Delta is None else Delta
            out[lean._s_at:lean._s_at + n] = bound * rng.choice([-1.5, -0.5, 0.5, 1.5], n)
        ans = got._replace(out=out, e_p=e_p)
        diag = lean.result(ans).diagnostics
        stale, delay = bool(i % 4 == 1), float(rng.choice([0.0, 1.0, 2.0, 7.0]))
        expected = supervise(limits, initial_supervisor_state(),
                             input_from_step(meas.t, diag, ans.f_n, f_nd, Delta, stale, e_p=ans.e_p, e_f=ans.e_f,
                                             delay=delay))
        nothing = not expected.tripped and all(math.isnan(x) for x in expected._since)
        assert lean.quiet(ans, f_nd, stale, delay, Delta, limits) == nothing, i
        if nothing:
            q_state = quiet_state(meas.t)
            assert (q_state.tripped, q_state.reason, q_state._t_last) == (False, '', expected._t_last)
            assert math.isnan(expected.trip_time) and math.isnan(q_state.trip_time)
        outcomes[nothing] += 1
    assert min(outcomes.values()) > 50, outcomes
    assert not lean.quiet(got, f_nd, False, 0.0, gains.Delta.astype(np.float32), make_limits())   # supervise judges it
