"""The plant's CDR encoders and decoders (vsa_plant_sim.cdr) against the middleware's own
serializer (rclpy.serialization) and an independent CDR implementation (rosbags, what the
recorder's bag reader uses), and the hot-path command gate against the array gate."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsa_plant_sim import cdr
from vsa_plant_sim.command_gate import gate_command, gate_efforts

rclpy_serialization = pytest.importorskip('rclpy.serialization')
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

serialize, deserialize = rclpy_serialization.serialize_message, rclpy_serialization.deserialize_message
fast = settings(max_examples=150, deadline=None)
floats = st.floats(allow_nan=False, width=64)
names_st = st.lists(st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=12), max_size=9)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 999_999_999))


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _joint_state(names, stamp, frame_id, position, velocity, effort) -> JointState:
    m = JointState(name=list(names), position=list(position), velocity=list(velocity), effort=list(effort))
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame_id
    return m


@fast
@given(names_st, stamps, st.text(max_size=8).filter(lambda s: '\x00' not in s), st.data())
def test_joint_state_bytes_read_back_as_the_message(names, stamp, frame_id, data):
    sizes = [data.draw(st.sampled_from([0, len(names)])) for _ in range(3)]
    values = [data.draw(st.lists(floats, min_size=n, max_size=n)) for n in sizes]
    raw = cdr.JointStateEncoder(names, *sizes, frame_id=frame_id).encode(*stamp, *values)
    assert deserialize(raw, JointState) == _joint_state(names, stamp, frame_id, *values)
    m = _typestore().deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    assert (m.name, m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == (names, frame_id, *stamp)
    for got, want in zip((m.position, m.velocity, m.effort), values):
        assert list(got) == want


@fast
@given(stamps, st.lists(floats, min_size=6, max_size=6))
def test_wrench_and_clock_bytes_read_back_as_the_messages(stamp, v):
    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec = stamp
    w.header.frame_id = 'tool'
    (w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y,
     w.wrench.torque.z) = v
    assert deserialize(cdr.WrenchEncoder('tool').encode(*stamp, v[:3], v[3:]), WrenchStamped) == w
    c = Clock()
    c.clock.sec, c.clock.nanosec = stamp
    assert deserialize(cdr.ClockEncoder().encode(*stamp), Clock) == c
    assert _typestore().deserialize_cdr(cdr.ClockEncoder().encode(*stamp), 'rosgraph_msgs/msg/Clock').clock.sec \
        == stamp[0]


@fast
@given(names_st, stamps, st.data())
def test_decoded_joint_state_equals_the_serialized_message(names, stamp, data):
    values = [data.draw(st.lists(floats, max_size=4)) for _ in range(3)]
    got = cdr.decode_joint_state(serialize(_joint_state(names, stamp, 'f', *values)))
    assert got.stamp_ns == stamp[0] * 1_000_000_000 + stamp[1] and got.name == names
    assert [list(got.position), list(got.velocity), list(got.effort)] == values


@fast
@given(names_st, stamps, st.lists(st.tuples(st.lists(floats, max_size=3), st.lists(floats, max_size=3),
                                            st.lists(floats, max_size=3), stamps), max_size=3))
def test_decoded_trajectory_equals_the_serialized_message(names, stamp, points):
    m = JointTrajectory(joint_names=names)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    for positions, velocities, effort, (sec, nanosec) in points:
        p = JointTrajectoryPoint(positions=positions, velocities=velocities, accelerations=effort[:1], effort=effort)
        p.time_from_start.sec, p.time_from_start.nanosec = sec, nanosec
        m.points.append(p)
    got = cdr.decode_joint_trajectory(serialize(m))
    assert got.stamp_ns == stamp[0] * 1_000_000_000 + stamp[1] and got.joint_names == names
    assert [list(e) for e in got.efforts] == [p[2] for p in points]
    assert got.time_from_start_ns == [s * 1_000_000_000 + n for _, _, _, (s, n) in points]


@fast
@given(st.lists(floats, max_size=5), st.lists(st.tuples(st.text(max_size=5).filter(lambda s: '\x00' not in s),
                                                          st.integers(0, 2**32 - 1)), max_size=2))
def test_decoded_array_equals_the_serialized_message(values, dims):
    m = Float64MultiArray(data=values)
    m.layout.dim = [MultiArrayDimension(label=label, size=n, stride=n) for label, n in dims]
    m.layout.data_offset = 3
    assert list(cdr.decode_float64_array(serialize(m))) == values


def test_big_endian_bytes_are_read_and_other_encodings_refused():
    ts = _typestore()
    msg = ts.types['sensor_msgs/msg/JointState'](
        header=ts.types['std_msgs/msg/Header'](stamp=ts.types['builtin_interfaces/msg/Time'](sec=3, nanosec=7),
                                              frame_id='x'),
        name=['a', 'b'], position=np.array([1.5, -2.0]), velocity=np.array([]), effort=np.array([4.0, 5.0]))
    big = ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState', little_endian=False)
    got = cdr.decode_joint_state(big)
    assert (got.stamp_ns, got.name, got.position, got.velocity, got.effort) == \
        (3_000_000_007, ['a', 'b'], (1.5, -2.0), (), (4.0, 5.0))
    with pytest.raises(ValueError, match='encapsulation'):
        cdr.decode_joint_state(b'\x00\x07\x00\x00' + big[4:])      # XCDR2: not read here
    with pytest.raises(ValueError, match='ends within'):
        cdr.decode_joint_state(big[:-4])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(width=64), min_size=0, max_size=4), st.lists(st.floats(0.0, 1e3), min_size=2, max_size=2))
def test_hot_path_gate_gives_the_array_gate_verdict(u, limits):
    tau, reason, clamped = gate_efforts(u, limits)
    verdict = gate_command(u, np.array(limits))
    assert (tau is None) == (verdict.tau is None) and (reason is None) == (verdict.reason is None)
    if tau is None:
        assert reason.split(' = ')[0].split(' (')[0] == verdict.reason.split(' = ')[0].split(' (')[0]
    else:
        assert tau == verdict.tau.tolist() and clamped == bool(verdict.clamped.any())
        assert all(math.isfinite(v) for v in tau)


@fast
@given(st.lists(st.tuples(st.sampled_from([['joint1', 'joint2'], ['joint2', 'joint1'], ['j1', 'j2'], ['joint1']]),
                          st.sampled_from(['', 'a']), stamps, st.lists(floats, min_size=1, max_size=2),
                          st.sampled_from([[], [0.5]]), stamps, st.integers(1, 2)), min_size=1, max_size=8))
def test_the_layout_remembering_reader_equals_the_plain_decoders(commands):
    """A stream of commands whose layouts repeat, change and come back (names swapped or of
    another length, a frame_id, positions, a second point, other lengths of efforts)."""
    reader = cdr.CommandReader()
    for names, frame_id, stamp, effort, positions, tfs, n_points in commands:
        js = _joint_state(names, stamp, frame_id, positions, [], effort)
        assert reader.joint_state(serialize(js)) == cdr.decode_joint_state(serialize(js))
        m = JointTrajectory(joint_names=names)
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
        m.header.frame_id = frame_id
        for _ in range(n_points):
            p = JointTrajectoryPoint(positions=positions, effort=effort)
            p.time_from_start.sec, p.time_from_start.nanosec = tfs
            m.points.append(p)
        raw = serialize(m)
        assert reader.joint_trajectory(raw) == cdr.decode_joint_trajectory(raw)
        assert reader.joint_trajectory(raw) == cdr.decode_joint_trajectory(raw)      # (a remembered layout)
