"""Plausibility gates (vsa_controller.plausibility): property tests with hypothesis.

Valid samples drawn inside the limits pass; every class of implausible sample is refused
with a reason naming the field; the limits come from the URDF (read here with xml, apart
from Pinocchio)."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_controller.plausibility import (
    GATE_TABLE,
    GateLimits,
    adaptation_allowed,
    adaptation_veto,
    check_joint_state,
    check_stamp,
    check_wrench,
    make_gate_limits,
)
from vsa_shared.paths import SOURCE_ROOT

URDF = SOURCE_ROOT / 'urdf' / 'two_link_arm.urdf'
JOINTS = ('joint1', 'joint2')
LIMITS = make_gate_limits({}, str(URDF), JOINTS)
N = len(JOINTS)
fast = settings(max_examples=300, deadline=None)


def urdf_limit(joint: str, attr: str) -> float:
    el = ET.parse(URDF).getroot().find(f"joint[@name='{joint}']/limit")
    return float(el.get(attr))


def test_limits_are_the_urdfs_and_the_table_defaults():
    for i, j in enumerate(JOINTS):
        assert LIMITS.q_min[i] == urdf_limit(j, 'lower')
        assert LIMITS.q_max[i] == urdf_limit(j, 'upper')
        assert LIMITS.qd_max[i] == urdf_limit(j, 'velocity')
    for spec in GATE_TABLE:
        assert getattr(LIMITS, spec.name[len('gate.'):]) == spec.default


def test_make_gate_limits_refuses_bad_values_naming_them():
    for values, field in (({'gate.force_range': -1.0}, 'gate.force_range'),
                          ({'gate.stamp_past': math.inf}, 'gate.stamp_past'),
                          ({'gate.stamp_future': 1e300}, 'gate.stamp_future'),
                          ({'gate.velocity_factor': True}, 'gate.velocity_factor'),
                          ({'gate.max_consecutive_rejects': 2.5}, 'gate.max_consecutive_rejects'),
                          ({'gate.nope': 1.0}, 'gate.nope')):
        with pytest.raises(ValueError, match=field.replace('.', r'\.')):
            make_gate_limits(values, str(URDF), JOINTS)
    assert make_gate_limits({'gate.force_range': 50}, str(URDF), JOINTS).force_range == 50.0  # int for double


# --- joint states ------------------------------------------------------------------------
def inside(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False)


valid_q = st.tuples(*[inside(LIMITS.q_min[i] - LIMITS.position_margin, LIMITS.q_max[i] + LIMITS.position_margin)
                      for i in range(N)])
valid_qd = st.tuples(*[inside(-LIMITS.velocity_factor * LIMITS.qd_max[i], LIMITS.velocity_factor * LIMITS.qd_max[i])
                       for i in range(N)])


@fast
@given(valid_q, valid_qd)
def test_valid_joint_states_pass(q, qd):
    assert check_joint_state(LIMITS, q, qd) is None


absurd = st.one_of(st.floats(allow_nan=False, allow_infinity=False).filter(lambda x: abs(x) > 20.0),
                   st.sampled_from([1e20, -1e20, 1e300, -1e300]))


@fast
@given(valid_q, valid_qd, st.integers(0, N - 1), absurd)
def test_far_positions_are_refused_naming_the_joint(q, qd, i, x):
    q = list(q)
    q[i] = x
    why = check_joint_state(LIMITS, q, qd)
    assert why is not None and why.startswith(f'q[{JOINTS[i]}]')


@fast
@given(valid_q, valid_qd, st.integers(0, N - 1), st.floats(1.0001, 1e300))
def test_fast_velocities_are_refused(q, qd, i, factor):
    qd = list(qd)
    qd[i] = -factor * LIMITS.velocity_factor * LIMITS.qd_max[i] * (1 + 1e-9)
    why = check_joint_state(LIMITS, q, qd)
    assert why is not None and why.startswith(f'qd[{JOINTS[i]}]')


@fast
@given(valid_q, valid_qd, st.integers(0, 2 * N - 1), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_joint_states_are_refused(q, qd, i, bad):
    q, qd = list(q), list(qd)
    (q if i < N else qd)[i % N] = bad
    why = check_joint_state(LIMITS, q, qd)
    assert why is not None and 'not finite' in why and why.startswith('q' if i < N else 'qd')


@pytest.mark.parametrize('q, qd', [([0.0], [0.0, 0.0]), ([0.0, 0.0, 0.0], [0.0, 0.0]), ([0.0, 0.0], []),
                                   ('ab', [0.0, 0.0]), ([[0.0, 0.0]], [0.0, 0.0])])
def test_wrong_shapes_are_refused(q, qd):
    assert check_joint_state(LIMITS, q, qd) is not None


# --- wrenches ----------------------------------------------------------------------------
force_ok = st.tuples(*[inside(-LIMITS.force_range, LIMITS.force_range)] * 3)
torque_ok = st.tuples(*[inside(-LIMITS.torque_range, LIMITS.torque_range)] * 3)


@fast
@given(force_ok, torque_ok)
def test_valid_wrenches_pass(force, torque):
    assert check_wrench(LIMITS, force, torque) is None


@fast
@given(force_ok, torque_ok, st.integers(0, 5), st.floats(1.0 + 1e-9, 1e300), st.sampled_from([-1.0, 1.0]))
def test_out_of_range_wrenches_are_refused(force, torque, i, factor, sign):
    w = list(force) + list(torque)
    w[i] = sign * factor * (LIMITS.force_range if i < 3 else LIMITS.torque_range) * (1 + 1e-12)
    why = check_wrench(LIMITS, w[:3], w[3:])
    assert why is not None and why.startswith(f'{"force" if i < 3 else "torque"}[{"xyz"[i % 3]}]')


@pytest.mark.parametrize('force, torque', [([1e20, 0.0, 0.0], [0.0] * 3), ([math.nan, 0.0, 0.0], [0.0] * 3),
                                           ([0.0] * 3, [0.0, -math.inf, 0.0]), ([0.0, 0.0], [0.0] * 3)])
def test_absurd_wrenches_are_refused(force, torque):
    assert check_wrench(LIMITS, force, torque) is not None


# --- stamps ------------------------------------------------------------------------------
@fast
@given(st.floats(1.0, 1e5), st.floats(1e-6, 0.1), st.floats(-LIMITS.stamp_past, LIMITS.stamp_future))
def test_fresh_increasing_stamps_pass(t_last, dt, lead):
    t = t_last + dt
    assert check_stamp(LIMITS, t, t_last, t - lead) is None
    assert check_stamp(LIMITS, t, None, None) is None


@fast
@given(st.floats(0.0, 1e5), st.floats(0.0, 1e5))
def test_repeated_or_older_stamps_are_refused(t_last, back):
    t = t_last - back
    why = check_stamp(LIMITS, t, t_last, t_last)
    assert why is not None and ('repeats' in why or 'before' in why or 'negative' in why or 'behind' in why)


@fast
@given(st.floats(-1e300, -1e-9))
def test_negative_stamps_are_refused(t):
    assert 'negative' in check_stamp(LIMITS, t, None, None)


@fast
@given(st.floats(0.0, 1e5), st.floats(LIMITS.stamp_future + 1e-6, 1e300))
def test_far_future_stamps_are_refused(t_now, ahead):
    why = check_stamp(LIMITS, t_now + ahead, None, t_now)
    assert why is not None and 'ahead' in why


@fast
@given(st.floats(LIMITS.stamp_past + 1e-3, 1e5), st.floats(0.0, 1e5))
def test_old_stamps_are_refused(behind, t):
    assert 'behind' in check_stamp(LIMITS, t, None, t + behind)


def test_a_reset_that_takes_the_clock_back_is_accepted_and_a_replay_is_not():
    assert check_stamp(LIMITS, 0.0, 3.0, 0.0) is None          # plant reset: clock back at 0
    assert check_stamp(LIMITS, 1.0, 3.0, 3.0) is not None      # replayed old stamp, clock at 3
    assert check_stamp(LIMITS, math.nan, None, None) is not None
    unchecked = GateLimits(JOINTS, LIMITS.q_min, LIMITS.q_max, LIMITS.qd_max, stamp_check_clock=False)
    assert check_stamp(unchecked, 1e9, None, 0.0) is None      # no clock check: any finite future


# --- adaptation --------------------------------------------------------------------------
@fast
@given(st.floats(0.0, 1e4), st.lists(st.floats(-1e3, -0.2), min_size=1, max_size=3))
def test_adapts_on_trusted_fresh_wrench_in_contact(t, f_n):
    assert adaptation_allowed(LIMITS, None, t, t, f_n, 0.2)


@fast
@given(st.floats(0.0, 1e4), st.floats(-0.2 + 1e-9, 1e3))
def test_no_adaptation_without_contact(t, f):
    why = adaptation_veto(LIMITS, None, t, t, [f], 0.2)
    assert why is not None and 'contact' in why


def test_no_adaptation_on_zero_untrusted_stale_or_missing_wrench():
    assert not adaptation_allowed(LIMITS, None, 1.0, 1.0, [0.0], 0.2)           # zero wrench: contact lost
    assert not adaptation_allowed(LIMITS, 'force[x] = 1e+20 N', 1.0, 1.0, [-10.0], 0.2)
    assert not adaptation_allowed(LIMITS, None, 0.9975, 1.0, [-10.0], 0.2)      # one period old
    assert not adaptation_allowed(LIMITS, None, None, 1.0, [-10.0], 0.2)
    assert not adaptation_allowed(LIMITS, None, 1.0, 1.0, [np.nan], 0.2)
    aged = GateLimits(JOINTS, LIMITS.q_min, LIMITS.q_max, LIMITS.qd_max, wrench_max_age=0.005)
    assert adaptation_allowed(aged, None, 0.9975, 1.0, [-10.0], 0.2)


# --- the stateful input gate -----------------------------------------------------------
def test_input_gate_counts_every_rejection_and_keeps_the_last_accepted_stamp():
    from vsa_controller.input_gate import InputGate
    limits = GateLimits(JOINTS, LIMITS.q_min, LIMITS.q_max, LIMITS.qd_max, max_consecutive_rejects=3)
    g = InputGate(limits)
    assert g.joint_state(0.0025, [1.0, -2.0], [0.0, 0.0], 0.0025) is None
    assert g.joint_state(0.0025, [1.0, -2.0], [0.0, 0.0], 0.0025).startswith('stamp')      # repeated
    assert g.joint_state(0.005, [1e20, -2.0], [0.0, 0.0], 0.005).startswith('q[joint1]')
    assert g.joint_state(0.0075, [1.0, -2.0], [0.0, 0.0], 0.0075 - 1.0).startswith('stamp')  # far ahead
    assert g.take_failure_news() == ['joint_state'] and g.failed['joint_state']
    assert g.take_failure_news() == []                                                    # once
    assert g.joint_state(0.01, [1.0, -2.0], [0.0, 0.0], 0.01) is None
    assert not g.failed['joint_state'] and g.t_last['joint_state'] == 0.01
    assert g.wrench(0.01, [0.0, 1e20, 0.0], [0.0] * 3, 0.01).startswith('force[y]')
    assert g.wrench(0.01, [0.0, 10.0, 0.0], [0.0] * 3, 0.01, frame_ok=False).startswith('frame')
    assert g.wrench(0.01, [0.0, 10.0, 0.0], [0.0] * 3, 0.01) is None
    c = g.counts()
    assert c['rejected_joint_states'] == 3 and c['rejected_wrenches'] == 2
    assert c['rejected_joint_state_stamp'] == 2 and c['rejected_joint_state_q'] == 1
    assert c['rejected_wrench_force'] == 1 and c['rejected_wrench_frame'] == 1
    assert g.reject('joint_state', 'joint state: joints [joint2] missing') == 'joint state: joints [joint2] missing'
    assert g.counts()['rejected_joint_states'] == 4 and g.counts()['rejected_joint_state_shape'] == 1
    assert g.t_last['joint_state'] == 0.01
    g.reset()
    assert g.counts()['rejected_joint_states'] == 0 and g.t_last['joint_state'] is None
