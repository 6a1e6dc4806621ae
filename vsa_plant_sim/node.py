"""ROS 2 node ``vsa_plant_sim``: the PyBullet plant world behind the project's topics.

Publishes, each control period, stamped with the simulated time t_k (in this order):

- ``/clock`` (rosgraph_msgs/Clock): t_k; the plant owns time, other nodes use_sim_time.
- ``ft_sensor/wrench`` (geometry_msgs/WrenchStamped, frame_id = tool_frame): the force
  and moment the end effector exerts ON the surface, in the tool frame (see
  :mod:`vsa_plant_sim.world`: f_n = n_hat . F_world <= 0 in contact).
- ``~/ground_truth`` (sensor_msgs/JointState used as a stamped named float array, for
  evaluation only): name = ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y'] (+ 'z' for a
  spatial arm), position = their values [m, N, rad], velocity and effort empty.
- ``joint_states`` (sensor_msgs/JointState): names in ``joints`` order, position q [rad],
  velocity q' as measured [rad/s], effort = the effort applied over the period that ended
  at t_k, after the URDF limits [N m] (zero at t = 0). Published last, so the wrench of
  the same stamp is already out when a controller wakes on it.
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, 1 Hz): steps, lockstep misses,
  rejected and stale commands, saturated steps.

Subscribes ``effort_controller/commands`` (std_msgs/Float64MultiArray, one effort per
joint in ``joints`` order, the ros2_control JointGroupEffortController convention).
Serves ``~/reset`` (std_srvs/Trigger): back to the initial state, t = 0, zero effort.

Modes. ``lockstep``: once the controller is matched (a subscriber on the wrench and on
joint_states, a publisher on the command topic) and ``wait_for_observers`` more subscribers
on joint_states and ground_truth (a recorder), or start_timeout passed, publish state 0; the first valid command
received after publishing state k is its answer and steps to t_k+1. If none arrives within
lockstep_timeout wall seconds the previous command is held, the miss counted, and the
plant steps anyway. Commands carry no stamp, so a late answer counts for the next state.
``realtime``: once the same peers are matched (or start_timeout passed), step every
control_period on the wall clock holding the latest command (a
late tick is not caught up: sim time then runs slower than wall time); a command older
than command_timeout gives zero effort (throttled warning).

A command of the wrong length or with non-finite values is rejected (throttled error) and
never applied: in lockstep it is not an answer (the state waits, then times out and holds
the last good command); in realtime the last good command ages and goes stale. All names
are relative (except /clock and /diagnostics) and remappable. Timers run on the steady
clock, so the node works whatever use_sim_time says.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from vsa_shared.signals import StopFlag

from .config import WorldConfig
from .params import NODE_PARAMS, WORLD_PARAMS, check_node_value
from .world import World

STATE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable, with a deep history: a momentarily slow subscriber (a recorder on a loaded
machine) gets every sample instead of losing the ones a 10-deep writer history drops."""
THROTTLE_S = 1.0
"""[s] at most one repeated warning or error per second."""


class PlantNode(Node):
    """The plant world in a ROS node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('vsa_plant_sim', **kwargs)
        self.world: World | None = None
        try:
            self._setup()
        except BaseException:  # a bad parameter: release the node and the PyBullet client
            self.destroy_node()
            raise

    def _setup(self) -> None:
        values = {p.name: self._declare(p.name, p.default, p.description, p.read_only, p.dynamic)
                  for p in WORLD_PARAMS + NODE_PARAMS}
        for p in NODE_PARAMS:
            check_node_value(p.name, values[p.name])
        self.mode = values['mode']
        self.world = World(WorldConfig.from_dict({p.name: values[p.name] for p in WORLD_PARAMS}))
        joints = self._declare('joints', self.world.joint_names,
                               'joint names ordering commands and joint_states (default: URDF order)',
                               True, False)
        if sorted(joints) != sorted(self.world.joint_names):
            raise ValueError(f'joints must be a permutation of {self.world.joint_names}, got {joints!r}')
        self.joints = list(joints)
        self._perm = np.array([self.world.joint_names.index(j) for j in self.joints])
        self._timeouts = {n: float(values[n]) for n in ('lockstep_timeout', 'command_timeout')}
        self.start_timeout, self.duration = float(values['start_timeout']), float(values['duration'])
        self.observers = float(values['wait_for_observers'])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', STATE_QOS)
        self._pub_wrench = self.create_publisher(WrenchStamped, 'ft_sensor/wrench', STATE_QOS)
        self._pub_truth = self.create_publisher(JointState, '~/ground_truth', STATE_QOS)
        self._pub_js = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._sub = self.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                             self._on_command, STATE_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self.counters = dict(steps=0, lockstep_misses=0, rejected_commands=0, stale_steps=0,
                             saturated_steps=0)
        self.done = False
        self._cmd = np.zeros(self.world.n)      # last good command, world joint order
        self._cmd_time = -math.inf               # its wall arrival time [s]
        self._awaiting = False                   # lockstep: a published state awaits its answer
        self._published_at = 0.0
        self._started_at = self._now()
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        # both modes start once the loop's peers are matched: a realtime clock started before
        # the controller listens would run the arm uncommanded
        self._start_timer = self.create_timer(0.01, self._try_start, clock=self._steady)
        if self.mode == 'lockstep':
            self.create_timer(0.005, self._watchdog, clock=self._steady)
        self.get_logger().info(
            f'{self.mode} plant: {self.world.n} joints {self.joints}, T = {self.world.control_period} s, '
            f'{self.world.config.physics_steps_per_control} physics steps, '
            f'{self.world.config.contact_model} contact')

    def _declare(self, name: str, default: Any, description: str, read_only: bool, dynamic: bool) -> Any:
        descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                         dynamic_typing=dynamic)
        return self.declare_parameter(name, default, descriptor).value

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            if p.name in self._timeouts:
                try:
                    check_node_value(p.name, p.value)
                except ValueError as e:
                    return SetParametersResult(successful=False, reason=str(e))
        for p in params:
            if p.name in self._timeouts:
                self._timeouts[p.name] = float(p.value)
        return SetParametersResult(successful=True)

    def _now(self) -> float:
        return time.monotonic()

    # --- loop ------------------------------------------------------------------------
    def _try_start(self) -> None:
        # The controller reads the wrench and joint_states and writes commands; observers read
        # joint_states and the ground truth. Matched on our writers' side, so state 0 reaches all.
        peers = (self._pub_wrench.get_subscription_count() > 0
                 and self._pub_js.get_subscription_count() >= 1 + self.observers
                 and self._pub_truth.get_subscription_count() >= self.observers
                 and self.count_publishers(self._sub.topic_name) > 0)
        waited = self._now() - self._started_at
        if not peers and waited < self.start_timeout:
            return
        self._start_timer.cancel()
        if not peers:
            self.get_logger().warning(f'the loop peers (the controller and {self.observers:g} observers) '
                                      f'were not all matched after {self.start_timeout} s; starting {self.mode} anyway')
        self._publish_state()
        if self.mode == 'realtime':
            self.create_timer(self.world.control_period, self._realtime_tick, clock=self._steady)

    def _on_command(self, msg: Float64MultiArray) -> None:
        u = np.asarray(msg.data, dtype=float)
        if u.shape != (self.world.n,) or not np.all(np.isfinite(u)):
            self.counters['rejected_commands'] += 1
            self.get_logger().error(f'rejected command {list(msg.data)!r}: need {self.world.n} finite '
                                    f'efforts for {self.joints}', throttle_duration_sec=THROTTLE_S)
            return
        self._cmd = np.empty(self.world.n)
        self._cmd[self._perm] = u
        self._cmd_time = self._now()
        if self.mode == 'lockstep' and self._awaiting:
            self._advance()

    def _watchdog(self) -> None:
        if self._awaiting and self._now() - self._published_at > self._timeouts['lockstep_timeout']:
            self.counters['lockstep_misses'] += 1
            self.get_logger().warning(f"lockstep miss at t = {self.world.t:.4f} s: holding the previous "
                                      f"command ({self.counters['lockstep_misses']} misses)",
                                      throttle_duration_sec=THROTTLE_S)
            self._advance()

    def _realtime_tick(self) -> None:
        if self.done:
            return
        if self._now() - self._cmd_time > self._timeouts['command_timeout']:
            if self.world.t > 0.0 or np.any(self._cmd):
                self.get_logger().warning('no fresh command: zero effort', throttle_duration_sec=THROTTLE_S)
            self.counters['stale_steps'] += 1
            self._cmd = np.zeros(self.world.n)
        self._advance()

    def _advance(self) -> None:
        """One control period with the held command, then the next state (or the end)."""
        self._awaiting = False
        info = self.world.step(self._cmd)
        self.counters['steps'] += 1
        self.counters['saturated_steps'] += int(np.any(info.saturated))
        if self.duration > 0.0 and self.world.t >= self.duration - 0.5 * self.world.config.physics_step:
            self._finish()
            return
        self._publish_state()

    def _publish_state(self) -> None:
        obs = self.world.observe()
        ns = round(obs.t * 1e9)
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        self._pub_clock.publish(ClockMsg(clock=stamp))
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = stamp, self.world.config.tool_frame
        (w.wrench.force.x, w.wrench.force.y, w.wrench.force.z) = (float(v) for v in obs.force)
        (w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z) = (float(v) for v in obs.torque)
        self._pub_wrench.publish(w)
        gt = JointState(name=obs.truth.names(), position=obs.truth.values())
        gt.header.stamp = stamp
        self._pub_truth.publish(gt)
        js = JointState(name=self.joints, position=obs.q[self._perm].tolist(),
                        velocity=obs.qd[self._perm].tolist(), effort=self.world.tau[self._perm].tolist())
        js.header.stamp = stamp
        self._pub_js.publish(js)
        self._published_at = self._now()
        self._awaiting = self.mode == 'lockstep'

    def _finish(self) -> None:
        self.done = True
        self.get_logger().info(f'duration {self.duration} s reached at t = {self.world.t:.4f} s: '
                               + self.summary())

    def summary(self) -> str:
        return ', '.join(f'{k} {v}' for k, v in self.counters.items())

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.world.reset()
        self._cmd = np.zeros(self.world.n)
        self._cmd_time = -math.inf
        self.done = False
        if not self._start_timer.is_canceled():
            response.success, response.message = True, f'reset to t = 0 ({self.mode} loop not started yet)'
            return response
        self._publish_state()
        response.success, response.message = True, 'reset to t = 0; state 0 published'
        return response

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name='vsa_plant_sim: loop', hardware_id='pybullet')
        status.level = DiagnosticStatus.WARN if self.counters['lockstep_misses'] else DiagnosticStatus.OK
        status.message = f'{self.mode}, t = {self.world.t:.3f} s'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in self.counters.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def destroy_node(self) -> None:
        if self.world is not None:
            self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point: run the plant until duration, SIGINT or shutdown; 0 on a clean end."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        with StopFlag() as stop:   # SIGINT / SIGTERM end the loop; nothing raised mid-take
            node = PlantNode()
            executor = rclpy.executors.SingleThreadedExecutor()
            executor.add_node(node)
            while rclpy.ok() and not node.done and not stop:
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as e:
        print(f'vsa_plant_sim: {e}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            if not node.done:  # SIGINT or shutdown: the context may be gone, so no rosout
                print(f'vsa_plant_sim stopped at t = {node.world.t:.4f} s: {node.summary()}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
