"""vsa_shared.raw_message and the controller's outgoing messages (vsa_controller.node_messages):
patched serialized bytes read back, through the typesupport, as the message filled the
ordinary way, on random stamps and values (NaN and infinities too)."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from vsa_controller.node_messages import EffortArray, ScheduledEffort, StampedValues
from vsa_shared.raw_message import RawTemplate, doubles_slot, time_slot

doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
NAMES = ['joint1', 'joint2', 'elbow_joint']


def same_floats(a, b) -> bool:
    """Equal entry by entry, NaN equal to NaN (the bytes are copied, never computed)."""
    a, b = list(a), list(b)
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


@settings(max_examples=60, deadline=None)
@given(stamps, st.lists(doubles, min_size=3, max_size=3), st.integers(1, 3))
def test_stamped_values_read_back_as_the_message(stamp, values, size):
    names, values = NAMES[:size], values[:size]
    for field in ('effort', 'position'):
        raw, plain = StampedValues(names, field), StampedValues(names, field, raw=False)
        assert raw.raw is not None, 'a template on this middleware'
        for _ in range(2):          # patched twice over: nothing of the first fill stays behind
            data = raw.fill(stamp, values)
            msg = plain.fill(stamp, values)
            back = deserialize_message(data, JointState)
            assert (back.header.stamp.sec, back.header.stamp.nanosec) == stamp
            assert list(back.name) == names and same_floats(getattr(back, field), values)
            other = 'position' if field == 'effort' else 'effort'
            assert list(getattr(back, other)) == [] and list(back.velocity) == []
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == stamp
            assert same_floats(getattr(msg, field), values)
            values = [v * 2.0 for v in values]


@settings(max_examples=60, deadline=None)
@given(stamps, st.tuples(st.integers(0, 100), st.integers(0, 999_999_999)), st.lists(doubles, min_size=2, max_size=2))
def test_scheduled_effort_reads_back_as_the_message(stamp, time_from_start, effort):
    raw, plain = ScheduledEffort(NAMES[:2]), ScheduledEffort(NAMES[:2], raw=False)
    back = deserialize_message(raw.fill(stamp, time_from_start, effort), JointTrajectory)
    msg = plain.fill(stamp, time_from_start, effort)
    for m in (back, msg):
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == stamp
        assert list(m.joint_names) == NAMES[:2] and len(m.points) == 1
        p = m.points[0]
        assert (p.time_from_start.sec, p.time_from_start.nanosec) == time_from_start
        assert same_floats(p.effort, effort) and list(p.positions) == [] and list(p.velocities) == []


@settings(max_examples=40, deadline=None)
@given(st.lists(doubles, min_size=2, max_size=2))
def test_effort_array_reads_back_as_the_message(values):
    back = deserialize_message(EffortArray(2).fill(values), Float64MultiArray)
    assert same_floats(back.data, values) and list(back.layout.dim) == [] and back.layout.data_offset == 0
    assert same_floats(EffortArray(2, raw=False).fill(values).data, values)


def test_the_bytes_end_where_the_message_does_and_strict_readers_take_them():
    """serialize_message leaves a few bytes of its size estimate after the message; the
    middleware sends only the content, and rosbags (the recorder's reader) refuses anything
    longer. Each template is exactly as long as rosbags' own serialization of the message."""
    from vsa_tools.bag import TYPESTORE
    cases = [
        (StampedValues(NAMES[:2], 'effort').fill((12, 345), [1.5, -2.25]), 'sensor_msgs/msg/JointState'),
        (StampedValues([f's{i}' for i in range(35)], 'position').fill((1, 2), [0.5] * 35),
         'sensor_msgs/msg/JointState'),
        (ScheduledEffort(NAMES[:2]).fill((3, 4), (0, 2_500_000), [1.0, -1.0]), 'trajectory_msgs/msg/JointTrajectory'),
        (EffortArray(2).fill([1.0, -1.0]), 'std_msgs/msg/Float64MultiArray'),
    ]
    for data, msgtype in cases:
        msg = TYPESTORE.deserialize_cdr(data, msgtype)        # (raises on a size mismatch)
        assert len(TYPESTORE.serialize_cdr(msg, msgtype)) == len(data), msgtype
    msg = JointState(name=NAMES[:2], effort=[1.5, -2.25])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    assert deserialize_message(cases[0][0], JointState) == msg
    assert len(cases[0][0]) < len(serialize_message(msg)), 'serialize_message does leave bytes after the message'


def test_a_slot_that_cannot_be_placed_is_refused():
    proto = JointState(name=['a'])
    with pytest.raises(ValueError, match='effort'):      # a setter that writes nothing there
        RawTemplate(proto, {}, {'effort': (lambda m, v: None, lambda m: list(m.effort), 1)})
    with pytest.raises(ValueError, match='not one contiguous run|not found'):
        RawTemplate(JointState(name=['a', 'b']), {},
                    {'mixed': (lambda m, v: (setattr(m, 'position', [v[0]]), setattr(m, 'effort', [v[1]])),
                               lambda m: [m.position[0], m.effort[0]], 2)})
    RawTemplate(JointState(name=['a']), {'stamp': time_slot(lambda m: m.header.stamp)},
                {'effort': doubles_slot(lambda m: m, 'effort', 1)})
