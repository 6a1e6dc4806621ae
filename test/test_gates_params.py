"""Parameter validation (vsa_shared.param_check, the controller's node table, the plant's
node values) and the node-owned log throttle (vsa_shared.throttle)."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_controller.gains import GAIN_NAMES
from vsa_controller.node_params import CONTROLLER_SPECS, NODE_TABLE, validate_controller_parameters
from vsa_plant_sim.command_gate import STATE_LIMIT_TABLE
from vsa_plant_sim.params import check_node_value
from vsa_shared.param_check import TIMER_MAX_S, ParamSpec, check_parameter_name, check_value
from vsa_shared.throttle import Throttle

fast = settings(max_examples=300, deadline=None)
FIRST = 'abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ'
REST = FIRST + '0123456789'
# a token built from the grammar (letter first, then letters/digits/single underscores)
token = st.builds(lambda a, parts: a + '_'.join(parts), st.sampled_from(FIRST),
                  st.lists(st.text(REST, min_size=1, max_size=6), max_size=3))
name = st.lists(token, min_size=1, max_size=4).map('.'.join)


@fast
@given(name)
def test_names_from_the_grammar_are_accepted(n):
    check_parameter_name(n)
    check_parameter_name('_' + n)          # a leading underscore is allowed


@pytest.mark.parametrize('bad', ['', '.', 'a.', '.a', 'a..b', '1abc', 'a.2b', 'a b', 'a-b', 'a/b', 'a__b', 'ä',
                                 'x' * 256, None, 3, b'abc'])
def test_non_names_are_refused(bad):
    with pytest.raises(ValueError, match='parameter name'):
        check_parameter_name(bad)


@fast
@given(name, st.text(REST + '.-/ ', min_size=1, max_size=3))
def test_names_with_a_bad_piece_are_refused(n, junk):
    bad = n + junk
    ok = all(t and t[0] not in '0123456789' and set(t) <= set(REST + '_') and '__' not in t for t in bad.split('.'))
    if not ok:
        with pytest.raises(ValueError):
            check_parameter_name(bad)


TIME = ParamSpec('wait', 'double', 0.05, low=0.0, timer=True)


@fast
@given(st.floats(0.0, TIMER_MAX_S) | st.integers(0, int(TIMER_MAX_S)))
def test_accepted_times_fit_an_int64_nanosecond_timer(v):
    x = check_value(TIME, v)
    assert isinstance(x, float) and 0 <= int(x * 1e9) < 2 ** 63


@pytest.mark.parametrize('v', [9.2e9, 1e300, math.inf, -math.inf, math.nan, -1e-9, True, 'x', None, [1.0],
                               10 ** 400])
def test_bad_times_are_refused_naming_the_field(v):
    with pytest.raises(ValueError, match='^wait'):
        check_value(TIME, v)


def test_kinds_and_ranges():
    k = ParamSpec('k', 'int', 3, low=1, high=10)
    assert check_value(k, 7) == 7
    assert check_value(k, 2.0) == 2 and isinstance(check_value(k, 2.0), int)   # a whole double from YAML
    for bad in (0, 11, 2.5, True, math.inf, math.nan):
        with pytest.raises(ValueError, match='^k'):
            check_value(k, bad)
    arr = ParamSpec('a', 'double_array', [1.0, 2.0], low=0.0, size=2)
    assert check_value(arr, [1, 2.5]) == [1.0, 2.5]
    for bad in ([1.0], [1.0, -1.0], [1.0, math.nan], 'ab', 1.0):
        with pytest.raises(ValueError, match='^a'):
            check_value(arr, bad)
    choice = ParamSpec('mode', 'string', 'x', choices=('x', 'y'))
    with pytest.raises(ValueError, match='mode'):
        check_value(choice, 'z')
    with pytest.raises(ValueError, match='open'):
        ParamSpec('open', 'double', 0.0, low=0.0, low_open=True)   # a table row with a bad default


def test_controller_table_every_row_and_validation():
    assert {s.name for s in NODE_TABLE} <= set(CONTROLLER_SPECS)
    assert validate_controller_parameters({'wrench_wait': 2, 'log_throttle': 2.0}) == {'wrench_wait': 2.0,
                                                                                      'log_throttle': 2.0}
    for bad in ({'wrench_wait': 9.3e9}, {'wrench_wait': 1e300}, {'log_throttle': -1.0}, {'': 1.0},
                {'gate.force_range': 0.0}, {'no_such': 1.0}, {'hold_damping': math.nan}):
        with pytest.raises(ValueError):
            validate_controller_parameters(bad, frozenset(GAIN_NAMES))
    # gains pass through (make_gains validates them); their names are still checked
    assert validate_controller_parameters({'K_s': [1.0, 1.0]}, frozenset(GAIN_NAMES)) == {}


def test_plant_node_values_have_a_timer_bound():
    check_node_value('lockstep_timeout', 1e6)
    for name, v in (('lockstep_timeout', 9.3e9), ('command_timeout', 1e300), ('start_timeout', 2e6),
                    ('wait_for_observers', 1e9), ('duration', math.inf)):
        with pytest.raises(ValueError, match=name):
            check_node_value(name, v)
    assert [s.name for s in STATE_LIMIT_TABLE] == ['state_limit.position_margin', 'state_limit.velocity_factor']


def test_stale_damping_is_checked_and_is_a_clipped_passive_damping():
    from vsa_plant_sim.command_gate import stale_effort
    check_node_value('stale_damping', 0.0)
    check_node_value('stale_damping', 20)
    for v in (-1.0, math.inf, math.nan, 1001.0, True, 'high'):
        with pytest.raises(ValueError, match='stale_damping'):
            check_node_value('stale_damping', v)
    assert stale_effort([0.5, -2.0, 0.0], 20.0, [50.0, 30.0, math.inf]) == [-10.0, 30.0, -0.0]   # 40 clipped
    assert stale_effort([3.0, -1e9], 1e3, [5.0, math.inf]) == [-5.0, 1e12]
    assert stale_effort([0.5, -2.0], 0.0, [1.0, 1.0]) == [0.0, 0.0]                 # b_s = 0: zero effort
    qd = [0.3, -0.7, 1.1]
    assert sum(u * v for u, v in zip(stale_effort(qd, 4.0, [9.0] * 3), qd)) < 0.0   # takes energy out


def test_the_stale_action_is_the_damping_or_the_callers_own_zero():
    from vsa_plant_sim.command_gate import stale_action, stale_effort
    zero = [0.0, 0.0]
    assert stale_action([0.5, -2.0], 0.0, [1.0, 1.0], zero) is zero          # b_s = 0: zero effort, as given
    assert stale_action([0.5, -2.0], 20.0, [50.0, 30.0], zero) == stale_effort([0.5, -2.0], 20.0, [50.0, 30.0])


# --- throttle ------------------------------------------------------------------------------
def test_throttle_emits_once_per_period_per_key():
    th = Throttle(1.0)
    assert th.ready('a', 10.0)
    assert not th.ready('a', 10.5)
    assert th.ready('b', 10.5)              # keys are independent
    assert not th.ready('a', 10.999)
    assert th.suppressed('a') == 2 and th.suppressed('a') == 0
    assert th.ready('a', 11.0)


def test_a_period_change_takes_effect_at_once_without_error():
    th = Throttle(1.0)
    assert th.ready('k', 0.0)
    th.period = 5.0                          # the live change that crashed rclpy's filter
    assert not th.ready('k', 2.0)
    assert th.ready('k', 5.0)
    th.period = 0.1
    assert not th.ready('k', 5.05)
    assert th.ready('k', 5.125)
    th.period = 0                            # every call
    assert th.ready('k', 5.125) and th.ready('k', 5.125)
    for bad in (-1.0, math.nan, math.inf, 'x', True):
        with pytest.raises(ValueError, match='throttle period'):
            th.period = bad
    assert th.period == 0.0


def test_throttle_clock_going_back_makes_the_key_ready():
    th = Throttle(1.0)
    assert th.ready('k', 100.0)
    assert th.ready('k', 0.0)                # plant reset / sim time back
    assert not th.ready('k', 0.5)
    th.reset()
    assert th.ready('k', 0.5)


@fast
@given(st.floats(0.0, 10.0), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=50))
def test_emissions_are_at_least_a_period_apart(period, gaps):
    th, t, last = Throttle(period), 0.0, None
    for g in gaps:
        t += g
        if th.ready('k', t):
            assert last is None or t - last >= period
            last = t
        else:
            assert last is not None and t - last < period


def test_the_table_covers_the_controller_nodes_own_parameters():
    """Every parameter the node declares as its own (NODE_PARAMS) has a row here, same default."""
    node = pytest.importorskip('vsa_controller.node')
    own = getattr(node, 'NODE_PARAMS', {})
    for name, row in own.items():
        assert name in CONTROLLER_SPECS, name
        default = row.default if hasattr(row, 'default') else row[0]
        assert check_value(CONTROLLER_SPECS[name], default) == CONTROLLER_SPECS[name].default, name
