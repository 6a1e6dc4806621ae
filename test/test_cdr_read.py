"""vsa_shared.cdr_read: JointState and WrenchStamped read from their serialized bytes give
the typesupport's own message, field by field, on random messages (any names, including
non-ASCII and empty ones, any lengths, NaN and infinities, any frame id); bytes that do not
read as one give None, and ``read`` then falls back to the typesupport."""
from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from vsa_shared.cdr_read import JointStateLayout, JointStateView, WrenchStampedView, joint_state, read, wrench_stamped

doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
names = st.text(alphabet=st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'), max_size=12)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))


def same_floats(a, b) -> bool:
    a, b = list(a), list(b)
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


@st.composite
def joint_states(draw) -> JointState:
    msg = JointState(name=draw(st.lists(names, max_size=5)), position=draw(st.lists(doubles, max_size=5)),
                     velocity=draw(st.lists(doubles, max_size=5)), effort=draw(st.lists(doubles, max_size=5)))
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(stamps)
    msg.header.frame_id = draw(names)
    return msg


@settings(max_examples=150, deadline=None)
@given(joint_states())
def test_a_joint_state_reads_as_the_typesupport_deserializes_it(msg):
    data = serialize_message(msg)
    view = joint_state(data)
    ref = deserialize_message(data, JointState)
    assert isinstance(view, JointStateView)
    assert (view.header.stamp.sec, view.header.stamp.nanosec) == (ref.header.stamp.sec, ref.header.stamp.nanosec)
    assert view.header.frame_id == ref.header.frame_id
    assert view.name == list(ref.name)
    for field in ('position', 'velocity', 'effort'):
        got = getattr(view, field)
        assert got.typecode == 'd' and same_floats(got, getattr(ref, field)), field
    assert isinstance(read(data, JointState), JointStateView)


@settings(max_examples=100, deadline=None)
@given(stamps, names, st.lists(doubles, min_size=6, max_size=6))
def test_a_wrench_reads_as_the_typesupport_deserializes_it(stamp, frame, values):
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = values
    data = serialize_message(msg)
    view = wrench_stamped(data)
    ref = deserialize_message(data, WrenchStamped)
    assert isinstance(view, WrenchStampedView)
    assert (view.header.stamp.sec, view.header.stamp.nanosec, view.header.frame_id) == (
        ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)
    rf, rt = ref.wrench.force, ref.wrench.torque
    assert same_floats([*view.wrench.force, *view.wrench.torque], [rf.x, rf.y, rf.z, rt.x, rt.y, rt.z])


def test_bytes_that_do_not_read_give_none_and_read_falls_back():
    msg = JointState(name=['joint1', 'joint2'], position=[0.1, 0.2], velocity=[0.3, 0.4])
    data = serialize_message(msg)
    assert joint_state(data[:30]) is None, 'cut short'
    assert joint_state(b'\x01\x00' + data[2:]) is None, 'big-endian encapsulation'
    huge = bytearray(data)
    huge[16:20] = (10**6).to_bytes(4, 'little')          # a name count past the end
    assert joint_state(bytes(huge)) is None
    assert wrench_stamped(serialize_message(WrenchStamped())[:20]) is None
    # a big-endian writer's joint state (stamp 1 s 2 ns, no names): not read here, and read()
    # hands it to the typesupport, which reads the encapsulation itself
    big = (b'\x00\x00\x00\x00' + (1).to_bytes(4, 'big') + (2).to_bytes(4, 'big') + (1).to_bytes(4, 'big')
           + b'\x00\x00\x00\x00' + b'\x00' * 16)
    assert joint_state(big) is None
    back = read(big, JointState)
    assert isinstance(back, JointState) and (back.header.stamp.sec, back.header.stamp.nanosec) == (1, 2)
    js = read(data, JointState)
    assert isinstance(js, JointStateView) and list(js.position) == [0.1, 0.2] and js.name == ['joint1', 'joint2']


@settings(max_examples=150, deadline=None)
@given(joint_states(), joint_states(), st.booleans())
def test_a_learned_layout_reads_what_the_field_reader_reads_or_nothing(first, other, same_shape):
    """JointStateLayout learned from one message reads another as joint_state does whenever
    it answers; it answers for every message that differs only in its stamp and numbers,
    and refuses one whose names, frame_id or sequence lengths differ."""
    if same_shape:          # the same writer: only the stamp and the numbers change
        other = JointState(header=other.header, name=list(first.name),
                           position=[v for v, _ in zip(list(other.position) * 6 + [0.5] * 5, first.position)],
                           velocity=[v for v, _ in zip(list(other.velocity) * 6 + [0.25] * 5, first.velocity)],
                           effort=[v for v, _ in zip(list(other.effort) * 6 + [1.0] * 5, first.effort)])
        other.header.frame_id = first.header.frame_id
    layout = JointStateLayout(serialize_message(first))
    assert layout.names == list(first.name)
    data = serialize_message(other)
    got, view = layout.read(data), joint_state(data)
    same = (list(other.name) == list(first.name) and other.header.frame_id == first.header.frame_id
            and [len(other.position), len(other.velocity), len(other.effort)]
            == [len(first.position), len(first.velocity), len(first.effort)])
    assert (got is not None) == same
    if got is not None:
        sec, nanosec, position, velocity = got
        assert (sec, nanosec) == (view.header.stamp.sec, view.header.stamp.nanosec)
        assert same_floats(position, view.position) and same_floats(velocity, view.velocity)


def test_a_layout_refuses_what_does_not_read():
    msg = JointState(name=['joint1', 'joint2'], position=[0.1, 0.2], velocity=[0.3, 0.4])
    data = serialize_message(msg)
    layout = JointStateLayout(data)
    assert layout.read(data) is not None
    assert layout.read(data[:-1]) is None, 'cut short'
    assert layout.read(b'\x01\x00' + data[2:]) is None, 'big-endian encapsulation'
    a, b, _ = layout._parts[-1]                         # the efforts' count
    moved = bytearray(data)
    moved[a:b] = (1).to_bytes(4, 'little')
    assert layout.read(bytes(moved)) is None
    padded = bytearray(data)                            # frame_id '' is 1 byte (its NUL) at 16: 3 bytes of padding
    padded[17:20] = b'\xff\xfe\xfd'
    assert layout.read(bytes(padded)) == layout.read(data), 'padding is not part of the layout'
    for bad in (data[:30], b'\x01\x00' + data[2:]):
        try:
            JointStateLayout(bad)
        except ValueError:
            continue
        raise AssertionError('learned a layout from bytes that do not read')


@settings(max_examples=100, deadline=None)
@given(stamps, names, names, st.lists(doubles, min_size=6, max_size=6), st.booleans())
def test_a_learned_wrench_layout_reads_what_the_field_reader_reads_or_nothing(stamp, frame, other_frame, values,
                                                                            same_frame):
    from vsa_shared.cdr_read import WrenchLayout
    first = WrenchStamped()
    first.header.frame_id = frame
    layout = WrenchLayout(serialize_message(first))
    assert layout.frame_id == frame
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame if same_frame else other_frame
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = values
    data = serialize_message(msg)
    got, view = layout.read(data), wrench_stamped(data)
    assert (got is not None) == (msg.header.frame_id == frame)
    if got is not None:
        assert got[:2] == (view.header.stamp.sec, view.header.stamp.nanosec)
        assert same_floats(got[2], [*view.wrench.force, *view.wrench.torque])
    assert layout.read(data[:20]) is None
