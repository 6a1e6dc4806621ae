"""The realtime controller predicts each step over the delay its command will really have
(``delay_measured``): d from the state's publication time (the middleware's source
timestamp), the step's own time and ``delay_margin``; the commands already sent act from
their own state index plus their own d. The node's callbacks are called directly with the
message info the middleware would hand over, and the node's wall clock is held still
(time.time_ns patched), so the figures are exact on any machine."""
from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

T_NS = 2_500_000
Q, QD = [0.6, 1.2], [0.0, 0.0]


PARAMS = {'mode': 'realtime', 'loop_delay': 1, 'delay_margin': 0.0006, 'supervisor.enabled': False,
          'gate.stamp_check_clock': False, 'use_sim_time': False, 'wrench_wait': 0.02}


def make_node(ros_context):
    import rclpy
    from rclpy.parameter import Parameter
    from vsa_controller.node import VSAControllerNode
    n = VSAControllerNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in PARAMS.items()])
    end = time.monotonic() + 10.0
    while not hasattr(n, '_pub_cmd') and time.monotonic() < end:
        rclpy.spin_once(n, timeout_sec=0.01)
    assert hasattr(n, '_pub_cmd')
    return n


@pytest.fixture
def node(ros_context):
    n = make_node(ros_context)
    yield n
    n.destroy_node()


NOW_NS = 1_800_000_000_000_000_000
"""The wall clock [ns since the epoch] while a state is answered."""


@pytest.fixture
def still_clock(monkeypatch):
    import vsa_controller.node as node_module
    monkeypatch.setattr(node_module.time, 'time_ns', lambda: NOW_NS)


def answer(node, k: int, age_s: float, now_ns: int = NOW_NS) -> int:
    """Hand the node state k (and its wrench) published ``age_s`` before ``now_ns``; the d it
    predicted over."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    ns = k * T_NS
    js = JointState(name=list(node.joints), position=Q, velocity=QD)
    js.header.stamp.sec, js.header.stamp.nanosec = ns // 10**9, ns % 10**9
    w = WrenchStamped()
    w.header.stamp, w.header.frame_id = js.header.stamp, node.wrench_frame
    w.wrench.force.z = -5.0
    steps = node._steps
    node._on_wrench(w)
    node._on_joint_state(js, {'source_timestamp': now_ns - round(age_s * 1e9), 'received_timestamp': now_ns})
    assert node._steps == steps + 1, 'answered'
    assert node._history[-1][0] == k
    return node._history[-1][1]


def test_state_0_acts_at_once_and_later_states_over_their_measured_delay(node, still_clock):
    from rclpy.parameter import Parameter
    assert answer(node, 0, 0.2) == 0, "state 0's answer starts the plant's clock"
    # d = floor((age + margin) / T) + 1, margin 0.6 ms: a fresh state makes the next tick,
    # one that waited a period (a late wake) makes the one after, and so on
    assert answer(node, 1, 0.0001) == 1
    assert answer(node, 2, 0.0018) == 1, '1.8 ms + the 0.6 ms margin still makes the next tick'
    assert answer(node, 3, 0.0026) == 2
    assert answer(node, 6, 0.0060) == 3
    assert answer(node, 7, 0.0021) == 2, 'the margin: 2.1 ms + 0.6 ms is past the next tick'
    assert node.set_parameters([Parameter('delay_measured', value=False)])[0].successful
    assert answer(node, 8, 0.0060) == 1, 'fixed: loop_delay'
    assert node.set_parameters([Parameter('loop_delay', value=0)])[0].successful
    assert answer(node, 9, 0.0060) == 0, 'loop_delay 0: no prediction at all'


def test_the_commands_acting_come_from_each_ones_own_delay(node):
    a, b, c = np.array([1.0, 1.0]), np.array([2.0, 2.0]), np.array([3.0, 3.0])
    node._history.clear()
    node._history.extend([(10, 1, a), (11, 3, b), (12, 1, c)])
    # at each tick the plant holds the newest command that has arrived: b (state 11, d = 3)
    # is there only from tick 14 on, when c (state 12, there from 13) is newer
    assert node._acting(11) is a and node._acting(12) is a
    assert node._acting(13) is c and node._acting(14) is c
    assert np.all(node._acting(10) == 0.0), 'nothing had arrived yet'


def test_delay_parameters_are_validated(node):
    from rclpy.parameter import Parameter
    for name, bad in (('delay_margin', -0.001), ('delay_margin', 1.0), ('delay_margin', float('nan')),
                      ('delay_measured', 'yes')):
        result = node.set_parameters([Parameter(name, value=bad)])[0]
        assert not result.successful, (name, bad)
    assert node.get_parameter('delay_margin').value == 0.0006
    assert node.set_parameters([Parameter('delay_margin', value=0.001)])[0].successful



def test_the_steps_own_lead_is_measured_and_a_single_stall_does_not_count(node, monkeypatch):
    """The wall clock moves 0.5 ms at every reading: deciding d and the command going out are
    one reading apart, so every lead is 0.5 ms, and d counts it besides the margin."""
    import vsa_controller.node as node_module
    clock = {'ns': NOW_NS}

    def reading() -> int:
        clock['ns'] += 500_000
        return clock['ns']
    monkeypatch.setattr(node_module.time, 'time_ns', reading)
    for k in range(5):              # (state 0: d = 0, no lead measured)
        answer(node, k, 0.0, clock['ns'])
    assert node._lead_ns == 500_000
    # d is decided at the next reading, 0.5 ms after now_ns: age there 1.5 ms, + lead 0.5 ms
    # + margin 0.6 ms = 2.6 ms, past the next tick; without the lead it would make it
    assert answer(node, 6, 0.0010, clock['ns']) == 2
    node._leads.clear()
    node._leads.extend([500_000] * 30 + [30_000_000])      # one stall of 30 ms among ordinary steps
    answer(node, 7, 0.0, clock['ns'])
    assert node._lead_ns == 500_000, 'the 90th percentile of the window ignores one stall'
    assert answer(node, 8, 0.0, clock['ns']) == 1


def test_each_command_is_scheduled_for_the_delay_it_was_computed_for(node, still_clock):
    """Realtime: effort_controller/commands_scheduled carries the answered state's stamp, the
    efforts of the stamped command and time_from_start = d T, the d the step predicted over
    (what a scheduling plant waits for before it applies the command)."""
    from trajectory_msgs.msg import JointTrajectory
    got = []
    from rclpy.executors import SingleThreadedExecutor
    sub = node.create_subscription(JointTrajectory, 'effort_controller/commands_scheduled', got.append, 100)
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    end = time.monotonic() + 5.0
    while node._pub_cmd_scheduled.get_subscription_count() == 0 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    delays = [answer(node, k, age) for k, age in ((0, 0.2), (1, 0.0001), (3, 0.0026), (6, 0.0060))]
    assert delays == [0, 1, 2, 3]
    end = time.monotonic() + 5.0
    while len(got) < 4 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    ex.remove_node(node)
    ex.shutdown()
    assert len(got) == 4
    for msg, k, d, (_, _, tau) in zip(got, (0, 1, 3, 6), delays, list(node._history)[-4:]):
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == k * T_NS
        assert msg.joint_names == list(node.joints) and len(msg.points) == 1
        point = msg.points[0]
        assert point.time_from_start.sec * 10**9 + point.time_from_start.nanosec == d * T_NS
        assert list(point.effort) == tau.tolist()
    node.destroy_subscription(sub)


def test_the_lean_law_calls_answer_as_the_public_path(node, ros_context, still_clock, monkeypatch):
    """The node's realtime steps through vsa_controller.lean_step give the commands, the
    estimate and the errors of the public calls (a node whose lean calls never build) bit for
    bit, over states answered with delays of 1 to 3 periods."""
    import vsa_controller.node as node_module
    ages = [0.0001, 0.0018, 0.0026, 0.006, 0.0021] * 4
    for k, age in enumerate(ages):
        answer(node, k, age)
    assert node._lean[1] is not None and node._lean[1].answered == len(ages), 'every step (state 0: d = 0)'
    assert node._lean[1].whole == len(ages), 'each in one compiled call (lean_kernel)'
    monkeypatch.setattr(node_module.LeanStep, 'build', classmethod(lambda cls, ctrl, comp: None))
    public = make_node(ros_context)    # (a second node of the same name: fine for callbacks called directly)
    try:
        for k, age in enumerate(ages):
            answer(public, k, age)
        assert public._lean[1] is None
        assert [(i, d) for i, d, _ in node._history] == [(i, d) for i, d, _ in public._history]
        assert {d for _, d, _ in node._history} == {0, 1, 2, 3}
        for (_, _, a), (_, _, b) in zip(node._history, public._history):
            assert np.array_equal(a, b)
        assert np.array_equal(node._w_hat, public._w_hat)
        assert np.array_equal(node._state.beta_hat, public._state.beta_hat)
    finally:
        public.destroy_node()


def test_the_nodes_f_nd_is_trajectory_value_to_an_ulp(node):
    """The node's own f_nd(t) (Python floats) against delay.trajectory_value (numpy) at
    random times, and it follows a replaced trajectory."""
    import dataclasses

    from vsa_controller.delay import trajectory_value
    rng = np.random.default_rng(12)
    for t in rng.uniform(0.0, 1e4, 2000):
        np.testing.assert_array_max_ulp(node._f_nd(t), trajectory_value(node._ctrl.f_nd, t), maxulp=1)
    traj = node._ctrl.f_nd
    node._ctrl.f_nd = dataclasses.replace(traj, offset=traj.offset - 3.0, omega=2.0 * traj.omega)
    np.testing.assert_array_max_ulp(node._f_nd(0.37), trajectory_value(node._ctrl.f_nd, 0.37), maxulp=1)
    assert not np.allclose(node._f_nd(0.37), trajectory_value(traj, 0.37))
