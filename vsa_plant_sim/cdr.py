"""CDR bytes of the messages on the plant's hot path, built and read without message objects.

At 400 Hz the plant's share of a core went largely to rclpy's conversions between Python
message objects and C structures (each property setter type-checks in Python; a
trajectory_msgs/JointTrajectory take built some twenty objects), not to DDS. So the plant
publishes the serialized bytes of its state messages (rclpy's ``publish`` takes ``bytes``)
and takes its commands raw (``raw=True``), with the fixed layouts here:

- :class:`ClockEncoder`, :class:`WrenchEncoder`, :class:`JointStateEncoder`: a message with
  its constant parts (frame_id, joint names, sequence lengths) serialized once; each
  ``encode`` packs only the stamp and the numbers into a copy of that template.
- :func:`decode_joint_state`, :func:`decode_joint_trajectory`, :func:`decode_float64_array`:
  the fields a command carries, read straight from the bytes; :class:`CommandReader` the
  same, with the layout of a stream of like commands remembered.

The encoding is classic CDR (OMG CDR / XCDR1, what ROS 2's DDS layers put on the wire): a
4-byte encapsulation header (0x00 0x01 = little endian, 0x00 0x00 = big endian, then two
option bytes), then the fields in order, each primitive aligned to its own size counted
from the end of that header; a string is a uint32 length (with the terminating NUL), the
bytes and the NUL; a sequence a uint32 count and its elements. A decoder raises
ValueError for any other encapsulation or a malformed buffer (the caller can fall back to
the middleware's deserializer); the node checks the encoders against the middleware's own
serializer once at start and publishes message objects if they differ. No rclpy here.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

ENCAPSULATION = b'\x00\x01\x00\x00'
"""CDR, little endian, no options: the header of every message built here."""
_HEADER = 4
_STAMP = struct.Struct('<iI')


class _Template:
    """A CDR buffer under construction: constant fields appended, variable ones reserved."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)

    def align(self, size: int) -> None:
        self.buf += bytes(-(len(self.buf) - _HEADER) % size)

    def uint32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack('<I', v)

    def string(self, s: str) -> None:
        raw = s.encode('utf-8')
        self.uint32(len(raw) + 1)
        self.buf += raw + b'\x00'

    def reserve(self, size: int, count: int) -> int:
        """Room for ``count`` primitives of ``size`` bytes; their offset."""
        if count:
            self.align(size)
        at = len(self.buf)
        self.buf += bytes(size * count)
        return at

    def header(self, frame_id: str) -> int:
        """std_msgs/Header with a reserved stamp; the stamp's offset."""
        at = self.reserve(4, 2)
        self.string(frame_id)
        return at

    def doubles(self, count: int) -> int:
        """A float64 sequence of ``count`` values; their offset."""
        self.uint32(count)
        return self.reserve(8, count)


class ClockEncoder:
    """rosgraph_msgs/Clock."""

    def __init__(self) -> None:
        t = _Template()
        self._at = t.reserve(4, 2)
        self._template = bytes(t.buf)

    def encode(self, sec: int, nanosec: int) -> bytes:
        buf = bytearray(self._template)
        _STAMP.pack_into(buf, self._at, sec, nanosec)
        return bytes(buf)


class WrenchEncoder:
    """geometry_msgs/WrenchStamped with a fixed frame_id."""

    def __init__(self, frame_id: str) -> None:
        t = _Template()
        self._stamp = t.header(frame_id)
        self._values = t.reserve(8, 6)
        self._template = bytes(t.buf)
        self._pack = struct.Struct('<6d').pack_into

    def encode(self, sec: int, nanosec: int, force: Sequence[float], torque: Sequence[float]) -> bytes:
        """force (3,) [N], torque (3,) [N m] in the header's frame."""
        buf = bytearray(self._template)
        _STAMP.pack_into(buf, self._stamp, sec, nanosec)
        self._pack(buf, self._values, *force, *torque)
        return bytes(buf)


class JointStateEncoder:
    """sensor_msgs/JointState with fixed frame_id, names and sequence lengths (0 = empty)."""

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int,
                 frame_id: str = '') -> None:
        t = _Template()
        self._stamp = t.header(frame_id)
        t.uint32(len(names))
        for name in names:
            t.string(name)
        self.sizes = (n_position, n_velocity, n_effort)
        self._at = [t.doubles(n) for n in self.sizes]
        self._packs = [struct.Struct(f'<{n}d').pack_into for n in self.sizes]
        self._template = bytes(t.buf)

    def encode(self, sec: int, nanosec: int, position: Sequence[float] = (), velocity: Sequence[float] = (),
               effort: Sequence[float] = ()) -> bytes:
        """The sequences must have the lengths given at construction (struct.error otherwise)."""
        buf = bytearray(self._template)
        _STAMP.pack_into(buf, self._stamp, sec, nanosec)
        for pack, at, values in zip(self._packs, self._at, (position, velocity, effort)):
            pack(buf, at, *values)
        return bytes(buf)


# --- reading ------------------------------------------------------------------------------
class _Reader:
    """A cursor over one CDR message; ValueError on anything unexpected."""

    def __init__(self, data: bytes) -> None:
        if len(data) < _HEADER or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError(f'not a plain CDR message (encapsulation {bytes(data[:2]).hex()})')
        self.data, self.pos = data, _HEADER
        self.e = '<' if data[1] == 1 else '>'

    def _take(self, size: int, count: int) -> int:
        if count:
            self.pos += -(self.pos - _HEADER) % size
        at = self.pos
        self.pos += size * count
        if self.pos > len(self.data):
            raise ValueError(f'CDR message of {len(self.data)} bytes ends within a field at byte {at}')
        return at

    def uint32(self) -> int:
        return struct.unpack_from(self.e + 'I', self.data, self._take(4, 1))[0]

    def int32(self) -> int:
        return struct.unpack_from(self.e + 'i', self.data, self._take(4, 1))[0]

    def stamp_ns(self) -> int:
        """builtin_interfaces Time or Duration (int32 sec, uint32 nanosec) in integer nanoseconds."""
        sec, nanosec = struct.unpack_from(self.e + 'iI', self.data, self._take(4, 2))
        return sec * 1_000_000_000 + nanosec

    def string(self) -> str:
        n = self.uint32()
        at = self._take(1, n)
        if n == 0 or self.data[at + n - 1] != 0:
            raise ValueError(f'CDR string at byte {at} is not NUL-terminated')
        try:
            return bytes(self.data[at:at + n - 1]).decode('utf-8')
        except UnicodeDecodeError as e:
            raise ValueError(f'CDR string at byte {at}: {e}') from None

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.uint32())]

    def doubles(self) -> tuple[float, ...]:
        n = self.uint32()
        if n > len(self.data):
            raise ValueError(f'CDR sequence of {n} doubles in a message of {len(self.data)} bytes')
        return struct.unpack_from(f'{self.e}{n}d', self.data, self._take(8, n))

    def header_ns(self) -> int:
        """std_msgs/Header: its stamp [ns] (the frame_id is read past)."""
        ns = self.stamp_ns()
        self.string()
        return ns


class JointStateFields(NamedTuple):
    """What a sensor_msgs/JointState carries: stamp [ns], names, the three sequences."""

    stamp_ns: int
    name: list[str]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class TrajectoryFields(NamedTuple):
    """What a trajectory_msgs/JointTrajectory carries for an effort command: stamp [ns],
    joint_names, and per point its effort and time_from_start [ns]."""

    stamp_ns: int
    joint_names: list[str]
    efforts: list[tuple[float, ...]]
    time_from_start_ns: list[int]


def decode_joint_state(data: bytes) -> JointStateFields:
    r = _Reader(data)
    return JointStateFields(r.header_ns(), r.strings(), r.doubles(), r.doubles(), r.doubles())


def decode_joint_trajectory(data: bytes) -> TrajectoryFields:
    return _joint_trajectory(_Reader(data))


def _joint_trajectory(r: _Reader) -> TrajectoryFields:
    stamp, names = r.header_ns(), r.strings()
    efforts, delays = [], []
    for _ in range(r.uint32()):
        r.doubles(), r.doubles(), r.doubles()          # positions, velocities, accelerations
        efforts.append(r.doubles())
        delays.append(r.stamp_ns())
    return TrajectoryFields(stamp, names, efforts, delays)


class _Layout(NamedTuple):
    """Where the numbers of a message of one byte layout are: its length, its encapsulation
    header, the bytes between the stamp and the efforts (frame_id, names, the other sequences,
    the effort count), the names, the efforts' struct and offset, and the Duration after them
    (-1: none). Every byte up to the end of the last field is either compared or a number."""

    size: int
    head: bytes
    middle: bytes
    names: tuple[str, ...]
    efforts: struct.Struct
    at: int
    tail: int


class CommandReader:
    """The command decoders with the previous message's layout remembered: a command whose
    bytes around its stamp and numbers are those of the previous one (a controller's stream:
    same frame_id, joint names and sequence lengths) is read with two unpacks; any other
    goes through :func:`decode_joint_state` / :func:`decode_joint_trajectory` and sets the
    layout for the next. Same results as those, always."""

    def __init__(self) -> None:
        self._state: _Layout | None = None
        self._trajectory: _Layout | None = None

    @staticmethod
    def _hit(k: _Layout | None, data: bytes) -> bool:
        return k is not None and len(data) == k.size and data[:_HEADER] == k.head and data[12:k.at] == k.middle

    @staticmethod
    def _stamp(data: bytes) -> int:
        sec, nanosec = _STAMP.unpack_from(data, _HEADER)
        return sec * 1_000_000_000 + nanosec

    def joint_state(self, data: bytes) -> JointStateFields:
        k = self._state
        if self._hit(k, data):
            return JointStateFields(self._stamp(data), list(k.names), (), (), k.efforts.unpack_from(data, k.at))
        r = _Reader(data)
        stamp, names, position, velocity = r.header_ns(), r.strings(), r.doubles(), r.doubles()
        effort = r.doubles()
        if r.e == '<' and not position and not velocity and effort:
            at = r.pos - 8 * len(effort)
            self._state = _Layout(len(data), bytes(data[:_HEADER]), bytes(data[12:at]), tuple(names),
                                  struct.Struct(f'<{len(effort)}d'), at, -1)
        return JointStateFields(stamp, names, position, velocity, effort)

    def joint_trajectory(self, data: bytes) -> TrajectoryFields:
        k = self._trajectory
        if self._hit(k, data):
            sec, nanosec = _STAMP.unpack_from(data, k.tail)
            return TrajectoryFields(self._stamp(data), list(k.names), [k.efforts.unpack_from(data, k.at)],
                                    [sec * 1_000_000_000 + nanosec])
        r = _Reader(data)
        fields = _joint_trajectory(r)
        if r.e == '<' and len(fields.efforts) == 1 and fields.efforts[0]:
            n = len(fields.efforts[0])
            at = r.pos - 8 - 8 * n                      # (the efforts end where the Duration starts)
            self._trajectory = _Layout(len(data), bytes(data[:_HEADER]), bytes(data[12:at]),
                                       tuple(fields.joint_names), struct.Struct(f'<{n}d'), at, r.pos - 8)
        return fields


def decode_float64_array(data: bytes) -> tuple[float, ...]:
    """std_msgs/Float64MultiArray: its data (the layout is read past)."""
    r = _Reader(data)
    for _ in range(r.uint32()):                        # layout.dim: label, size, stride
        r.string(), r.uint32(), r.uint32()
    r.uint32()                                         # layout.data_offset
    return r.doubles()
