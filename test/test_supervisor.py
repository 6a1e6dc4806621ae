"""The safety supervisor (vsa_controller.supervisor): its limits, each trip condition (after
its time, not before), the latch, the safe hold (finite, within the limits, never into the
surface), and ROS-free closed loops: the paper's case 1 never trips; a forced divergence
(three periods of uncompensated delay) trips, and the safe hold then brings the arm to rest
off the surface."""
from __future__ import annotations

import math

import numpy as np
import pytest
from core_support import paper_initial_q
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.supervisor import (
    SUPERVISOR_NAMES,
    SUPERVISOR_TABLE,
    SupervisorInput,
    initial_supervisor_state,
    input_from_step,
    limits_as_params,
    make_limits,
    safe_torque,
    supervise,
)
from vsa_tools.fast_run import load_params, run_scenario
from vsa_tools.supervised import LIMITS as LIMIT_NAMES
from vsa_tools.supervised import trip_limit

CASE1 = 'config/paper_case1.yaml'
T = 0.0025
DELTA = np.array([0.01, 0.015])
LIMITS = make_limits()


def nominal(t: float, **change) -> SupervisorInput:
    """A step well inside every limit at t [s], with fields replaced by ``change``."""
    values = dict(t=t, e_p=np.array([1e-4]), e_f=np.array([0.05]), f_n=np.array([-10.0]), f_nd=np.array([-10.0]),
                  s=np.array([0.001, 0.002]), Delta=DELTA, saturated=False, contact_lost=False, wrench_stale=False,
                  fault=False)
    values.update(change)
    return SupervisorInput(**values)


def run(inputs, limits=LIMITS):
    state, states = initial_supervisor_state(), []
    for inp in inputs:
        state = supervise(limits, state, inp)
        states.append(state)
    return states


def controller():
    p = load_params(CASE1)['vsa_controller']
    return build({k: v for k, v in p.items() if k in set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)})


# --- limits ---------------------------------------------------------------------------

def test_limits_table_defaults_and_validation():
    assert SUPERVISOR_NAMES == tuple(LIMITS.__dataclass_fields__)
    for spec in SUPERVISOR_TABLE:
        assert spec.meaning and spec.unit and spec.valid_range()
        assert getattr(LIMITS, spec.name) == spec.default
    assert make_limits({'supervisor.max_e_p': 0.002, 'fault_time': 0.0}).max_e_p == 0.002
    assert make_limits(limits_as_params(LIMITS)) == LIMITS
    bad = {'max_e_p': 0.0, 'sliding_time': -0.1, 'max_f_n': math.nan, 'contact_lost_time': math.inf,
           'enabled': 1, 'hold_damping': True, 'backoff_force': 'strong', 'backoff_distance': 0.0}
    for name, value in bad.items():
        with pytest.raises(ValueError, match=f'^supervisor.{name}:'):
            make_limits({name: value})
    with pytest.raises(ValueError, match='^supervisor.max_speed:'):
        make_limits({'supervisor.max_speed': 1.0})


# --- trip conditions --------------------------------------------------------------------

MAGNITUDES = [
    ('e_p', np.array([0.0051]), 'max_e_p'),
    ('f_n', np.array([-60.5]), 'max_f_n'),
    ('e_f', np.array([-20.5]), 'max_e_f'),
]


@pytest.mark.parametrize('field, value, limit', MAGNITUDES)
def test_a_magnitude_trips_at_the_first_sample_beyond(field, value, limit):
    below = {'e_p': np.array([0.0049]), 'f_n': np.array([-59.5]), 'e_f': np.array([19.5])}[field]
    states = run([nominal(0.0), nominal(T, **{field: below}), nominal(2 * T, **{field: value}), nominal(3 * T)])
    assert [s.tripped for s in states] == [False, False, True, True]
    assert limit in states[2].reason and states[2].trip_time == 2 * T


TIMED = [
    ('sliding_time', {'s': np.array([0.0, 0.016])}),
    ('contact_lost_time', {'contact_lost': True}),
    ('saturation_time', {'saturated': True}),
    ('wrench_stale_time', {'wrench_stale': True}),
    ('fault_time', {'fault': True, 'e_p': np.array([np.nan]), 'e_f': np.array([np.nan]),
                    's': np.array([np.nan, np.nan])}),
    ('delay_time', {'delay': 6.0}),
]


@pytest.mark.parametrize('limit, condition', TIMED)
def test_a_duration_trips_after_its_time_not_before(limit, condition):
    hold = getattr(LIMITS, limit)
    steps = int(round(hold / T))
    t0 = 0.1
    inputs = [nominal(t0 - T)] + [nominal(t0 + k * T, **condition) for k in range(steps + 3)]
    states = run(inputs)
    tripped = [s.tripped for s in states]
    first = tripped.index(True)
    assert inputs[first].t - t0 == pytest.approx(hold), (limit, first)        # held for the time, then trips
    assert not any(tripped[:first]) and all(tripped[first:])
    assert limit in states[first].reason
    # interrupted before its time: the timer starts over
    broken = ([nominal(t0 + k * T, **condition) for k in range(steps - 1)] + [nominal(t0 + (steps - 1) * T)]
              + [nominal(t0 + (steps + k) * T, **condition) for k in range(steps - 1)])
    assert not run(broken)[-1].tripped


def test_sgn_uses_max_s_and_a_stale_wrench_needs_contact_wanted():
    sgn = [nominal(k * T, Delta=None, s=np.array([0.0, 0.04])) for k in range(100)]
    assert not run(sgn)[-1].tripped                      # 0.04 < max_s = 0.05: fine without a layer
    sgn = [nominal(k * T, Delta=None, s=np.array([0.0, 0.06])) for k in range(100)]
    assert run(sgn)[-1].tripped
    free = [nominal(k * T, wrench_stale=True, f_nd=np.array([0.0])) for k in range(100)]
    assert not run(free)[-1].tripped
    late = [nominal(k * T, delay=6.0, f_nd=np.array([0.0])) for k in range(100)]
    assert not run(late)[-1].tripped                     # a late loop off the surface: no trip
    at_limit = [nominal(k * T, delay=5.0) for k in range(100)]
    assert not run(at_limit)[-1].tripped                 # d = max_delay is allowed


def diagnostics(**extra):
    """A step's diagnostics: the core's fields, plus a law's own ``Delta`` / ``f_d`` when given."""
    from types import SimpleNamespace
    return SimpleNamespace(e_p=np.array([1e-4]), e_f=np.array([-1.0]), s=np.array([0.0, 0.03]), saturated=False,
                           contact_lost=False, fault=False, **extra)


def test_each_law_is_judged_by_its_own_layer_and_tracked_force():
    f_n, f_nd = np.array([-9.0]), np.array([-10.0])
    # a law without its own (the paper's, a baseline): the configured layer and the diagnostics' e_f
    inp = input_from_step(0.1, diagnostics(), f_n, f_nd, DELTA)
    np.testing.assert_array_equal(inp.Delta, DELTA)
    np.testing.assert_array_equal(inp.e_f, [-1.0])
    # its own layer (the robust law's (M3), 0.05 wide) replaces the configured one: |s| = 0.03 is inside it
    own = np.array([0.05, 0.05])
    inp = input_from_step(0.1, diagnostics(Delta=own, f_d=np.array([-30.0])), f_n, f_nd, DELTA, e_f=np.array([7.0]))
    np.testing.assert_array_equal(inp.Delta, own)
    np.testing.assert_array_equal(inp.e_f, [21.0])            # f_n - f_d, not the task's (nor the override)
    np.testing.assert_array_equal(inp.f_nd, f_nd)             # contact wanted: the task's
    inside = [input_from_step(k * T, diagnostics(Delta=own), f_n, f_nd, DELTA) for k in range(100)]
    outside = [input_from_step(k * T, diagnostics(), f_n, f_nd, DELTA) for k in range(100)]
    assert not run(inside)[-1].tripped and run(outside)[-1].tripped
    # no force tracked (NaN, the approach): that error is not judged, the force itself still is
    approach = diagnostics(Delta=own, f_d=np.array([np.nan]))
    assert not run([input_from_step(0.0, approach, np.array([-55.0]), f_nd, DELTA)])[-1].tripped
    assert run([input_from_step(0.0, approach, np.array([-61.0]), f_nd, DELTA)])[-1].tripped
    # an empty field (a faulted step of the robust law) is not a layer: the configured one holds
    inp = input_from_step(0.1, diagnostics(Delta=np.zeros(0), f_d=np.zeros(0)), f_n, f_nd, DELTA)
    np.testing.assert_array_equal(inp.Delta, DELTA)
    np.testing.assert_array_equal(inp.e_f, [-1.0])


def test_every_trip_reason_names_its_limit():
    found = set()
    for field, value, limit in MAGNITUDES:
        reason = run([nominal(0.0, **{field: value})])[-1].reason
        assert trip_limit(reason) == limit
        found.add(limit)
    for limit, condition in TIMED:
        reason = run([nominal(k * T, **condition) for k in range(60)])[-1].reason
        assert trip_limit(reason) == limit
        found.add(limit)
    sgn = run([nominal(k * T, Delta=None, s=np.array([0.0, 0.06])) for k in range(60)])[-1].reason
    assert trip_limit(sgn) == 'sliding_time'
    assert found == set(LIMIT_NAMES) and trip_limit('') == ''


def test_latched_with_the_first_reason_and_time_disabled_never_trips():
    inputs = [nominal(0.0, e_p=np.array([0.01]))] + [nominal(k * T, f_n=np.array([-100.0])) for k in range(1, 5)]
    inputs += [nominal(k * T) for k in range(5, 50)]
    states = run(inputs)
    assert all(s.tripped for s in states)
    assert all(s.reason == states[0].reason and s.trip_time == 0.0 for s in states)
    assert 'max_e_p' in states[0].reason
    off = make_limits({'enabled': False})
    assert not run(inputs, off)[-1].tripped
    assert not initial_supervisor_state().tripped and math.isnan(initial_supervisor_state().trip_time)


def test_a_step_back_in_time_restarts_the_timers():
    lost = {'contact_lost': True}
    steps = int(round(LIMITS.contact_lost_time / T))
    inputs = [nominal(k * T, **lost) for k in range(steps - 2)] + [nominal(k * T, **lost) for k in range(steps - 2)]
    assert not run(inputs)[-1].tripped


# --- the safe hold ----------------------------------------------------------------------

def _task_force_normal(ctrl, q, tau, t):
    """N^T F with F = J^-T (tau - ^G): the normal component of the hold's task force."""
    G = ctrl.model.dynamics(q, np.zeros(2))[2]
    x, J = ctrl.model.kinematics(q, np.zeros(2))[:2]
    N = ctrl.surface.evaluate(x, np.zeros(2), t).N
    return float(N[:, 0] @ np.linalg.solve(J.T, tau - G)), ctrl.surface.evaluate(x, np.zeros(2), t).r[0]


def test_safe_torque_never_pushes_into_the_surface():
    ctrl, _ = controller()
    rng = np.random.default_rng(11)
    tight = make_limits({'backoff_force': 50.0})           # big enough to meet the effort limits
    count = 0
    for _ in range(200):
        q = np.array([rng.uniform(0.3, 1.6), rng.uniform(-2.6, -0.6)])
        t = rng.uniform(0.0, 4.0)
        x, J = ctrl.model.kinematics(q, np.zeros(2))[:2]
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.05:
            continue
        N = ctrl.surface.evaluate(x, np.zeros(2), t).N[:, 0]
        # at rest, and moving into the surface (damping then pushes out as well)
        for qd in (np.zeros(2), -0.5 * np.linalg.solve(J, N)):
            for limits in (LIMITS, tight):
                tau = safe_torque(ctrl, q, qd, t, limits)
                assert np.all(np.abs(tau) <= ctrl.effort_limits) and np.all(np.isfinite(tau))
                G = ctrl.model.dynamics(q, np.zeros(2))[2]
                f_normal = float(N @ np.linalg.solve(J.T, tau - G))
                assert f_normal >= -1e-9, (q, qd, f_normal)
                count += 1
    assert count > 300
    # on the surface the back-off is the full force; far on the free side it is off
    for r_f, want in ((0.0, LIMITS.backoff_force), (0.02, 0.0)):
        q_on = paper_initial_q(r_f=r_f)
        f_normal, _ = _task_force_normal(ctrl, q_on, safe_torque(ctrl, q_on, np.zeros(2), 0.0, LIMITS), 0.0)
        assert f_normal == pytest.approx(want, abs=1e-9)


def test_safe_torque_is_finite_on_garbage():
    ctrl, _ = controller()
    for q, qd in ((np.array([np.nan, 0.0]), np.zeros(2)), (np.array([np.inf, -np.inf]), np.array([np.nan, 1.0])),
                  (np.zeros(3), np.zeros(3)), (np.array([1e300, -1e300]), np.array([1e300, 1e300])),
                  (np.array([1.0, 0.0]), np.array([np.inf, 0.0]))):           # elbow straight: J singular
        tau = safe_torque(ctrl, q, qd, 0.3, LIMITS)
        assert tau.shape == (2,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= ctrl.effort_limits)


# --- closed loops ---------------------------------------------------------------------

def test_the_papers_case_1_never_trips():
    rec = run_scenario(CASE1, 4.0, supervise=True)
    assert not rec['tripped'].any()
    assert np.abs(rec['e_p']).max() < 0.2 * LIMITS.max_e_p      # and with a wide margin
    assert np.all(np.abs(rec['s']) < DELTA)


def test_a_diverging_loop_trips_and_the_safe_hold_rests_off_the_surface():
    free = run_scenario(CASE1, 1.5, command_delay=3)
    held = run_scenario(CASE1, 1.5, command_delay=3, supervise=True)
    assert free['saturated'].sum() > 100 and np.abs(free['truth_f_n']).max() > 20     # diverges unsupervised
    trip = int(np.flatnonzero(held['tripped'])[0])
    t_trip = held['t'][trip]
    assert t_trip < 0.2 and held['tripped'][trip:].all()
    after = held['t'] > t_trip + 0.5
    assert np.all(held['truth_f_n'][after] == 0.0)                       # backed off the surface
    # bounded: the momentum at the trip carries the tool a little past the back-off's fade
    # distance, the surface (turning with phi(t)) moves on; nothing runs away
    assert np.all(np.abs(held['truth_r_f'][trip:]) < 0.05)
    assert np.ptp(held['truth_r_p'][trip:]) < 0.1
    assert np.abs(held['qd'][-20:]).max() < 0.05                          # at rest
    assert np.abs(held['qd'][trip:]).max() <= 1.05 * np.abs(held['qd'][trip - 3:trip + 4]).max()
    assert np.all(np.isfinite(held['tau'])) and np.all(np.abs(held['tau'][trip:]) < 5.0)


_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@pytest.fixture(scope='module')
def ctrl():
    return controller()[0]


@settings(max_examples=200, deadline=None)
@given(q=st.lists(_any_float, min_size=0, max_size=4), qd=st.lists(_any_float, min_size=0, max_size=4),
       t=st.floats(-1e6, 1e6))
def test_safe_torque_is_finite_for_any_input(ctrl, q, qd, t):
    tau = safe_torque(ctrl, np.array(q), np.array(qd), t, LIMITS)
    assert tau.shape == (2,) and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= ctrl.effort_limits)


def test_the_step_input_carries_the_loop_delay():
    """input_from_step passes the answered state's loop delay on (0 when the caller does not know it)."""
    f = np.array([-10.0])
    assert input_from_step(0.1, diagnostics(), f, f, DELTA).delay == 0.0
    late = input_from_step(0.1, diagnostics(), f, f, DELTA, delay=6.0)
    assert late.delay == 6.0
    state = run([late._replace(t=k * T) for k in range(20)])[-1]
    assert state.tripped and 'delay_time' in state.reason
