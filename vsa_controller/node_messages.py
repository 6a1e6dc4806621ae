"""The controller node's outgoing messages, filled per step at the cost of a few bytes.

Every period the node sends the same five messages with new numbers: the commands as
``sensor_msgs/JointState`` (``effort_controller/commands_stamped``), as
``std_msgs/Float64MultiArray`` (``effort_controller/commands``) and in realtime as
``trajectory_msgs/JointTrajectory`` (``effort_controller/commands_scheduled``), and the
diagnostics ``~/errors`` and ``~/state`` (JointState: names set once, values in
``position``). Only stamps and a fixed number of float64 values change, so each is kept
as its serialized bytes (:class:`vsa_shared.raw_message.RawTemplate`, the typesupport's
own layout, checked when built) and published as such: rclpy neither converts the Python
message nor serializes it again. Where a template cannot be built (a middleware that does
not serialize as little-endian CDR) the same call fills and returns the message itself;
a reader sees the same message either way. Stamps are (sec, nanosec) of the answered joint
state (the node computes with its stamp).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vsa_shared.raw_message import RawTemplate, doubles_slot, time_slot

Stamp = tuple[int, int]
"""(sec, nanosec) of a builtin_interfaces Time or Duration."""


def _stamp(msg: Any) -> Any:
    return msg.header.stamp


def _itself(msg: Any) -> Any:
    return msg


def _point(msg: Any) -> Any:
    return msg.points[0]


def _duration(msg: Any) -> Any:
    return msg.points[0].time_from_start


def _template(msg: Any, times: dict, doubles: dict) -> RawTemplate | None:
    try:
        return RawTemplate(msg, times, doubles)
    except ValueError:
        return None


class StampedValues:
    """A JointState with fixed ``name`` whose ``field`` ('effort' or 'position') holds one
    float64 per name, stamped; ``fill`` returns what to publish."""

    def __init__(self, names: Sequence[str], field: str, raw: bool = True) -> None:
        self.field = field
        self.msg = JointState(name=list(names))
        self.raw = _template(JointState(name=list(names)), {'stamp': time_slot(_stamp)},
                             {field: doubles_slot(_itself, field, len(names))}) if raw else None

    def fill(self, stamp: Stamp, values: Sequence[float]) -> Any:
        """The message (or its bytes) stamped ``stamp`` with ``values`` (len(names) floats)."""
        raw = self.raw
        if raw is not None:
            raw.set_time('stamp', *stamp)
            raw.set_doubles(self.field, values)
            return raw.data()
        msg = self.msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        setattr(msg, self.field, list(values))
        return msg


class EffortArray:
    """Float64MultiArray of n efforts (empty layout: the ros2_control convention)."""

    def __init__(self, n: int, raw: bool = True) -> None:
        self.msg = Float64MultiArray()
        self.raw = _template(Float64MultiArray(), {}, {'data': doubles_slot(_itself, 'data', n)}) if raw else None

    def fill(self, values: Sequence[float]) -> Any:
        raw = self.raw
        if raw is not None:
            raw.set_doubles('data', values)
            return raw.data()
        self.msg.data = list(values)
        return self.msg


class ScheduledEffort:
    """JointTrajectory of one point: efforts for ``joints`` from time_from_start on."""

    def __init__(self, joints: Sequence[str], raw: bool = True) -> None:
        self.point = JointTrajectoryPoint()
        self.msg = JointTrajectory(joint_names=list(joints), points=[self.point])
        proto = JointTrajectory(joint_names=list(joints), points=[JointTrajectoryPoint()])
        self.raw = _template(proto, {'stamp': time_slot(_stamp), 'time_from_start': time_slot(_duration)},
                             {'effort': doubles_slot(_point, 'effort', len(joints))}) if raw else None

    def fill(self, stamp: Stamp, time_from_start: Stamp, effort: Sequence[float]) -> Any:
        raw = self.raw
        if raw is not None:
            raw.set_time('stamp', *stamp)
            raw.set_time('time_from_start', *time_from_start)
            raw.set_doubles('effort', effort)
            return raw.data()
        msg, point = self.msg, self.point
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        point.time_from_start.sec, point.time_from_start.nanosec = time_from_start
        point.effort = list(effort)
        return msg


__all__ = ['EffortArray', 'ScheduledEffort', 'StampedValues']
