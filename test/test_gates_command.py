"""The plant's command gate, counters and state limits (vsa_plant_sim.command_gate)."""
from __future__ import annotations

import math
import threading

import numpy as np
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_plant_sim.command_gate import Counters, StateLimits, gate_command, state_within_limits, urdf_limits
from vsa_shared.paths import SOURCE_ROOT

URDF = SOURCE_ROOT / 'urdf' / 'two_link_arm.urdf'
JOINTS = ('joint1', 'joint2')
LIM = urdf_limits(URDF, JOINTS)
fast = settings(max_examples=300, deadline=None)


def test_urdf_limits_equal_pybullets_joint_info():
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(URDF), useFixedBase=True, physicsClientId=c)
        info = {p.getJointInfo(body, j, physicsClientId=c)[1].decode(): p.getJointInfo(body, j, physicsClientId=c)
                for j in range(p.getNumJoints(body, physicsClientId=c))}
    finally:
        p.disconnect(physicsClientId=c)
    for i, j in enumerate(JOINTS):
        assert (LIM.q_min[i], LIM.q_max[i], LIM.effort[i], LIM.qd_max[i]) == pytest.approx(
            (info[j][8], info[j][9], info[j][10], info[j][11]))


@fast
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=2, max_size=2))
def test_finite_commands_are_accepted_and_clamped_exactly(u):
    v = gate_command(u, LIM.effort)
    assert v.accepted and v.reason is None
    np.testing.assert_array_equal(v.tau, np.clip(u, -LIM.effort, LIM.effort))
    np.testing.assert_array_equal(v.clamped, np.abs(u) > LIM.effort)


@fast
@given(st.lists(st.floats(allow_nan=False), min_size=0, max_size=6).filter(lambda x: len(x) != 2))
def test_wrong_lengths_are_rejected(u):
    v = gate_command(u, LIM.effort)
    assert v.tau is None and f'{len(u)} values' in v.reason and not v.clamped.any()


@fast
@given(st.integers(0, 1), st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(-1e3, 1e3))
def test_non_finite_commands_are_rejected(i, bad, other):
    u = [other, other]
    u[i] = bad
    v = gate_command(u, LIM.effort)
    assert v.tau is None and v.reason.startswith(f'command[{i}]')


def test_1e300_acts_as_the_limit_and_is_reported():
    v = gate_command([1e300, -1e300], LIM.effort)
    np.testing.assert_array_equal(v.tau, [100.0, -60.0])
    assert v.clamped.tolist() == [True, True]
    assert gate_command('garbage', LIM.effort).tau is None


def test_counters_are_exact_under_concurrent_increments():
    c = Counters(['rejected_commands', 'clamped_commands'])
    per_thread, threads = 20_000, 8

    def work():
        for _ in range(per_thread):
            c.add('rejected_commands')
    ts = [threading.Thread(target=work) for _ in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert c['rejected_commands'] == per_thread * threads
    assert c.snapshot() == {'rejected_commands': per_thread * threads, 'clamped_commands': 0}
    with pytest.raises(KeyError):
        c.add('unknown')
    c.reset()
    assert c['rejected_commands'] == 0


@fast
@given(st.floats(-6.2832, 6.2832), st.floats(-3.1416, 3.1416), st.floats(-10, 10), st.floats(-10, 10))
def test_states_inside_the_urdf_limits_pass(q1, q2, v1, v2):
    assert state_within_limits([q1, q2], [v1, v2], LIM) is None


@fast
@given(st.integers(0, 1), st.floats(1.0 + 1e-9, 1e300), st.sampled_from([-1.0, 1.0]), st.booleans())
def test_states_outside_are_reported_naming_the_joint(i, factor, sign, velocity):
    q, qd = [0.0, 0.0], [0.0, 0.0]
    if velocity:
        qd[i] = sign * factor * LIM.qd_max[i] * (1 + 1e-12)
    else:
        q[i] = sign * factor * (LIM.q_max[i] if sign > 0 else -LIM.q_min[i]) * (1 + 1e-12)
    why = state_within_limits(q, qd, LIM)
    assert why is not None and why.startswith(f'{"qd" if velocity else "q"}[{JOINTS[i]}]')


def test_non_finite_state_and_margins():
    assert state_within_limits([math.nan, 0.0], [0.0, 0.0], LIM) is not None
    assert state_within_limits([0.0, 0.0], [0.0, math.inf], LIM) is not None
    wide = StateLimits(JOINTS, LIM.q_min, LIM.q_max, LIM.qd_max, position_margin=0.5, velocity_factor=2.0)
    assert state_within_limits([6.7, 0.0], [19.0, 0.0], wide) is None
    assert state_within_limits([6.9, 0.0], [0.0, 0.0], wide) is not None
    with pytest.raises(ValueError, match='velocity_factor'):
        StateLimits(JOINTS, LIM.q_min, LIM.q_max, LIM.qd_max, velocity_factor=0.5)
