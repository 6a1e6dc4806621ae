"""Bags: the recorder writes the loop's topics over real DDS into a rosbag2 bag (MCAP) that
``rosbags`` reads back message for message; the per-step table comes from the bag by one
function; the launcher stops the recorder after the loop; a recorder that falls behind at the
end of a run loses nothing."""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

N_STEPS = 40
T = 0.0025
STATE_NAMES = (['q0', 'q1', 'qd0', 'qd1', 'f_n0', 'tau0', 'tau1', 'e_p0', 'e_f0', 's0', 's1',
                'delta_r0', 'delta_r1', 'beta_hat0', 'beta_hat1', 'saturated', 'contact_lost', 'wrench_stale'])
TRUTH_NAMES = ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y']


def stamp_of(k: int):
    from builtin_interfaces.msg import Time
    ns = round(k * T * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def state_values(k: int) -> list[float]:
    """A distinct, exactly representable value per (step, field)."""
    return [k + 0.125 * i for i in range(len(STATE_NAMES) - 3)] + [0.0, float(k % 2), 0.0]


class FakeLoop:
    """Nodes named like the loop's, in ``namespace``, publishing its topics with the loop's QoS."""

    def __init__(self, ctx, namespace: str = '/'):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray

        from vsa_plant_sim.node import STATE_QOS
        self.plant = rclpy.create_node('vsa_plant_sim', namespace=namespace, context=ctx)
        self.ctrl = rclpy.create_node('vsa_controller', namespace=namespace, context=ctx)
        p, c = self.plant, self.ctrl
        self.pubs = {
            'clock': p.create_publisher(Clock, '/clock', STATE_QOS),
            'wrench': p.create_publisher(WrenchStamped, 'ft_sensor/wrench', STATE_QOS),
            'truth': p.create_publisher(JointState, '~/ground_truth', STATE_QOS),
            'js': p.create_publisher(JointState, 'joint_states', STATE_QOS),
            'diag': p.create_publisher(DiagnosticArray, '/diagnostics', 10),
            'state': c.create_publisher(JointState, '~/state', STATE_QOS),
            'errors': c.create_publisher(JointState, '~/errors', STATE_QOS),
            'cmd': c.create_publisher(Float64MultiArray, 'effort_controller/commands', STATE_QOS),
            'cmd_stamped': c.create_publisher(JointState, 'effort_controller/commands_stamped', STATE_QOS),
            'extra': c.create_publisher(Float64, '~/extra', STATE_QOS),   # found in the graph
        }
        self.JointState, self.Clock, self.WrenchStamped = JointState, Clock, WrenchStamped
        self.Float64MultiArray, self.Float64 = Float64MultiArray, Float64

    def publish_step(self, k: int, truth: bool = True) -> None:
        JointState, st = self.JointState, stamp_of(k)
        self.pubs['clock'].publish(self.Clock(clock=st))
        w = self.WrenchStamped()
        w.header.stamp, w.wrench.force.x = st, -float(k)
        self.pubs['wrench'].publish(w)
        if truth:
            gt = JointState(name=TRUTH_NAMES, position=[k + 0.5 * i for i in range(len(TRUTH_NAMES))])
            gt.header.stamp = st
            self.pubs['truth'].publish(gt)
        js = JointState(name=['joint1', 'joint2'], position=[0.1 * k, 0.2], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        js.header.stamp = st
        self.pubs['js'].publish(js)
        v = state_values(k)
        s = JointState(name=STATE_NAMES, position=v)
        s.header.stamp = st
        self.pubs['state'].publish(s)
        e = JointState(name=['e_p0', 'e_f0'], position=[v[7], v[8]])
        e.header.stamp = st
        self.pubs['errors'].publish(e)
        self.pubs['cmd'].publish(self.Float64MultiArray(data=v[5:7]))
        cs = JointState(name=['joint1', 'joint2'], effort=v[5:7])
        cs.header.stamp = st
        self.pubs['cmd_stamped'].publish(cs)
        self.pubs['extra'].publish(self.Float64(data=float(k)))

    def destroy(self) -> None:
        self.plant.destroy_node()
        self.ctrl.destroy_node()


def test_recorder_bag_reads_back_with_rosbags_and_gives_the_table(ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosbags.rosbag2 import Reader

    from vsa_tools.bag import TYPESTORE, bag_path, recording_from_bag
    from vsa_tools.recorder import RecorderNode
    from vsa_tools.recording import Recording
    ns = '/arm1'
    out = tmp_path / 'run.npz'
    rec = RecorderNode(context=ros_context, namespace=ns,
                       parameter_overrides=[Parameter('output', value=str(out)), Parameter('scenario', value='fake'),
                                            Parameter('topics', value='custom/thing')])   # configured: any node's
    loop, decoy = FakeLoop(ros_context, ns), FakeLoop(ros_context, '/arm2')   # another arm: not recorded
    other = rclpy.create_node('other', namespace=ns, context=ros_context)
    from std_msgs.msg import String
    pub_thing = other.create_publisher(String, 'custom/thing', 10)
    ex = SingleThreadedExecutor(context=ros_context)
    for node in (rec, loop.plant, loop.ctrl, decoy.plant, decoy.ctrl, other):
        ex.add_node(node)
    try:
        def spin_until(pred, timeout=20.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not pred():
                ex.spin_once(timeout_sec=0.01)
            return pred()
        extra = f'{ns}/vsa_controller/extra'
        thing = f'{ns}/custom/thing'
        assert spin_until(lambda: extra in rec.counts and pub_thing.get_subscription_count() and all(
            p.get_subscription_count() >= 1 for p in [*loop.pubs.values(), decoy.pubs['clock']])), rec.counts
        assert all(p.get_subscription_count() == 0 for n, p in decoy.pubs.items() if n not in ('clock', 'diag'))
        for k in range(N_STEPS):
            loop.publish_step(k, truth=k != N_STEPS - 1)   # the last step lacks its ground truth
            decoy.publish_step(k)
            pub_thing.publish(String(data=f'step {k}'))
            ex.spin_once(timeout_sec=0.0)
        assert spin_until(lambda: rec.counts[f'{ns}/vsa_controller/state'] == N_STEPS
                          and rec.counts[extra] == N_STEPS and rec.counts['/clock'] == 2 * N_STEPS
                          and rec.counts[thing] == N_STEPS), rec.counts
        ex.remove_node(rec)
        path = rec.save()
    finally:
        ex.shutdown()
        loop.destroy()
        decoy.destroy()
        other.destroy_node()
        rec.destroy_node()
    assert rec.bag_path == bag_path(out) == tmp_path / 'run_bag'
    assert (tmp_path / 'run_bag' / 'metadata.yaml').is_file() and list((tmp_path / 'run_bag').glob('*.mcap'))

    # the bag, read with rosbags alone
    with Reader(tmp_path / 'run_bag') as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        truth = [TYPESTORE.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == f'{ns}/vsa_plant_sim/ground_truth']
        assert reader.connections[0].msgdef.data, 'the MCAP schema carries the message definition'
    assert topics == {'/clock': 'rosgraph_msgs/msg/Clock', f'{ns}/joint_states': 'sensor_msgs/msg/JointState',
                      f'{ns}/ft_sensor/wrench': 'geometry_msgs/msg/WrenchStamped',
                      f'{ns}/vsa_plant_sim/ground_truth': 'sensor_msgs/msg/JointState',
                      f'{ns}/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
                      f'{ns}/effort_controller/commands_stamped': 'sensor_msgs/msg/JointState',
                      f'{ns}/vsa_controller/errors': 'sensor_msgs/msg/JointState',
                      f'{ns}/vsa_controller/state': 'sensor_msgs/msg/JointState',
                      '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray', extra: 'std_msgs/msg/Float64',
                      thing: 'std_msgs/msg/String'}
    # both arms publish /clock (global): twice the steps; everything else of this arm once per step
    assert counts.pop('/clock') == 2 * N_STEPS and counts.pop('/diagnostics') == 0
    assert counts.pop(f'{ns}/vsa_plant_sim/ground_truth') == N_STEPS - 1
    assert set(counts.values()) == {N_STEPS}, counts
    assert [m.header.stamp.nanosec for m in truth[:3]] == [0, 2_500_000, 5_000_000]
    np.testing.assert_array_equal(truth[3].position, [3 + 0.5 * i for i in range(7)])

    # the table, derived from the bag, saved beside it, and read back
    table = recording_from_bag(tmp_path / 'run_bag')
    saved = Recording.load(path)
    assert len(table) == len(saved) == N_STEPS
    np.testing.assert_array_equal(table['t'], np.round(np.arange(N_STEPS) * T * 1e9) * 1e-9)
    for name, cols in (('q', [0, 1]), ('f_n', [4]), ('tau', [5, 6]), ('beta_hat', [13, 14])):
        want = np.array([np.array(state_values(k))[cols] for k in range(N_STEPS)])
        np.testing.assert_array_equal(table[name], want, err_msg=name)
        np.testing.assert_array_equal(saved[name], want, err_msg=name)
    np.testing.assert_array_equal(table['contact_lost'], np.arange(N_STEPS) % 2)
    np.testing.assert_array_equal(table['truth_phi'][:-1], np.arange(N_STEPS - 1) + 2.0)
    assert np.isnan(table['truth_phi'][-1])
    m = table.meta
    assert (m['rows_without_truth'], m['unanswered_joint_states'], m['commands_differing_from_state_tau'],
            m['commands'], m['stamped_commands'], m['errors_messages']) == (1, 0, 0, N_STEPS, N_STEPS, N_STEPS)
    assert m['namespace'] == ns and m['scenario'] == 'fake' and saved.meta['scenario'] == 'fake'


def test_recording_from_bag_counts_a_command_that_differs_from_the_state(tmp_path, capsys):

    from vsa_tools.bag import TYPESTORE, BagWriter, recording_from_bag
    JointState = TYPESTORE.types['sensor_msgs/msg/JointState']
    Header = TYPESTORE.types['std_msgs/msg/Header']
    Time = TYPESTORE.types['builtin_interfaces/msg/Time']
    bag = BagWriter(tmp_path / 'b', {'namespace': '/'})
    for topic in ('/vsa_controller/state', '/vsa_plant_sim/ground_truth', '/effort_controller/commands_stamped'):
        bag.add(topic, 'sensor_msgs/msg/JointState')

    def msg(k, names, pos=(), effort=()):
        st = stamp_of(k)
        return TYPESTORE.serialize_cdr(JointState(Header(Time(st.sec, st.nanosec), ''), names, np.array(pos, float),
                                                  np.array([], float), np.array(effort, float)),
                                       'sensor_msgs/msg/JointState')
    for k in range(3):
        v = state_values(k)
        bag.write('/vsa_controller/state', k, msg(k, STATE_NAMES, v))
        bag.write('/vsa_plant_sim/ground_truth', k, msg(k, TRUTH_NAMES, [0.0] * 7))
        effort = v[5:7] if k != 1 else [0, 0]
        bag.write('/effort_controller/commands_stamped', k, msg(k, ['joint1', 'joint2'], (), effort))
    bag.close()
    rec = recording_from_bag(tmp_path / 'b')
    assert len(rec) == 3 and rec.meta['commands_differing_from_state_tau'] == 1 and rec.meta['rows_without_truth'] == 0
    from vsa_tools.bag import main
    assert main([str(tmp_path / 'b'), '--out', str(tmp_path / 't.npz')]) == 0
    assert '3 steps' in capsys.readouterr().out and (tmp_path / 't.csv').is_file()
    with pytest.raises(SystemExit, match='1'):
        main([str(tmp_path / 'missing')])
    with pytest.raises(ValueError, match='msgtype'):
        BagWriter(tmp_path / 'c').add('/x', 'no_such_msgs/msg/Thing')


def test_launcher_stops_the_recorder_after_the_loop(tmp_path):
    from vsa_tools.launch import Launch
    order: list[tuple[str, str]] = []

    class Proc:
        def __init__(self, name):
            self.name, self.returncode = name, None

        def poll(self):
            return self.returncode

        def send_signal(self, signum):
            order.append(('signal', self.name))

        def wait(self, timeout=None):
            order.append(('exited', self.name))
            self.returncode = 0
            return 0
    launch = Launch('paper_case1', record=tmp_path / 'r.npz', output_dir=tmp_path)
    assert launch.bag == tmp_path / 'r_bag'
    assert f"bag:='{tmp_path / 'r_bag'}'" in launch.command('vsa_recorder')
    launch.procs = {n: Proc(n) for n in ('vsa_plant_sim', 'vsa_recorder', 'vsa_controller')}
    assert launch.stop() == {'vsa_plant_sim': 0, 'vsa_recorder': 0, 'vsa_controller': 0}
    assert order.index(('signal', 'vsa_recorder')) > max(order.index(('exited', n))
                                                         for n in ('vsa_plant_sim', 'vsa_controller'))


def test_a_recorder_that_lags_at_the_end_of_a_run_loses_no_ground_truth(tmp_path, ros_context):
    """The paper runs' lost rows: a recorder descheduled just before the plant reached ``duration``
    had not yet got the plant's last samples when the plant process exited, and nothing was left
    to resend them (the controller, still alive, resent its own). Made deterministic with
    SIGSTOP: at t = 0.9 s of 1 s the controller is stopped (the lockstep loop waits), then the
    recorder; the controller resumes and the loop runs to its end while the recorder is stopped.
    The plant must then still be there, waiting for the recorder's acknowledgements, and end
    once the recorder resumes, with every row recorded."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from vsa_plant_sim.node import STATE_QOS
    from vsa_tools.launch import Launch
    from vsa_tools.recording import Recording
    now = [-1.0]

    def on_state(m):
        now[0] = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
    node = rclpy.create_node('test_observer', context=ros_context)
    # an observer the lockstep plant waits for (it reads what the recorder reads), so it hears state 0 on
    for topic in ('joint_states', 'vsa_plant_sim/ground_truth'):
        node.create_subscription(JointState, topic, on_state, STATE_QOS)
    node.create_subscription(WrenchStamped, 'ft_sensor/wrench', lambda _m: None, STATE_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    launch = Launch('paper_case1', mode='lockstep', duration=1.0, record=tmp_path / 'r.npz',
                    output_dir=tmp_path / 'logs', observers=2)
    try:
        launch.start()
        plant, rec, ctrl = (launch.procs[n] for n in ('vsa_plant_sim', 'vsa_recorder', 'vsa_controller'))
        end = time.monotonic() + 60
        while now[0] < 0.9 and plant.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.001)
        os.kill(ctrl.pid, signal.SIGSTOP)
        try:
            assert 0.9 <= now[0] < 0.99 and plant.poll() is None, f'the loop is not near its end (t = {now[0]})'
            time.sleep(0.3)   # the recorder catches up with everything so far
            os.kill(rec.pid, signal.SIGSTOP)
        finally:
            os.kill(ctrl.pid, signal.SIGCONT)
        try:
            while now[0] < 0.997 and time.monotonic() < end:   # the last state (t_399 = 0.9975 s) is out
                ex.spin_once(timeout_sec=0.001)
            time.sleep(0.5)
            waited = plant.poll() is None
        finally:
            os.kill(rec.pid, signal.SIGCONT)
        assert waited, 'the plant exited while its reader (the stopped recorder) had not acknowledged its samples'
        assert plant.wait(timeout=30) == 0
    finally:
        launch.stop()
        ex.shutdown()
        node.destroy_node()
    r = Recording.load(tmp_path / 'r.npz')
    assert len(r) == 400 and r.meta['rows_without_truth'] == 0 and r.meta['unanswered_joint_states'] == 0, r.meta
