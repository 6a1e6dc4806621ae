"""A message published as its serialized bytes, with only the numbers that change patched in.

A node that sends the same message every period, where only stamps and a fixed number of
float64 values change (the controller's commands, ~/errors, ~/state), pays rclpy's
conversion of the whole Python message (names, nested messages) and the typesupport's
serialization at every publish: tens of microseconds per message in a control loop.
``RawTemplate`` serializes a prototype once with the message's own typesupport, finds
where each changing field lies in those bytes (it writes unique sentinel values into
them and looks for them), and from then on patches the new values into a copy of those
bytes with ``struct.pack_into``; rclpy publishes ``bytes`` as an already serialized
message (``Publisher.publish``). The layout is not written by hand: it is the
typesupport's own, and the template is checked at construction by deserializing patched
bytes and comparing every slot (``ValueError`` if the message does not fit: a caller
falls back to publishing the message itself). Lengths of sequences and strings must not
change between publishes (that is what "template" means here). The bytes end where the
message does, as on the wire (``serialize_message`` leaves a few bytes of its size
estimate after it, which strict readers such as rosbags refuse).

Slots: ``times`` are builtin_interfaces Time or Duration fields (int32 sec, uint32
nanosec), ``doubles`` are float64 sequences of a fixed length (or float64 fields of
length 1), each given as a setter on the prototype and, for the check, a getter.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message

TimeSetter = Callable[[Any, int, int], None]
"""Sets (sec, nanosec) of one Time/Duration field of the message."""
TimeGetter = Callable[[Any], tuple[int, int]]
DoublesSetter = Callable[[Any, Sequence[float]], None]
DoublesGetter = Callable[[Any], Sequence[float]]

_TIME = struct.Struct('<iI')


def _sentinel_time(i: int) -> tuple[int, int]:
    return 0x2BAD0000 + 7919 * i, 987_000_000 + 104_729 * i


def _sentinel_double(i: int, j: int) -> float:
    return math.pi * 1e-250 * (1.0 + 0.001 * i) * (1.0 + 1e-6 * j) + 1e-300 * (i * 1000 + j)


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:
        raise ValueError(f'{what}: not found exactly once in the serialized prototype')
    return at


class RawTemplate:
    """Serialized bytes of ``prototype`` with patchable ``times`` and ``doubles`` slots.

    prototype: a message of its final layout (names, frame ids, sequence lengths set);
    it is used (and changed) for the check at construction only.
    times: name -> (setter, getter) of a Time/Duration field.
    doubles: name -> (setter, getter, length) of a float64 sequence of that length.
    ``bytes(values)`` returns the serialized message with ``values`` (name -> (sec,
    nanosec) or a sequence of floats) patched in; slots not given keep their last value.
    ValueError when the prototype is not little-endian CDR or a slot cannot be placed.
    """

    def __init__(self, prototype: Any, times: Mapping[str, tuple[TimeSetter, TimeGetter]],
                 doubles: Mapping[str, tuple[DoublesSetter, DoublesGetter, int]]) -> None:
        self.msg_type = type(prototype)
        for i, (setter, _get) in enumerate(times.values()):
            setter(prototype, *_sentinel_time(i))
        for i, (setter, _get, size) in enumerate(doubles.values()):
            setter(prototype, [_sentinel_double(i, j) for j in range(size)])
        data = serialize_message(prototype)
        if data[:2] != b'\x00\x01':
            raise ValueError(f'{self.msg_type.__name__}: serialized as {data[:2].hex()}, not little-endian CDR')
        self._times: dict[str, int] = {}
        for i, name in enumerate(times):
            self._times[name] = _find_once(data, _TIME.pack(*_sentinel_time(i)), f'{name} (time)')
        self._doubles: dict[str, tuple[int, struct.Struct]] = {}
        for i, (name, (_set, _get, size)) in enumerate(doubles.items()):
            if size == 0:
                self._doubles[name] = (0, struct.Struct('<'))     # nothing to patch
                continue
            at = _find_once(data, struct.pack('<d', _sentinel_double(i, 0)), f'{name}[0]')
            packed = struct.pack(f'<{size}d', *(_sentinel_double(i, j) for j in range(size)))
            if data[at:at + len(packed)] != packed:
                raise ValueError(f'{name}: its {size} values are not one contiguous run')
            self._doubles[name] = (at, struct.Struct(f'<{size}d'))
        self._buf = bytearray(data[:self._content_end(data)])
        self._check(prototype, times, doubles)

    def _content_end(self, data: bytes) -> int:
        """Where the message's content ends: ``serialize_message`` returns a buffer longer than
        the message (the typesupport's size estimate; the middleware itself sends only the
        content), and strict readers (rosbags) refuse the rest. The shortest prefix that still
        reads back as the same message."""
        whole = deserialize_message(data, self.msg_type)
        end = len(data)
        while end > 4:
            try:
                if deserialize_message(data[:end - 1], self.msg_type) != whole:
                    break
            except Exception:       # (the typesupport's own error for a buffer cut short)
                break
            end -= 1
        return end

    def _check(self, prototype: Any, times: Mapping[str, tuple[TimeSetter, TimeGetter]],
               doubles: Mapping[str, tuple[DoublesSetter, DoublesGetter, int]]) -> None:
        """Patched bytes deserialize to the values patched in, every slot, twice over."""
        for trial in range(2):
            values: dict[str, Any] = {}
            for i, name in enumerate(times):
                values[name] = (trial * 31 + i + 1, 1000 * trial + 17 * i + 5)
            for i, (name, (_set, _get, size)) in enumerate(doubles.items()):
                values[name] = [(-1.0) ** j * (trial + 1.5) * (i + j + 0.25) for j in range(size)]
            back = deserialize_message(self.bytes(values), self.msg_type)
            for name, (_set, get) in times.items():
                if tuple(get(back)) != values[name]:
                    raise ValueError(f'{name}: patched {values[name]} but read back {tuple(get(back))}')
            for name, (_set, get, _size) in doubles.items():
                if list(get(back)) != values[name]:
                    raise ValueError(f'{name}: patched {values[name]} but read back {list(get(back))}')

    def bytes(self, values: Mapping[str, Any]) -> bytes:
        """The serialized message with ``values`` patched in (see the class docstring)."""
        buf = self._buf
        for name, value in values.items():
            at = self._times.get(name)
            if at is not None:
                _TIME.pack_into(buf, at, *value)
            else:
                at, fmt = self._doubles[name]
                fmt.pack_into(buf, at, *value)
        return bytes(buf)

    def set_time(self, name: str, sec: int, nanosec: int) -> None:
        """Patch one time slot (the fast form of ``bytes({name: (sec, nanosec)})``)."""
        _TIME.pack_into(self._buf, self._times[name], sec, nanosec)

    def set_doubles(self, name: str, values: Sequence[float]) -> None:
        """Patch one float64 slot (its length must match)."""
        at, fmt = self._doubles[name]
        fmt.pack_into(self._buf, at, *values)

    def data(self) -> bytes:
        """The serialized message as patched so far."""
        return bytes(self._buf)


def time_slot(path: Callable[[Any], Any]) -> tuple[TimeSetter, TimeGetter]:
    """(setter, getter) of the Time/Duration field ``path(msg)`` returns."""
    def setter(msg: Any, sec: int, nanosec: int) -> None:
        t = path(msg)
        t.sec, t.nanosec = sec, nanosec

    def getter(msg: Any) -> tuple[int, int]:
        t = path(msg)
        return int(t.sec), int(t.nanosec)
    return setter, getter


def doubles_slot(owner: Callable[[Any], Any], field: str, size: int) -> tuple[DoublesSetter, DoublesGetter, int]:
    """(setter, getter, size) of the float64 sequence ``field`` of ``owner(msg)``."""
    def setter(msg: Any, values: Sequence[float]) -> None:
        setattr(owner(msg), field, list(values))

    def getter(msg: Any) -> Sequence[float]:
        return list(getattr(owner(msg), field))
    return setter, getter, size


__all__ = ['RawTemplate', 'doubles_slot', 'time_slot']
