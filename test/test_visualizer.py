"""The visualizer node over real DDS: a late subscriber gets robot_description (transient local);
the MarkerArray in `world` carries the geometry of vsa_tools.markers for the newest joint state,
ground-truth phi and controller state it heard."""
from __future__ import annotations

import time

import numpy as np
import pytest

from vsa_shared.paths import resolve

pytestmark = pytest.mark.ros


def test_visualizer_publishes_description_and_markers_of_what_it_hears(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray

    from vsa_tools.markers import ArmKinematics, SurfaceGeometry, surface_line
    from vsa_tools.visualizer import LATCHED, VisualizerNode
    ns = '/arm1'
    viz = VisualizerNode(context=ros_context, namespace=ns, parameter_overrides=[Parameter('rate', value=50.0)])
    peer = rclpy.create_node('peer', namespace=ns, context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(viz)
    ex.add_node(peer)
    got: dict[str, list] = {'urdf': [], 'markers': []}
    try:
        def spin_until(pred, timeout=20.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not pred():
                ex.spin_once(timeout_sec=0.01)
            return pred()
        spin_until(lambda: False, timeout=0.3)   # subscribe late: transient local still delivers the description
        peer.create_subscription(String, 'robot_description', got['urdf'].append, LATCHED)
        peer.create_subscription(MarkerArray, 'vsa_visualizer/markers', got['markers'].append, 10)
        pubs = {t: peer.create_publisher(JointState, t, 10)
                for t in ('joint_states', 'vsa_plant_sim/ground_truth', 'vsa_controller/state')}
        pub_wrench = peer.create_publisher(WrenchStamped, 'ft_sensor/wrench', 10)
        assert spin_until(lambda: got['urdf'] and all(p.get_subscription_count() for p in [*pubs.values(), pub_wrench]))
        q, phi, f_n, e_f = [1.1, -1.9], 1.0, -12.0, -2.0
        for k in range(3):
            stamp = (0, 2_500_000 * k)
            outgoing = (('vsa_plant_sim/ground_truth', JointState(name=['r_f', 'phi'], position=[0.0, phi])),
                        ('vsa_controller/state', JointState(name=['f_n0', 'e_f0'], position=[f_n, e_f])),
                        ('joint_states', JointState(name=['joint2', 'joint1'], position=[q[1], q[0] + 0.01 * k])))
            for topic, msg in outgoing:
                msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
                pubs[topic].publish(msg)
            assert spin_until(lambda s=stamp: viz._drawn_stamp == s)
        n = len(got['markers'])
        assert spin_until(lambda: len(got['markers']) > n)
        frame_state = {m.ns: m for m in got['markers'][-1].markers}   # f_n from the controller's state
        w = WrenchStamped()   # the same push measured by the sensor: -12 N along n_hat, in the tool frame
        w.header.frame_id = 'tool'
        R = ArmKinematics(resolve('package://vsa_control/urdf/two_link_arm.urdf'),
                          ['joint1', 'joint2']).frame_rotation(np.array([q[0] + 0.02, q[1]]))
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in R.T @ (-24.0 * np.array(
            [-np.sin(phi), np.cos(phi), 0.0])))
        pub_wrench.publish(w)
        assert spin_until(lambda: viz._wrench is not None)
        n = len(got['markers'])
        assert spin_until(lambda: len(got['markers']) > n)
    finally:
        ex.shutdown()
        peer.destroy_node()
        viz.destroy_node()
    assert got['urdf'][0].data == resolve('package://vsa_control/urdf/two_link_arm.urdf').read_text()
    frame = {m.ns: m for m in got['markers'][-1].markers}
    assert all(m.header.frame_id == 'world' for m in frame.values())
    q_last = np.array([q[0] + 0.02, q[1]])
    pts = ArmKinematics(resolve('package://vsa_control/urdf/two_link_arm.urdf'), ['joint1', 'joint2']).points(q_last)
    xyz = {ns: np.array([[p.x, p.y, p.z] for p in m.points]) for ns, m in frame.items()}
    assert frame['links'].type == Marker.LINE_LIST and frame['surface'].type == Marker.CUBE
    np.testing.assert_allclose(xyz['links'], pts[[0, 1, 1, 2]], rtol=0, atol=1e-12)
    assert len(xyz['tool_path']) == 3   # one point per joint state drawn
    np.testing.assert_allclose(xyz['tool_path'][-1], pts[-1], rtol=0, atol=1e-12)
    geom = SurfaceGeometry(center=(0.0, 0.0), r_fe=0.0008)   # paper_case1's plant surface
    np.testing.assert_allclose(xyz['surface_face'], surface_line(geom, phi), rtol=0, atol=1e-12)
    n_hat = np.array([-np.sin(phi), np.cos(phi), 0.0])
    for name, f in (('f_n', -24.0), ('f_nd', f_n - e_f)):   # measured: the sensor's, once it is heard
        np.testing.assert_allclose(xyz[name], [pts[-1], pts[-1] + 0.004 * f * n_hat], rtol=0, atol=1e-12)
    before = np.array([[p.x, p.y, p.z] for p in frame_state['f_n'].points])
    np.testing.assert_allclose(before, [pts[-1], pts[-1] + 0.004 * f_n * n_hat], rtol=0, atol=1e-12)
    yaw = 2 * np.arctan2(frame['surface'].pose.orientation.z, frame['surface'].pose.orientation.w)
    assert yaw == pytest.approx(phi, abs=1e-12)


def test_bad_parameters_are_refused_with_the_field(ros_context):
    from rclpy.parameter import Parameter

    from vsa_tools.visualizer import VisualizerNode
    for name, value in (('rate', 0.0), ('path_length', 1), ('force_scale', -1.0)):
        with pytest.raises(ValueError, match=name):
            VisualizerNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_launcher_markers_start_the_visualizer_as_an_observer(tmp_path):
    from vsa_tools.launch import Launch, run
    from vsa_tools.recording import Recording
    launch = Launch('paper_case1', record=tmp_path / 'x.npz', markers=True)
    assert 'wait_for_state_subscribers:=2.0' in launch.command('vsa_controller')
    assert 'wait_for_observers:=2.0' in launch.command('vsa_plant_sim')
    assert any(a.startswith('params_file:=') for a in launch.command('vsa_visualizer'))
    res = run('paper_case1', mode='lockstep', duration=0.5, record=tmp_path / 'r.npz', output_dir=tmp_path / 'logs',
              timeout=90, markers=True)
    assert res.returncode == 0 and res.exit_codes['vsa_visualizer'] == 0, res
    rec = Recording.load(res.recording)
    assert len(rec) == 200 and rec.meta['rows_without_truth'] == 0 and rec.meta['unanswered_joint_states'] == 0
    assert 'vsa_visualizer ready' in (tmp_path / 'logs' / 'vsa_visualizer.log').read_text()


def test_rviz_config_shows_what_the_visualizer_publishes():
    import ast

    import yaml

    from vsa_shared.paths import SOURCE_ROOT
    from vsa_tools.markers import LABELS
    doc = yaml.safe_load((SOURCE_ROOT / 'rviz' / 'vsa.rviz').read_text())
    vm = doc['Visualization Manager']
    assert vm['Global Options']['Fixed Frame'] == 'world'
    displays = {d['Class']: d for d in vm['Displays']}
    robot = displays['rviz_default_plugins/RobotModel']['Description Topic']
    assert robot['Value'] == '/robot_description' and robot['Durability Policy'] == 'Transient Local'
    markers = displays['rviz_default_plugins/MarkerArray']
    assert markers['Topic']['Value'] == '/vsa_visualizer/markers'
    assert set(markers['Namespaces']) == set(LABELS)   # every namespace the scene draws
    setup = ast.parse((SOURCE_ROOT / 'setup.py').read_text())
    assert "glob('rviz/*.rviz')" in ast.unparse(setup) and 'vsa_tools.visualizer:main' in ast.unparse(setup)
