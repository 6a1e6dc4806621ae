"""Running nodes over real DDS in tests: a private rclpy context per test, the plant node
spun by its own executor in a thread, and a peer node (the test's controller stand-in)
spun by the test thread while it waits for a condition.

The context takes ROS_DOMAIN_ID from the environment the test runner set, so parallel
suites on one machine do not hear each other.
"""
from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vsa_plant_sim.node import STATE_QOS, PlantNode


@contextlib.contextmanager
def ros_context() -> Iterator[rclpy.Context]:
    """A fresh, initialised rclpy context (domain from ROS_DOMAIN_ID), shut down afterwards."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@contextlib.contextmanager
def running_plant(context: rclpy.Context, **params: Any) -> Iterator[PlantNode]:
    """A PlantNode with ``params`` (dotted names as keywords via dict unpacking), spun in a
    thread by its own SingleThreadedExecutor until the block ends."""
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = PlantNode(context=context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.02)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        stop.set()
        thread.join(timeout=5.0)
        executor.shutdown()
        node.destroy_node()


class Peer:
    """The other end of the loop: records states, sends commands; spun by the caller."""

    def __init__(self, context: rclpy.Context, answer: Callable[[JointState], list[float] | None] | None = None):
        self.node = Node('plant_test_peer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.states: list[JointState] = []
        self.truth: list[JointState] = []
        self.clock: list[Clock] = []
        self.answer = answer
        self.answer_stamped: Callable[[JointState], list[float] | None] | None = None
        self.pub = self.node.create_publisher(Float64MultiArray, 'effort_controller/commands', STATE_QOS)
        self.pub_stamped = self.node.create_publisher(JointState, 'effort_controller/commands_stamped', STATE_QOS)
        self.pub_scheduled = self.node.create_publisher(JointTrajectory, 'effort_controller/commands_scheduled',
                                                        STATE_QOS)
        self.answer_scheduled: Callable[[JointState], tuple[list[float], int] | None] | None = None
        self.wrench: list[WrenchStamped] = []
        self.subscriptions = {
            'joint_states': self.node.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS),
            'ft_sensor/wrench': self.node.create_subscription(WrenchStamped, 'ft_sensor/wrench', self.wrench.append,
                                                              STATE_QOS),
            'vsa_plant_sim/ground_truth': self.node.create_subscription(JointState, 'vsa_plant_sim/ground_truth',
                                                                        self.truth.append, STATE_QOS),
            '/clock': self.node.create_subscription(Clock, '/clock', self.clock.append, STATE_QOS)}

    def ignore(self, *topics: str) -> None:
        """Stop reading ``topics`` (of :attr:`subscriptions`): less for this process to take
        when a test needs only the others."""
        for topic in topics:
            self.node.destroy_subscription(self.subscriptions.pop(topic))

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if self.answer is not None:
            u = self.answer(msg)
            if u is not None:
                self.send(u)
        if self.answer_stamped is not None:
            u = self.answer_stamped(msg)
            if u is not None:
                self.send_stamped(u, msg)
        if self.answer_scheduled is not None:
            got = self.answer_scheduled(msg)
            if got is not None:
                self.send_scheduled(got[0], msg, got[1])

    def send(self, u: list[float]) -> None:
        self.pub.publish(Float64MultiArray(data=[float(v) for v in u]))

    def send_stamped(self, u: list[float], answers: JointState, names: list[str] | None = None) -> None:
        """A stamped command answering the joint state ``answers`` (its stamp and, by default, its names)."""
        msg = JointState(name=list(names or answers.name), effort=[float(v) for v in u])
        msg.header.stamp = answers.header.stamp
        self.pub_stamped.publish(msg)

    def send_scheduled(self, u: list[float], answers: JointState, delay_ns: int, points: int = 1) -> None:
        """A scheduled command answering ``answers``: to act ``delay_ns`` after its stamp."""
        point = JointTrajectoryPoint(effort=[float(v) for v in u])
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(int(delay_ns), 1_000_000_000)
        msg = JointTrajectory(joint_names=list(answers.name), points=[point] * points)
        msg.header.stamp = answers.header.stamp
        self.pub_scheduled.publish(msg)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, timeout=seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def stamp(msg: Any) -> float:
    """Header stamp [s] of a stamped message, or the time of a Clock."""
    t = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return t.sec + 1e-9 * t.nanosec
