"""The plant node's hot topics on the wire: state messages out as CDR bytes, commands in raw.

:class:`StateOut` gives, for each period, the bytes of ``/clock``, the wrench,
``~/ground_truth`` and ``joint_states`` (rclpy's ``publish`` sends ``bytes`` as they are,
and every reader gets the very message the objects would have given). It checks once, at
construction, that the middleware reads its encoders' bytes as the intended messages;
where it does not (a middleware with another encoding) every method returns message
objects instead. :class:`CommandsIn` reads a raw command (a ``raw=True`` subscription's
bytes) with :mod:`vsa_plant_sim.cdr`, or with the middleware's deserializer when the
bytes are not plain CDR. See :mod:`vsa_plant_sim.cdr` for why.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from . import cdr

_NS = 1_000_000_000


def _clock_msg(sec: int, nanosec: int) -> Clock:
    m = Clock()
    m.clock.sec, m.clock.nanosec = sec, nanosec
    return m


def _wrench_msg(frame_id: str, sec: int, nanosec: int, force: Sequence[float],
                torque: Sequence[float]) -> WrenchStamped:
    m = WrenchStamped()
    m.header.frame_id = frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z = (float(v) for v in force)
    t.x, t.y, t.z = (float(v) for v in torque)
    return m


def _joint_state_msg(names: Sequence[str], sec: int, nanosec: int, position: Sequence[float] = (),
                     velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> JointState:
    m = JointState(name=list(names), position=[float(v) for v in position], velocity=[float(v) for v in velocity],
                   effort=[float(v) for v in effort])
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    return m


class StateOut:
    """The plant's per-period messages for ``tool_frame``, ``joints`` (n names, the
    joint_states order) and the ground truth's ``truth_names``; ``raw``: whether they go
    out as CDR bytes (the middleware agreed with the encoders at construction)."""

    def __init__(self, tool_frame: str, joints: Sequence[str], truth_names: Sequence[str]) -> None:
        self.tool_frame, self.joints, self.truth_names = tool_frame, list(joints), list(truth_names)
        n, k = len(self.joints), len(self.truth_names)
        self._clock = cdr.ClockEncoder()
        self._wrench = cdr.WrenchEncoder(tool_frame)
        self._truth = cdr.JointStateEncoder(self.truth_names, k, 0, 0)
        self._js = cdr.JointStateEncoder(self.joints, n, n, n)
        self.raw = self._middleware_agrees()

    def _middleware_agrees(self) -> bool:
        """Each encoder's bytes of sample values, read by the middleware, equal the message
        objects of the same values."""
        sec, nanosec, n = 12, 2_500_000, len(self.joints)
        v = [0.5 + 0.25 * i for i in range(max(n, len(self.truth_names)))]
        cases = ((self._clock.encode(sec, nanosec), _clock_msg(sec, nanosec)),
                 (self._wrench.encode(sec, nanosec, v[:3], [-x for x in v[:3]]),
                  _wrench_msg(self.tool_frame, sec, nanosec, v[:3], [-x for x in v[:3]])),
                 (self._truth.encode(sec, nanosec, v[:len(self.truth_names)]),
                  _joint_state_msg(self.truth_names, sec, nanosec, v[:len(self.truth_names)])),
                 (self._js.encode(sec, nanosec, v[:n], v[:n], v[:n]),
                  _joint_state_msg(self.joints, sec, nanosec, v[:n], v[:n], v[:n])))
        try:
            return all(deserialize_message(data, type(msg)) == msg for data, msg in cases)
        except Exception:  # noqa: BLE001 (any failure of the middleware's reader: use message objects)
            return False

    def clock(self, sec: int, nanosec: int) -> bytes | Clock:
        return self._clock.encode(sec, nanosec) if self.raw else _clock_msg(sec, nanosec)

    def wrench(self, sec: int, nanosec: int, force: Sequence[float], torque: Sequence[float]) -> bytes | WrenchStamped:
        """force (3,) [N], torque (3,) [N m] in the tool frame."""
        if self.raw:
            return self._wrench.encode(sec, nanosec, force, torque)
        return _wrench_msg(self.tool_frame, sec, nanosec, force, torque)

    def truth(self, sec: int, nanosec: int, values: Sequence[float]) -> bytes | JointState:
        """values: one per truth name."""
        if self.raw:
            return self._truth.encode(sec, nanosec, values)
        return _joint_state_msg(self.truth_names, sec, nanosec, values)

    def joint_state(self, sec: int, nanosec: int, q: Sequence[float], qd: Sequence[float],
                    tau: Sequence[float]) -> bytes | JointState:
        """q [rad], qd [rad/s], tau [N m], each (n,) in ``joints`` order."""
        if self.raw:
            return self._js.encode(sec, nanosec, q, qd, tau)
        return _joint_state_msg(self.joints, sec, nanosec, q, qd, tau)


def _ns(t: Any) -> int:
    return int(t.sec) * _NS + int(t.nanosec)


class CommandsIn:
    """Raw commands (a ``raw=True`` subscription's bytes) read into their fields; ValueError
    when unreadable. Plain CDR through :class:`~vsa_plant_sim.cdr.CommandReader` (which
    remembers the stream's layout), anything else through the middleware's deserializer."""

    def __init__(self) -> None:
        self._cdr = cdr.CommandReader()

    def stamped(self, data: bytes) -> cdr.JointStateFields:
        """A sensor_msgs/JointState (a stamped command)."""
        try:
            return self._cdr.joint_state(data)
        except ValueError:
            m = _deserialize(data, JointState)
            return cdr.JointStateFields(_ns(m.header.stamp), list(m.name), tuple(m.position), tuple(m.velocity),
                                        tuple(m.effort))

    def scheduled(self, data: bytes) -> cdr.TrajectoryFields:
        """A trajectory_msgs/JointTrajectory (a scheduled command)."""
        try:
            return self._cdr.joint_trajectory(data)
        except ValueError:
            m = _deserialize(data, JointTrajectory)
            return cdr.TrajectoryFields(_ns(m.header.stamp), list(m.joint_names),
                                        [tuple(p.effort) for p in m.points], [_ns(p.time_from_start) for p in m.points])

    @staticmethod
    def array(data: bytes) -> tuple[float, ...]:
        """A std_msgs/Float64MultiArray's data."""
        try:
            return cdr.decode_float64_array(data)
        except ValueError:
            return tuple(_deserialize(data, Float64MultiArray).data)


def _deserialize(data: bytes, cls: type) -> Any:
    try:
        return deserialize_message(data, cls)
    except Exception as e:  # noqa: BLE001 (the middleware's errors have no common type)
        raise ValueError(f'{cls.__name__}: {len(data)} bytes the middleware cannot read ({e})') from None

