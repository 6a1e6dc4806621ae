"""The controller node against a fake plant (a test node publishing joint states and
wrenches with chosen stamps) over real DDS: one core step per matched pair at the stamp,
the topics' layout, input rejection, the stale-wrench policy, finite and limited commands."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

Q, QD = np.array([1.0, -2.0]), np.array([0.1, -0.2])
F = np.array([0.0, 5.0, 0.0])   # tool-frame force on the surface [N]
SETTLE = 0.3
"""Wall seconds to wait before concluding that no command came (matched peers answer in ~1 ms)."""
DISCOVERY_S = 30.0
"""[s] at most for a service to appear in the graph: seconds on a loaded CI machine (returns at once otherwise)."""


class Rig:
    """The controller node and a fake plant in one executor."""

    def __init__(self, ctx, **params):
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from vsa_controller.node import QOS, VSAControllerNode
        self.JointState, self.WrenchStamped = JointState, WrenchStamped
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = VSAControllerNode(context=ctx, parameter_overrides=overrides)
        self.peer = rclpy.create_node('fake_plant', context=ctx)
        self.commands, self.states, self.errors = [], [], []
        self.peer.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                      lambda m: self.commands.append(np.array(m.data)), QOS)
        self.peer.create_subscription(JointState, '/vsa_controller/state', self.states.append, QOS)
        self.peer.create_subscription(JointState, '/vsa_controller/errors', self.errors.append, QOS)
        self.pub_js = self.peer.create_publisher(JointState, '/joint_states', QOS)
        self.pub_w = self.peer.create_publisher(WrenchStamped, '/ft_sensor/wrench', QOS)
        from rosgraph_msgs.msg import Clock
        self.Clock = Clock
        self.pub_clock = self.peer.create_publisher(Clock, '/clock', QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.peer)
        topics = ('/effort_controller/commands', '/vsa_controller/state', '/vsa_controller/errors')
        self.spin(lambda: self.pub_js.get_subscription_count() and self.pub_w.get_subscription_count()
                  and all(self.peer.count_publishers(t) for t in topics), 10.0)

    def spin(self, predicate, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not predicate():
            self.ex.spin_once(timeout_sec=0.005)
        return bool(predicate())

    @staticmethod
    def stamp(msg, t):
        ns = round(t * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9

    def js(self, t, q=Q, qd=QD, names=('joint1', 'joint2')):
        m = self.JointState(name=list(names), position=[float(v) for v in q], velocity=[float(v) for v in qd])
        self.stamp(m, t)
        self.pub_js.publish(m)

    def clock(self, t):
        """Publish /clock = t and spin until the node's sim clock reads it."""
        m = self.Clock()
        ns = round(t * 1e9)
        m.clock.sec, m.clock.nanosec = ns // 10**9, ns % 10**9
        self.pub_clock.publish(m)
        self.spin(lambda: self.node.get_clock().now().nanoseconds == ns, 5.0)

    def wrench(self, t, force=F, frame='tool'):
        m = self.WrenchStamped()
        self.stamp(m, t)
        m.header.frame_id = frame
        m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = (float(v) for v in force)
        self.pub_w.publish(m)

    def next_command(self, timeout=5.0):
        """Wait for one more command (and its state and errors messages); returns (tau, state dict) or None."""
        k = len(self.commands)
        if not self.spin(lambda: len(self.commands) > k and len(self.states) > k and len(self.errors) > k, timeout):
            return None
        s = self.states[k]
        stamp = (s.header.stamp.sec, s.header.stamp.nanosec)
        return self.commands[k], dict(zip(s.name, s.position)) | {'_stamp': stamp}

    def close(self):
        self.ex.shutdown()
        self.peer.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def rig(ros_context):
    # the fake plant's states are far from the task: the supervisor would trip (tested apart)
    r = Rig(ros_context, wrench_wait=0.02, **{'supervisor.enabled': False, 'gate.stamp_check_clock': False})
    try:
        yield r
    finally:
        r.close()


def core():
    from vsa_controller.config import build
    return build({})


def test_one_step_per_pair_at_the_stamp_whichever_arrives_second(rig):
    from vsa_controller.controller import Measurement
    from rclpy.parameter import Parameter
    ctrl, gains = core()
    state = ctrl.initial_state(gains)
    assert rig.node.set_parameters([Parameter('wrench_wait', value=1.0)])[0].successful
    for k, (t, wrench_first) in enumerate(((0.0125, False), (0.015, True), (7.3, False))):
        if wrench_first:
            rig.wrench(t)
            rig.spin(lambda: False, 0.05)
            assert len(rig.commands) == k, 'a wrench alone triggers nothing'
            rig.js(t)
        else:
            rig.js(t)
            rig.spin(lambda: False, 0.2)
            assert len(rig.commands) == k, 'a joint state waits for its wrench (up to wrench_wait)'
            rig.wrench(t)
        tau, st = rig.next_command()
        want = ctrl.step(gains, state, Measurement(t, Q, QD, ctrl.force_from_wrench(Q, F, t)))
        np.testing.assert_array_equal(tau, want.tau)
        ns = round(t * 1e9)
        assert st['_stamp'] == (ns // 10**9, ns % 10**9)
        assert st['beta_hat0'] == state.beta_hat[0]
        np.testing.assert_array_equal([st['s0'], st['s1']], want.diagnostics.s)
        err = rig.errors[k]
        assert list(err.name) == ['e_p', 'e_f'] and err.header.stamp == rig.states[k].header.stamp
        np.testing.assert_array_equal(err.position, [want.diagnostics.e_p[0], want.diagnostics.e_f[0]])
        state = want.state
    assert rig.spin(lambda: False, SETTLE) is False and len(rig.commands) == 3


def test_state_topic_layout():
    from vsa_controller.gains import Dims
    from vsa_controller.node import VSAControllerNode
    node = VSAControllerNode.__new__(VSAControllerNode)
    node.dims = Dims(2, 1, 1)
    assert node._state_names() == [
        'q0', 'q1', 'qd0', 'qd1', 'f_n0', 'e_p0', 'e_f0', 'r0', 'r1', 'r_dot0', 'r_dot1', 's0', 's1', 'z0', 'z1',
        'delta_r0', 'delta_r1', 'T_r0', 'T_r1', 'tau_raw0', 'tau_raw1', 'tau0', 'tau1', 'beta_hat0',
        'saturated', 'contact_lost', 'wrench_stale', 'hold', 'fault', 'compute_time', 'dropped_states',
        'delay_estimate', 'safe_mode', 'adaptation_frozen', 'rejected_inputs']


def test_extra_joints_are_ignored_and_order_is_by_name(rig):
    from vsa_controller.controller import Measurement
    ctrl, gains = core()
    rig.wrench(0.0)
    rig.js(0.0, q=[0.5, Q[1], Q[0]], qd=[9.0, QD[1], QD[0]], names=('gripper', 'joint2', 'joint1'))
    tau, st = rig.next_command()
    want = ctrl.step(gains, ctrl.initial_state(gains), Measurement(0.0, Q, QD, ctrl.force_from_wrench(Q, F, 0.0)))
    np.testing.assert_array_equal(tau, want.tau)
    assert (st['q0'], st['q1']) == tuple(Q)


def test_bad_joint_states_give_no_command_and_the_loop_goes_on(rig):
    limits = rig.node._ctrl.effort_limits
    bad = [dict(q=[np.nan, -2.0]), dict(qd=[0.0, np.inf]), dict(q=[1.0], qd=[0.0], names=('joint1',)),
           dict(names=('jointA', 'jointB')), dict(names=('joint1', 'joint1')), dict(q=[1.0, -2.0, 0.3])]
    for k, kwargs in enumerate(bad):
        t = 0.0025 * k
        rig.wrench(t)
        rig.js(t, **kwargs)
        assert rig.spin(lambda: bool(rig.commands), SETTLE) is False, f'command from bad state {kwargs}'
    rig.wrench(1.0)
    rig.js(1.0)
    tau, st = rig.next_command()
    assert st['wrench_stale'] == 0 and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= limits)


def test_saturation_and_singular_configuration_stay_finite_and_limited(rig):
    limits = rig.node._ctrl.effort_limits
    rig.wrench(0.0)
    rig.js(0.0)
    tau, st = rig.next_command()
    assert st['saturated'] == 1 and st['tau_raw1'] < -limits[1], 'the paper arm at (1, -2) asks for more than 60 N m'
    assert tau[1] == -limits[1] and np.all(np.abs(tau) <= limits)
    rig.wrench(0.0025)
    rig.js(0.0025, q=[1.0, 0.0])          # stretched arm: J_q singular
    tau, st = rig.next_command()
    assert st['fault'] == 1 and np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= limits)


def test_missing_wrench_uses_the_last_one_frozen_then_holds(rig):
    from vsa_controller.controller import Measurement
    ctrl, gains = core()
    s0 = ctrl.initial_state(gains)
    t0 = 0.5                                   # f_nd' != 0: the estimate moves
    rig.wrench(t0)
    rig.js(t0)
    _, st = rig.next_command()
    beta_1 = rig.node._state.beta_hat.copy()
    assert st['wrench_stale'] == 0 and beta_1[0] != s0.beta_hat[0]
    t = t0 + 0.04                              # 40 ms after the last wrench <= wrench_timeout 50 ms
    rig.js(t)
    tau, st = rig.next_command()
    first = ctrl.step(gains, s0, Measurement(t0, Q, QD, ctrl.force_from_wrench(Q, F, t0)))
    want = ctrl.step(gains, first.state, Measurement(t, Q, QD, ctrl.force_from_wrench(Q, F, t)),
                     freeze_adaptation=True)
    np.testing.assert_array_equal(tau, want.tau)
    assert st['wrench_stale'] == 1 and st['hold'] == 0
    np.testing.assert_array_equal(rig.node._state.beta_hat, beta_1)   # adaptation frozen
    rig.wrench(t0 + 0.2, frame='world')        # rejected: wrong frame
    rig.js(t0 + 0.2)                           # 200 ms after the last good wrench: hold
    tau, st = rig.next_command()
    np.testing.assert_array_equal(tau, ctrl.hold_torque(Q, QD, rig.node._value('hold_damping')))
    assert st['wrench_stale'] == 1 and st['hold'] == 1 and np.isnan(st['e_f0'])
    np.testing.assert_array_equal(rig.node._state.beta_hat, beta_1)


@pytest.fixture
def clocked_rig(ros_context):
    """A rig whose node runs on the fake plant's /clock (so a plant reset moves the clock back too)."""
    r = Rig(ros_context, wrench_wait=0.02, use_sim_time=True, **{'supervisor.enabled': False})
    try:
        yield r
    finally:
        r.close()


def test_wrenches_running_ahead_still_match_and_a_step_back_in_time_is_a_reset(clocked_rig):
    """A backlog delivers wrenches ahead of their joint states: each state must still find
    its own wrench (this used to be taken for a plant reset and clear the buffer). A joint
    state earlier than the previous one is a reset (the plant's clock went back with it):
    later-stamped wrenches are dropped."""
    rig = clocked_rig
    F2 = np.array([0.0, 9.0, 0.0])
    rig.clock(0.105)
    rig.wrench(0.1025)
    rig.wrench(0.105, force=F2)
    rig.spin(lambda: False, 0.05)
    rig.js(0.1025)
    first = rig.next_command()
    rig.js(0.105)
    second = rig.next_command()
    assert first is not None and second is not None
    assert first[1]['wrench_stale'] == 0.0 and second[1]['wrench_stale'] == 0.0
    ctrl, _ = core()
    assert first[1]['f_n0'] == pytest.approx(ctrl.force_from_wrench(Q, F, 0.1025)[0], abs=1e-12)
    assert second[1]['f_n0'] == pytest.approx(ctrl.force_from_wrench(Q, F2, 0.105)[0], abs=1e-12)
    # reset: back to t = 0; the old wrench of t = 0.105 must not serve a new state stamped 0.105
    rig.clock(0.0)
    rig.wrench(0.0)
    rig.js(0.0)
    assert rig.next_command() is not None
    rig.clock(0.105)
    rig.js(0.105)
    stale = rig.next_command()
    assert stale is not None and stale[1]['wrench_stale'] == 1.0


def test_a_stall_past_wrench_wait_still_uses_the_wrench_already_queued(rig):
    """The process is descheduled between taking a joint state and its wrench, longer than
    wrench_wait: the expired deadline must not pre-empt the wrench waiting in the queue
    (lockstep stays deterministic on a loaded machine)."""
    rig.js(0.0025)
    assert rig.spin(lambda: rig.node._pending is not None, 5.0)
    rig.wrench(0.0025)
    time.sleep(0.2)                        # > wrench_wait (0.05 s): the deadline passes unseen
    cmd = rig.next_command()
    assert cmd is not None and cmd[1]['wrench_stale'] == 0.0


def test_supervisor_trips_once_latches_the_safe_hold_and_resets_by_service(ros_context):
    """A tracking error beyond supervisor.max_e_p trips it: the command becomes the safe hold
    (finite, within the limits), ~/state says safe_mode, /diagnostics says ERROR, the log says
    so once; it stays tripped on good input until ~/reset_supervisor."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_srvs.srv import Trigger
    from vsa_controller.supervisor import make_limits, safe_torque
    rig = Rig(ros_context, wrench_wait=0.02, **{'supervisor.max_e_p': 0.001, 'gate.stamp_check_clock': False})
    try:
        diags = []
        rig.peer.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        ctrl, _ = core()
        for k in range(3):
            t = 0.0025 * (k + 1)
            rig.js(t)
            rig.wrench(t)
            tau, st = rig.next_command()
            assert st['safe_mode'] == 1.0
            np.testing.assert_allclose(tau, safe_torque(ctrl, Q, QD, t, make_limits({'max_e_p': 0.001})),
                                       rtol=1e-9, atol=1e-9)
            assert np.all(np.abs(tau) <= ctrl.effort_limits)
        assert rig.spin(lambda: any(d.status and d.status[0].level == DiagnosticStatus.ERROR for d in diags), 3.0)
        assert len(rig.node.trips) == 1 and 'e_p' in rig.node.trips[0]
        client = rig.peer.create_client(Trigger, 'vsa_controller/reset_supervisor')
        assert client.wait_for_service(timeout_sec=DISCOVERY_S)
        future = client.call_async(Trigger.Request())
        assert rig.spin(future.done, 5.0) and future.result().success
        assert not rig.node._sup.tripped
    finally:
        rig.close()


def rig_with(ros_context, **params):
    return Rig(ros_context, wrench_wait=0.02, **{'supervisor.enabled': False, 'gate.stamp_check_clock': False},
               **params)


def test_wrench_frame_and_convention_give_the_same_step_as_the_plants_own_wrench(ros_context):
    """A wrench measured in another URDF frame (link2), reporting the force on the sensor
    (minus the force on the surface), is the same measurement once wrench_frame and
    wrench_convention say so."""
    from vsa_controller.controller import Measurement
    ctrl, gains = core()
    R = ctrl.model.rotation_to_tool(Q, ctrl.model.frame_id('link2'))     # link2 -> tool
    f_link2 = -(R.T @ F)                                                 # on the sensor, in link2
    rig = rig_with(ros_context, wrench_frame='link2', wrench_convention='force_on_sensor')
    try:
        rig.wrench(0.5, force=f_link2, frame='link2')
        rig.js(0.5)
        tau, st = rig.next_command()
        want = ctrl.step(gains, ctrl.initial_state(gains), Measurement(0.5, Q, QD, ctrl.force_from_wrench(Q, F, 0.5)))
        np.testing.assert_allclose(tau, want.tau, rtol=1e-9, atol=1e-9)
        assert st['wrench_stale'] == 0
        rig.wrench(0.5025, force=f_link2, frame='tool')                  # not the configured frame: rejected
        rig.js(0.5025)
        _, st = rig.next_command()
        assert st['wrench_stale'] == 1 and rig.node.counters['rejected_wrenches'] == 1
    finally:
        rig.close()


def test_a_flipped_wrench_sign_is_reported_once(ros_context, capfd):
    """Pressing with the wrong convention reads a pulling normal force: one error says so."""
    rig = rig_with(ros_context, wrench_convention='force_on_sensor')   # but the fake plant sends force on the surface
    try:
        for k in range(45):
            t = 0.0025 * (k + 1)
            rig.wrench(t, force=np.array([8.0, 0.0, 0.0]))   # presses: f_n = -7.8 N as sent
            rig.js(t)
            assert rig.next_command() is not None
        rig.spin(lambda: False, 0.1)
    finally:
        rig.close()
    err = capfd.readouterr().err
    assert err.count('Is wrench_convention right') == 1, err[-2000:]


def test_stamp_tolerance_pairs_two_drivers_whose_stamps_differ(ros_context):
    """Joint state and wrench from two separate drivers never share a stamp: within
    stamp_tolerance the nearest wrench is this state's (not stale), but the adaptation
    runs on it only when it is fresh by gate.wrench_max_age (0.3 ms older here; the
    state is in contact, f_n about -1.6 N); without a tolerance every step takes the stale
    path (adaptation frozen)."""
    for tolerance, max_age, stale, frozen in ((0.001, 0.001, 0.0, 0.0), (0.001, 0.0, 0.0, 1.0),
                                              (0.0, 0.001, 1.0, 1.0)):
        rig = rig_with(ros_context, stamp_tolerance=tolerance, **{'gate.wrench_max_age': max_age})
        try:
            for k in range(3):
                t = 0.5 + 0.0025 * k
                rig.wrench(t - 0.0003)           # the F/T driver samples 0.3 ms earlier
                rig.js(t)
                _, st = rig.next_command()
                assert st['f_n0'] < -0.2, st['f_n0']
                assert (st['wrench_stale'], st['adaptation_frozen']) == (stale, frozen), (tolerance, max_age, k)
        finally:
            rig.close()


@pytest.mark.parametrize('law', ['hybrid_pi', 'robust_vsa'])
def test_the_law_parameter_selects_a_baseline_or_the_robust_law_in_the_node(ros_context, law):
    """law: <name> runs that law's step in the node (the same as vsa_controller.laws builds)."""
    from vsa_controller.config import STRUCTURAL_DEFAULTS
    from vsa_controller.controller import Measurement
    from vsa_controller.gains import defaults
    from vsa_controller.laws import build_law
    rig = rig_with(ros_context, law=law)
    try:
        rig.wrench(0.5)
        rig.js(0.5)
        tau, st = rig.next_command()
        ref = build_law(law, {**STRUCTURAL_DEFAULTS, **defaults(), 'law': law})
        f_n = ref.force_from_wrench(Q, F, 0.5)
        want = ref.step(ref.initial_state(), Measurement(0.5, Q, QD, f_n))
        np.testing.assert_allclose(tau, want.tau, rtol=1e-9, atol=1e-9)
        assert rig.node.get_parameter('law').value == law
    finally:
        rig.close()


def test_a_managed_controller_holds_until_active_and_again_when_deactivated(ros_context):
    """autostart false: unconfigured and inactive answer with the safe hold (hold_torque),
    active runs the law; transitions through the lifecycle services, as `ros2 lifecycle set`."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    ctrl, gains = core()
    rig = rig_with(ros_context, autostart=False)
    try:
        change = rig.peer.create_client(ChangeState, 'vsa_controller/change_state')
        get = rig.peer.create_client(GetState, 'vsa_controller/get_state')
        assert change.wait_for_service(timeout_sec=DISCOVERY_S) and get.wait_for_service(timeout_sec=DISCOVERY_S)

        def state():
            future = get.call_async(GetState.Request())
            assert rig.spin(future.done, 5.0)
            return future.result().current_state.label

        def transition(tid):
            future = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
            assert rig.spin(future.done, 5.0) and future.result().success

        hold = ctrl.hold_torque(Q, QD, 2.0)
        assert state() == 'unconfigured'
        rig.wrench(0.5)
        rig.js(0.5)
        tau, st = rig.next_command()
        np.testing.assert_allclose(tau, hold)
        assert st['hold'] == 1.0
        transition(Transition.TRANSITION_CONFIGURE)
        transition(Transition.TRANSITION_ACTIVATE)
        assert state() == 'active'
        rig.wrench(0.5025)
        rig.js(0.5025)
        tau, st = rig.next_command()
        assert st['hold'] == 0.0 and not np.allclose(tau, hold)
        transition(Transition.TRANSITION_DEACTIVATE)
        assert state() == 'inactive'
        rig.wrench(0.505)
        rig.js(0.505)
        tau, st = rig.next_command()
        assert st['hold'] == 1.0
        np.testing.assert_allclose(tau, hold)
    finally:
        rig.close()


def test_realtime_a_late_wake_that_finds_the_deadline_and_the_wrench_together_uses_the_wrench(ros_context):
    """Realtime: the wrench often lands a little after its joint state; a wake late enough to
    find wrench_wait expired and the wrench queued together serves the timer first, which
    must not answer with the previous wrench (under load that answered state after state
    stale until the supervisor's stale-wrench limit tripped)."""
    rig = Rig(ros_context, mode='realtime', wrench_wait=0.02,
              **{'supervisor.enabled': False, 'gate.stamp_check_clock': False})
    try:
        import vsa_controller.node as node_module
        assert node_module.__file__.startswith(str(Path(__file__).resolve().parents[1]))
        rig.js(0.0025)
        assert rig.spin(lambda: rig.node._pending is not None, 5.0)
        rig.wrench(0.0025)
        time.sleep(0.2)                        # > wrench_wait: the deadline passes unseen
        cmd = rig.next_command()
        assert cmd is not None and cmd[1]['wrench_stale'] == 0.0
        assert rig.node.counters['stale_wrench_steps'] == 0
    finally:
        rig.close()


def test_realtime_a_late_wake_after_the_grace_still_takes_the_queued_wrench(ros_context):
    """Realtime: wrench_wait expired in time and its grace began; the wrench came while the
    process was not running, and the next wake finds the grace's deadline and the wrench
    together. The deadline is served first, and it takes the queued wrench before it calls
    the wrench missing (without that, the state is answered with an older wrench)."""
    rig = Rig(ros_context, mode='realtime', wrench_wait=0.02,
              **{'supervisor.enabled': False, 'gate.stamp_check_clock': False})
    try:
        rig.js(0.0025)
        assert rig.spin(lambda: rig.node._pending is not None, 5.0)
        assert rig.spin(lambda: rig.node._grace, 5.0)       # the first deadline, seen in time
        rig.wrench(0.0025)
        time.sleep(0.2)                                     # > the grace: its deadline passes unseen
        cmd = rig.next_command()
        assert cmd is not None and cmd[1]['wrench_stale'] == 0.0
        assert rig.node.counters['stale_wrench_steps'] == 0
    finally:
        rig.close()


def test_the_kept_sim_time_reading_is_the_clocks_own(clocked_rig):
    """The node keeps its reading of sim time until the next /clock message is taken
    (_clock_now): at every point it reads what the clock itself says, and once sim time is
    off it follows the system clock again."""
    from rclpy.parameter import Parameter
    node = clocked_rig.node
    assert node._clock_now() is None, 'no /clock yet'
    for t in (0.5, 0.5025, 0.505, 0.2):           # (0.2: a plant reset takes sim time back)
        clocked_rig.clock(t)
        for _ in range(3):
            assert node._clock_now() == 1e-9 * node.get_clock().now().nanoseconds == pytest.approx(t, abs=1e-12)
    assert node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
    first = node._clock_now()
    time.sleep(0.002)
    assert node._clock_now() > first > 1e9, 'the system clock, read at every call'
