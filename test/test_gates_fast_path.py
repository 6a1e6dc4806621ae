"""The gates' short way for the common case (vsa_controller.plausibility: float64 vectors and
lists of floats checked as Python floats) gives the same verdicts, and the same reasons, as
their general checks, which take any other array-like (tuples here), on random samples
around and beyond every limit."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_controller.plausibility import adaptation_veto, check_joint_state, check_wrench, make_gate_limits
from vsa_shared.paths import SOURCE_ROOT

LIMITS = make_gate_limits({}, str(SOURCE_ROOT / 'urdf' / 'two_link_arm.urdf'), ('joint1', 'joint2'))
values = st.one_of(st.floats(-10.0, 10.0), st.floats(-300.0, 300.0),
                   st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0]))
pairs = st.lists(values, min_size=2, max_size=2)
triples = st.lists(values, min_size=3, max_size=3)
many = settings(max_examples=400, deadline=None)


@many
@given(pairs, pairs)
def test_joint_state_verdicts_agree(q, qd):
    reason = check_joint_state(LIMITS, tuple(q), tuple(qd))       # (a tuple takes the general checks)
    assert check_joint_state(LIMITS, np.array(q), np.array(qd)) == reason
    assert check_joint_state(LIMITS, [float(v) for v in q], [float(v) for v in qd]) == reason


@many
@given(triples, triples)
def test_wrench_verdicts_agree(force, torque):
    reason = check_wrench(LIMITS, tuple(force), tuple(torque))
    assert check_wrench(LIMITS, [float(v) for v in force], [float(v) for v in torque]) == reason
    assert check_wrench(LIMITS, np.array(force), np.array(torque)) == reason


@many
@given(st.lists(values, min_size=1, max_size=3), st.floats(0.0, 2.0), st.floats(-0.01, 0.01),
       st.sampled_from([0.0, 0.2, 1.0]))
def test_adaptation_verdicts_agree(f_n, t_state, age, threshold):
    for t_wrench in (t_state - age, None):
        reason = adaptation_veto(LIMITS, None, t_wrench, t_state, list(f_n), threshold)   # (a list: general)
        assert adaptation_veto(LIMITS, None, t_wrench, t_state, np.array(f_n), threshold) == reason
    assert adaptation_veto(LIMITS, 'force: bad', t_state, t_state, np.array(f_n), threshold) is not None


def test_common_cases_on_the_short_way():
    assert check_joint_state(LIMITS, np.zeros(2), np.zeros(2)) is None
    assert 'not finite' in check_joint_state(LIMITS, np.array([np.nan, 0.0]), np.zeros(2))
    assert 'beyond' in check_wrench(LIMITS, [0.0, 0.0, 1e4], [0.0, 0.0, 0.0])
    assert adaptation_veto(LIMITS, None, 1.0, 1.0, np.array([-5.0]), 0.2) is None
    assert 'not in contact' in adaptation_veto(LIMITS, None, 1.0, 1.0, np.array([-0.1]), 0.2)
