"""Reading the two sensor messages of a control loop straight from their serialized bytes.

A node that takes its inputs as Python messages pays, for each one, the middleware's
conversion into a C message and rclpy's conversion of that into Python objects (a
``sensor_msgs/JointState`` about 10 us in a tight loop, two to three times that in a
control loop whose caches went cold between periods). A subscription created with
``raw=True`` hands over the serialized bytes instead; ``joint_state`` and ``wrench`` read
the few fields a controller needs from them with ``struct`` and return light views with
the messages' attribute names (``header.stamp.sec``, ``name``, ``position``, ...).

The encoding is the one every ROS 2 middleware writes for these types: the 4-byte
encapsulation header (plain CDR, little-endian: ``00 01``), then the fields in order,
each primitive aligned to its size (at most 8) counted from the end of that header;
a string is a uint32 length (with the terminating NUL) and its bytes; a sequence a
uint32 count and its elements. Anything else (another encapsulation, a big-endian
writer, bytes that do not add up) returns None, and the caller falls back to the
typesupport (``rclpy.serialization.deserialize_message``), so a reader gets what it would
have got either way. Tests compare both on random messages.

A writer of joint states sends the same frame_id, names and sequence lengths every time:
``JointStateLayout`` learns where the numbers lie from one message and reads the next ones
with a few byte comparisons and two struct calls (1.2 us against 5.4 us for reading every
field, two joints, in a tight loop); ``WrenchLayout`` does the same for a wrench.
"""
from __future__ import annotations

import struct
import sys
from array import array
from typing import Any, NamedTuple

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

_CDR_LE = b'\x00\x01'
_LITTLE = sys.byteorder == 'little'
"""array('d') reads native order: on a big-endian host every message goes to the typesupport."""
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_XYZ2 = struct.Struct('<6d')


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Stamp
    frame_id: str


class JointStateView(NamedTuple):
    """The fields of a sensor_msgs/JointState (position, velocity, effort as array('d'), the
    type rclpy's own message holds them in)."""

    header: Header
    name: list[str]
    position: array
    velocity: array
    effort: array


class Vector3View(NamedTuple):
    x: float
    y: float
    z: float


class WrenchView(NamedTuple):
    force: Vector3View
    torque: Vector3View


class WrenchStampedView(NamedTuple):
    """The fields of a geometry_msgs/WrenchStamped."""

    header: Header
    wrench: WrenchView


def _string(data: bytes, at: int) -> tuple[str, int]:
    """The string at ``at`` (aligned to 4 first) and the offset after it."""
    at += -(at - 4) % 4
    size = _U32.unpack_from(data, at)[0]
    at += 4
    end = at + size
    if size == 0 or end > len(data) or data[end - 1] != 0:
        raise ValueError('not a string')
    return data[at:end - 1].decode(), end


def _header(data: bytes) -> tuple[Header, int]:
    if len(data) < 16 or data[:2] != _CDR_LE or not _LITTLE:
        raise ValueError('not little-endian CDR')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    frame_id, at = _string(data, 12)
    return Header(Stamp(sec, nanosec), frame_id), at


def _joint_state_fields(data: bytes, parts: list[tuple[int, int]] | None = None
                        ) -> tuple[Header, list[str], list[tuple[int, int]]]:
    """A serialized sensor_msgs/JointState's header, names and (count, offset of the values)
    of its position, velocity and effort sequences (each count aligned to 4, its elements to
    8); with ``parts`` given, the (start, end) of the bytes that fix its layout appended to
    it (the frame_id, the names' count, each name, each sequence's count; not the padding
    between them). ValueError, struct.error or UnicodeDecodeError when the bytes do not add up."""
    header, at = _header(data)
    keep = parts is not None
    if keep:
        parts.append((12, at))
    at += -(at - 4) % 4
    count = _U32.unpack_from(data, at)[0]
    if keep:
        parts.append((at, at + 4))
    at += 4
    if count > len(data):
        raise ValueError('too many names')
    names = []
    for _ in range(count):
        begin = at + -(at - 4) % 4 if keep else at
        name, at = _string(data, at)
        names.append(name)
        if keep:
            parts.append((begin, at))
    seqs = []
    for _ in range(3):
        at += -(at - 4) % 4
        count = _U32.unpack_from(data, at)[0]
        if keep:
            parts.append((at, at + 4))
        at += 4
        if count:
            at += -(at - 4) % 8
        seqs.append((count, at))
        at += 8 * count
        if at > len(data):
            raise ValueError('sequence past the end')
    return header, names, seqs


def joint_state(data: bytes) -> JointStateView | None:
    """A serialized sensor_msgs/JointState as a JointStateView (None: see the module docstring)."""
    try:
        header, names, ((n_p, p_at), (n_v, v_at), (n_e, e_at)) = _joint_state_fields(data)
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    # (array('d') reads native order: little-endian, _header checked)
    return JointStateView(header, names, array('d', data[p_at:p_at + 8 * n_p]), array('d', data[v_at:v_at + 8 * n_v]),
                          array('d', data[e_at:e_at + 8 * n_e]))


class JointStateLayout:
    """Where the stamp, positions and velocities lie in the serialized JointStates of one
    writer that keeps its frame_id, names and sequence lengths (a driver's or a simulator's
    joint_states), learned from one of them (``data``; ValueError when it does not read as a
    JointState). ``read`` then takes a message of the same layout with a few byte
    comparisons and two struct calls instead of reading every field: the encapsulation,
    the length, and every byte of the frame_id, the names and the sequences' counts must be
    the learned ones (the alignment padding between them is not compared: writers leave
    whatever their buffer held there), so the numbers lie where they lay (``names``: the
    joint names they belong to). A message of any other layout reads as None (the caller
    reads it field by field)."""

    def __init__(self, data: bytes) -> None:
        parts: list[tuple[int, int]] = []
        try:
            _, names, seqs = _joint_state_fields(data, parts)
        except (struct.error, UnicodeDecodeError) as err:
            raise ValueError(f'not a JointState: {err}') from err
        (n_p, p_at), (n_v, v_at), _ = seqs
        self.names = names
        self._size = len(data)
        self._parts = tuple((a, b, data[a:b]) for a, b in parts)
        self._p, self._v = (struct.Struct(f'<{n_p}d'), p_at), (struct.Struct(f'<{n_v}d'), v_at)

    def read(self, data: bytes) -> tuple[int, int, tuple[float, ...], tuple[float, ...]] | None:
        """(sec, nanosec, positions, velocities) of ``data`` when it has this layout, else None."""
        if len(data) != self._size or data[:2] != _CDR_LE or not _LITTLE:
            return None
        for a, b, part in self._parts:
            if data[a:b] != part:
                return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        (p, p_at), (v, v_at) = self._p, self._v
        return sec, nanosec, p.unpack_from(data, p_at), v.unpack_from(data, v_at)


class WrenchLayout:
    """JointStateLayout's counterpart for a WrenchStamped: learned from one message
    (``data``; ValueError when it does not read as one), ``read`` takes a message with the
    same frame_id (``frame_id``) and length with a byte comparison and two struct calls."""

    def __init__(self, data: bytes) -> None:
        try:
            header, at = _header(data)
        except (struct.error, UnicodeDecodeError) as err:
            raise ValueError(f'not a WrenchStamped: {err}') from err
        at += -(at - 4) % 8
        if at + _XYZ2.size > len(data):
            raise ValueError('not a WrenchStamped: too short')
        self.frame_id = header.frame_id
        self._size, self._at = len(data), at
        self._frame_end = 16 + _U32.unpack_from(data, 12)[0]
        self._frame = data[12:self._frame_end]

    def read(self, data: bytes) -> tuple[int, int, tuple[float, ...]] | None:
        """(sec, nanosec, (force x, y, z, torque x, y, z)) of ``data`` when it has this
        layout, else None."""
        if len(data) != self._size or data[:2] != _CDR_LE or data[12:self._frame_end] != self._frame or not _LITTLE:
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec, nanosec, _XYZ2.unpack_from(data, self._at)


def wrench_stamped(data: bytes) -> WrenchStampedView | None:
    """A serialized geometry_msgs/WrenchStamped as a WrenchStampedView (None: see the module
    docstring)."""
    try:
        header, at = _header(data)
        at += -(at - 4) % 8
        fx, fy, fz, tx, ty, tz = _XYZ2.unpack_from(data, at)
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    return WrenchStampedView(header, WrenchView(Vector3View(fx, fy, fz), Vector3View(tx, ty, tz)))


def read(data: bytes, msg_type: type) -> Any:
    """``data`` (serialized ``msg_type``) as a view for JointState and WrenchStamped or,
    when it does not read as one (or for any other type), the message the typesupport
    deserializes."""
    reader = _READERS.get(msg_type)
    view = reader(data) if reader is not None else None
    return view if view is not None else deserialize_message(data, msg_type)


_READERS: dict[type, Any] = {JointState: joint_state, WrenchStamped: wrench_stamped}

__all__ = ['JointStateLayout', 'JointStateView', 'WrenchLayout', 'WrenchStampedView', 'joint_state', 'read',
           'wrench_stamped']
