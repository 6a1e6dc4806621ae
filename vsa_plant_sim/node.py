"""ROS 2 node ``vsa_plant_sim``: the PyBullet plant world behind the project's topics.

Publishes, each control period, stamped with the simulated time t_k (in this order):

- ``/clock`` (rosgraph_msgs/Clock): t_k (every ``clock_decimation`` periods); the plant
  owns time, other nodes use_sim_time.
- ``ft_sensor/wrench`` (geometry_msgs/WrenchStamped, frame_id = tool_frame): the force
  and moment the end effector exerts ON the surface, in the tool frame (see
  :mod:`vsa_plant_sim.world`: f_n = n_hat . F_world <= 0 in contact).
- ``~/ground_truth`` (sensor_msgs/JointState used as a stamped named float array, for
  evaluation only; sent only while it has a reader, looked at every READERS_CHECK_S):
  name = ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y'] (+ 'z' for a spatial arm) +
  ['cmd_delay'], position = their values [m, N, rad, periods]; cmd_delay is the delay d
  [periods] of the command that acted over the period ending at t_k (it answered the
  state of t_{k-1-d}; see "Timing"), NaN when none acted (the stale action) or it carried
  no stamp.
- ``joint_states`` (sensor_msgs/JointState): names in ``joints`` order, position q [rad],
  velocity q' as measured [rad/s], effort = the effort applied over the period that ended
  at t_k, after the URDF limits [N m] (zero at t = 0). Published last, so the wrench of
  the same stamp is already out when a controller wakes on it.
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, 1 Hz, stamped with sim time): the
  counters, and the command delays, late ticks and stale periods of the last second, with
  the level computed over that second.

Subscribes ``effort_controller/commands_stamped`` (sensor_msgs/JointState: header.stamp
= the stamp of the joint state the command answers, name = joint names, effort [N m]) and
``effort_controller/commands`` (std_msgs/Float64MultiArray, one effort per joint in
``joints`` order, unstamped: the ros2_control JointGroupEffortController convention);
``command_input`` picks which, or ``effort_controller/commands_scheduled``
(trajectory_msgs/JointTrajectory: header.stamp = the answered state's stamp, one point
with the efforts and time_from_start = the delay d T the command was predicted for).
Serves ``~/reset`` (std_srvs/Trigger): back to the initial
state, t = 0, zero effort.

Timing (docs/architecture.md). ``lockstep``: once the controller is matched (a subscriber
on the wrench and on joint_states, a publisher on a command topic) and
``wait_for_observers`` more subscribers on joint_states and ground_truth (a recorder), or
start_timeout passed, publish state 0; the command that answers the published state steps
to t_k+1 (stamped: the one whose stamp is t_k; a late answer to an older state is dropped
and counted, never taken for the newer one; unstamped: the first valid one after the
state went out). The plant waits as long as it takes (after lockstep_timeout it says so,
once per wait), so a run is deterministic even across a stalled controller; when a new
command writer appears while it waits (a controller restarted after a crash, which never
saw the state), that state goes out once more (counted, state_resends; still the same
wait: warned and counted a lockstep miss once).
``realtime``: once the controller answered state 0 (sent again every FIRST_STATE_RESEND
until then; the arm is held still meanwhile), every control_period on the wall clock the
plant publishes the state of that instant, then latches the newest command received so
far and integrates one period with it (zero-order hold on the plant's own period
boundaries: a command that arrives mid-period acts from the next boundary). A stamped
command answering the state of t_s that acts from t_j has delay d = (t_j - t_s) / T >= 1
periods (lockstep: d = 0); it is applied only while
d <= max_command_delay, else the stale action (counted): tau = -b_s q' with b_s =
stale_damping and q' that of the state just published, clipped to the effort limits, as
a drive damps its joints when its commands stop (stale_damping 0: zero effort; before the
first answer: zero). A scheduled command acts from
the first boundary at or after t_s + its time_from_start, never earlier (the newest one
due wins; one that comes after its boundary acts from the next, counted as a missed
schedule), so the controller's prediction and the plant agree on when each torque acts.
An unstamped command is stale
command_timeout wall seconds after it arrived. A tick more than half a period later
than one period after the previous is counted late; whole periods lost between two ticks
are counted as overruns (sim time then lags wall time by them: a late tick is not caught
up).

A command of the wrong length, with unknown joints or non-finite values is rejected
(throttled error) and never applied. All names are relative (except /clock and
/diagnostics) and remappable. Timers run on the steady clock, so the node works whatever
use_sim_time says. ``main`` spins the command subscriptions (and, lockstep, the timers)
with :class:`vsa_shared.ros_loop.LeanLoop`; once a realtime clock runs, it ticks the
periods itself (:mod:`vsa_plant_sim.node_periods`: a sleep to each boundary, then the
queued commands, then the tick). The per-period messages go out as CDR bytes and
the commands are taken raw (:mod:`vsa_plant_sim.node_wire`): the same messages on the
wire, without rclpy's message conversions, which cost more of a core than the physics.
"""
from __future__ import annotations

import math
import statistics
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
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from vsa_shared.param_check import check_parameter_name, check_value
from vsa_shared.paths import resolve
from vsa_shared.ros_loop import WRITER_DEPTH, LeanLoop, prefer_synchronous_publishing
from vsa_shared.cli import print_help_and_exit_if_asked
from vsa_shared.signals import StopFlag
from vsa_shared.throttle import Throttle, log_throttled

from .command_gate import STATE_LIMIT_TABLE, gate_efforts, stale_action, state_within_limits, urdf_limits
from .config import WorldConfig
from .node_periods import run_periods
from .node_wire import CommandsIn, StateOut
from .params import NODE_PARAMS, WORLD_PARAMS, check_node_value
from .world import World

STATE_QOS = QoSProfile(depth=WRITER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
"""The state writers: reliable, WRITER_DEPTH deep (vsa_shared.ros_loop)."""
FIRST_STATE_RESEND = 0.25
"""[s] realtime: how often state 0 goes out again while the controller has not answered it."""
COMMAND_QOS = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
"""The command readers' queue: deep, so a burst (a 1 kHz stream of garbage from a second
publisher while the loop is busy) is counted message by message instead of being
overwritten unseen in a 100-deep queue; the lean loop drains it every turn."""
EXIT_DIVERGED = 4
"""Exit status of a plant that stopped integrating because the arm left its URDF limits."""
"""Reliable, with a deep history: a momentarily slow subscriber (a recorder on a loaded
machine) gets every sample instead of losing the ones a 10-deep writer history drops."""
THROTTLE_S = 1.0
"""[s] at most one repeated warning or error per second."""
SERVICE_PERIOD = {'lockstep': 0.02, 'realtime': 0.1}
"""[s] how often the lean loop gives the executor (parameters, ~/reset, the 1 Hz diagnostics)
a turn: a turn costs some 0.4 ms of a core, so in realtime only every 0.1 s (its services
answer within that); in lockstep the watchdog's 0.05 s timer needs it more often."""
READERS_CHECK_S = 0.1
"""[s] of sim time between looks at whether ~/ground_truth has readers (it is neither built
nor sent while nobody reads it; a reader that matches later gets it from the next look on)."""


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
        self._perm_l = self._perm.tolist()
        self._identity = self._perm_l == list(range(self.world.n))
        self._orders: dict[tuple[str, ...], tuple[list[int], list[float]]] = {}   # command names: order, limits
        self._live = {n: float(values[n]) for n in ('lockstep_timeout', 'command_timeout', 'max_command_delay',
                                                    'stale_damping')}
        self.start_timeout, self.duration = float(values['start_timeout']), float(values['duration'])
        self.observers = float(values['wait_for_observers'])
        self.command_input = values['command_input']
        self._wrench_gap = tuple(float(v) for v in values['fault.wrench_gap'])
        self._stiffness_jump = tuple(float(v) for v in values['fault.stiffness_jump'])
        self._clock_every = int(values['clock_decimation'])
        sl = {spec.name: check_value(spec, self._declare(spec.name, spec.default,
                                                          f'{spec.meaning} [{spec.unit}]; valid: {spec.valid_range()}',
                                                          True, True))
              for spec in STATE_LIMIT_TABLE}
        self._state_limits = urdf_limits(resolve(self.world.config.robot_description_file), self.world.joint_names,
                                         sl['state_limit.position_margin'], sl['state_limit.velocity_factor'])
        self.diverged = ''                       # why the plant stopped integrating ('' while it runs)
        self.T = self.world.control_period
        self._T_ns = self.period_ns = round(self.T * 1e9)
        self.external_period = False
        """Realtime: the caller ticks every period (:func:`.node_periods.run_periods`, as ``main``
        does), not an rcl timer of this node (as an executor needs: the tests')."""
        self.clock_origin: float | None = None   # realtime: the monotonic time [s] the clock started
        self._readers_ns = round(READERS_CHECK_S * 1e9)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._throttle = Throttle(THROTTLE_S)
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', STATE_QOS)
        self._pub_wrench = self.create_publisher(WrenchStamped, 'ft_sensor/wrench', STATE_QOS)
        self._pub_truth = self.create_publisher(JointState, '~/ground_truth', STATE_QOS)
        self._pub_js = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        serialize_message(DiagnosticArray(status=[DiagnosticStatus(values=[KeyValue()])]))  # (loads their type
        # support now, not at the first second of the loop: that took 15 ms, a late tick)
        self.hot_subscriptions = []
        if self.command_input in ('auto', 'stamped'):
            self.hot_subscriptions.append(self.create_subscription(
                JointState, 'effort_controller/commands_stamped', self._on_stamped_command, COMMAND_QOS, raw=True))
        if self.command_input in ('auto', 'array'):
            self.hot_subscriptions.append(self.create_subscription(
                Float64MultiArray, 'effort_controller/commands', self._on_command, COMMAND_QOS, raw=True))
        if self.command_input == 'scheduled':
            self.hot_subscriptions.append(self.create_subscription(
                JointTrajectory, 'effort_controller/commands_scheduled', self._on_scheduled_command, COMMAND_QOS,
                raw=True))
        self.hot_timers: list[Any] = []
        self.create_service(Trigger, '~/reset', self._on_reset)

        self.counters = dict(steps=0, lockstep_misses=0, rejected_commands=0, clamped_commands=0, late_commands=0,
                             stale_steps=0, saturated_steps=0, late_ticks=0, overruns=0, off_surface_periods=0,
                             missed_schedules=0, state_resends=0)
        self._touched = False       # the tool has been in contact (true f_n < 0) since the start
        self._window = dict(delays=[], stale=0, late_ticks=0, overruns=0, rejected=0, late_commands=0)
        self.done = False
        self._zero = [0.0] * self.world.n
        self._qd_published = self._zero          # q' of the state last published, world order (the stale action)
        self._tau_limits = self.world.effort_limits.tolist()
        self._cmd: list[float] = self._zero      # the effort latched for the current period, world order
        self._cmd_delay = math.nan               # its delay [periods] (NaN: none / unstamped)
        self._array: tuple[float, list[float]] | None = None      # newest unstamped command: wall arrival, u
        self._stamped: tuple[int, list[float]] | None = None      # newest stamped command: answered ns, u
        self._scheduled: list[tuple[int, int, list[float]]] = []   # scheduled, not yet due: answered ns, due ns, u
        self._seen_stamped = False
        self._awaiting = False                   # lockstep: a published state awaits its answer
        self._writers_base, self._base_ns = 0, -1  # lockstep: command writers of this wait (see _watchdog)
        self._readers_base = 0                     # and the readers of our joint states
        self._resent_ns = -1                     # lockstep: the state last sent again
        self._warned_wait = False
        self._published_ns = -1
        self._published_at = 0.0
        self._last_tick = 0.0                          # realtime: the wall time of the previous tick
        self._first_answer = False                      # realtime: state 0 is out, the clock not started
        self._resend: Any = None
        self._started_at = self._now()
        self._loop_started = 0.0                  # wall time state 0 went out
        self._out = StateOut(self.world.config.tool_frame, self.joints, self.world.observe().truth.names()
                             + ['cmd_delay'])
        if not self._out.raw:
            self.get_logger().warning('the middleware does not read plain CDR as this node writes it: publishing '
                                      'message objects (slower)')
        self._in = CommandsIn()
        self._readers_at_ns = -1                 # sim ns of the next look at the optional topics' readers
        self._truth_read = True
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        # both modes start once the loop's peers are matched: a realtime clock started before
        # the controller listens would run the arm uncommanded
        self._start_timer = self.create_timer(0.01, self._try_start, clock=self._steady)
        if self.mode == 'lockstep':
            self.create_timer(0.05, self._watchdog, clock=self._steady)
        self.get_logger().info(
            f'{self.mode} plant: {self.world.n} joints {self.joints}, T = {self.T} s, '
            f'{self.world.config.physics_steps_per_control} physics steps, '
            f'{self.world.config.contact_model} contact, commands: {self.command_input}')

    def _declare(self, name: str, default: Any, description: str, read_only: bool, dynamic: bool) -> Any:
        descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                         dynamic_typing=dynamic)
        return self.declare_parameter(name, default, descriptor).value

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            try:
                check_parameter_name(p.name)
            except ValueError as e:
                return SetParametersResult(successful=False, reason=str(e))
        for p in params:
            if p.name in self._live:
                try:
                    check_node_value(p.name, p.value)
                except ValueError as e:
                    return SetParametersResult(successful=False, reason=str(e))
        for p in params:
            if p.name in self._live:
                self._live[p.name] = float(p.value)
        return SetParametersResult(successful=True)

    def _now(self) -> float:
        return time.monotonic()

    def _log(self, level: str, key: str, text: str) -> None:
        """At most one message per key per THROTTLE_S (our throttle: rclpy's inspects the
        caller's frame on every call, suppressed or not, which costs more than a period's physics)."""
        log_throttled(self.get_logger(), self._throttle, level, key, text, time.monotonic())

    # --- loop ------------------------------------------------------------------------
    def _try_start(self) -> None:
        # The controller reads the wrench and joint_states and writes commands; observers read
        # joint_states and the ground truth. Matched on our writers' side, so state 0 reaches all.
        peers = (self._pub_wrench.get_subscription_count() >= 1 + self.observers
                 and self._pub_js.get_subscription_count() >= 1 + self.observers
                 and self._pub_truth.get_subscription_count() >= self.observers
                 # matched on our command readers' side: a graph entry alone does not mean the
                 # controller's first commands reach us (they would come a resend later)
                 and any(s.get_publisher_count() > 0 for s in self.hot_subscriptions))
        waited = self._now() - self._started_at
        if not peers and waited < self.start_timeout:
            return
        self._start_timer.cancel()
        if not peers:
            self.get_logger().warning(f'the loop peers (the controller and {self.observers:g} observers) '
                                      f'were not all matched after {self.start_timeout} s; starting {self.mode} anyway')
        self._publish_state()
        if self.mode == 'realtime':
            # the wall clock starts with the controller's first answer: until then the arm is
            # held where it is (a real arm's brakes), and state 0 goes out again now and then
            # (a best-effort reader may have matched after it)
            self._first_answer = True
            self._resend = self.create_timer(FIRST_STATE_RESEND, self._resend_first_state, clock=self._steady)
            if not peers:
                self._start_clock()         # nobody matched to wait for: run (uncommanded) at once

    def _resend_first_state(self) -> None:
        if self._first_answer:
            self._publish_state()

    def _start_clock(self) -> None:
        """Realtime: the first period [0, T) with the answer to state 0, then the period timer."""
        self._first_answer = False
        if self._resend is not None:
            self._resend.cancel()
        self._last_tick = self.clock_origin = self._now()
        if not self.external_period:
            self.hot_timers.append(self.create_timer(self.T, self.realtime_tick, clock=self._steady))
        self._latch()
        self._advance()

    def passive_subscriptions(self) -> list[Any]:
        """The command subscriptions that need not wake the loop now (LeanLoop's ``passive``):
        all of them once the realtime clock runs, since a command acts only from the period
        tick after it arrived and the tick takes every queued one first; none in lockstep
        (an answer is stepped on at once) or before the first answer starts the clock. (An
        array command's arrival time, for command_timeout, is then the tick's.) ``main``
        ticks a running realtime clock itself (``external_period``), which takes the queued
        commands at each tick the same way; this serves a LeanLoop that spins the period timer."""
        if self.mode == 'realtime' and self.hot_timers and not self._first_answer:
            return self.hot_subscriptions
        return []

    def _reject(self, why: str) -> None:
        self.counters['rejected_commands'] += 1
        self._window['rejected'] += 1
        self._log('error', 'rejected', f'rejected command: {why}')

    def _reject_future(self, ns: int) -> None:
        self._reject(f'stamp {ns * 1e-9:.4f} s answers no published state (last {self._published_ns * 1e-9:.4f} s)')

    def _check_effort(self, u: Any, what: str, limits: list[float]) -> list[float] | None:
        """The command clamped to the effort limits (``limits`` in the command's joint order),
        or None when rejected (wrong length, non-finite); both counted."""
        tau, reason, clamped = gate_efforts(u, limits)
        if tau is None:
            self._reject(f'{what}: {reason} for {self.joints}')
            return None
        if clamped:
            self.counters['clamped_commands'] += 1
            self._log('warning', 'clamped', f'{what} beyond the effort limits: clamped to them')
        return tau

    def _decoded(self, read: Any, data: bytes, what: str) -> Any:
        """A raw command's fields (``read``: a :class:`.node_wire.CommandsIn` method), or None when
        unreadable (rejected)."""
        try:
            return read(data)
        except ValueError as e:
            self._reject(f'{what}: {e}')
            return None

    def _on_command(self, data: bytes) -> None:
        efforts = self._decoded(self._in.array, data, 'efforts')
        if efforts is None:
            return
        order, limits = self._order(tuple(self.joints))
        u = self._check_effort(efforts, 'efforts', limits)
        if u is None or (self.command_input == 'auto' and self._seen_stamped):
            return
        cmd = self._world_order(order, u)
        if self.mode == 'lockstep':
            if self._awaiting:
                self._cmd, self._cmd_delay = cmd, math.nan
                self._advance()
        else:
            self._array = (self._now(), cmd)
            if self._first_answer:
                self._start_clock()

    def _on_stamped_command(self, data: bytes) -> None:
        msg = self._decoded(self._in.stamped, data, 'stamped command')
        if msg is None:
            return
        names = msg.name
        if len(msg.effort) != len(names) or self._order(tuple(names)) is None:
            self._reject(f'stamped command names {names} with {len(msg.effort)} efforts: need each of '
                         f'{self.world.joint_names} once')
            return
        cmd = self._named_command(names, msg.effort, 'stamped efforts')
        if cmd is None:
            return
        ns = msg.stamp_ns
        self._seen_stamped = True
        if self.mode == 'lockstep':
            self._take_stamped(ns, cmd)
            return
        if ns > self._published_ns:
            self._reject_future(ns)
        elif self._stamped is None or ns > self._stamped[0]:
            self._stamped = (ns, cmd)
            if self._first_answer:
                self._start_clock()
        else:
            self.counters['late_commands'] += 1         # older than the one held: superseded
            self._window['late_commands'] += 1

    def _order(self, names: tuple[str, ...]) -> tuple[list[int], list[float]] | None:
        """For a command naming ``names``: each name's world joint index and effort limit
        [N m]; None unless it names every joint once (remembered per name tuple)."""
        got = self._orders.get(names)
        if got is None:
            if sorted(names) != sorted(self.world.joint_names):
                return None
            order = [self.world.joint_names.index(j) for j in names]
            got = self._orders[names] = (order, self.world.effort_limits[order].tolist())
        return got

    def _world_order(self, order: list[int], u: list[float]) -> list[float]:
        cmd = [0.0] * self.world.n
        for i, v in zip(order, u):
            cmd[i] = v
        return cmd

    def _named_command(self, names: list[str], efforts: Any, what: str) -> list[float] | None:
        """The efforts named by ``names`` (each joint once, checked by the caller) in world
        order, clamped to the effort limits; None when rejected (counted)."""
        order, limits = self._order(tuple(names))
        u = self._check_effort(efforts, what, limits)
        return None if u is None else self._world_order(order, u)

    def _take_stamped(self, ns: int, cmd: list[float]) -> None:
        """Lockstep: a command stamped ``ns`` steps on only when it answers the published state."""
        if self._awaiting and ns == self._published_ns:
            self._cmd, self._cmd_delay = cmd, 0.0
            self._advance()
        elif ns <= self._published_ns:
            self.counters['late_commands'] += 1     # the answer to an older state: never a newer one's
            self._window['late_commands'] += 1
        else:
            self._reject_future(ns)

    def _on_scheduled_command(self, data: bytes) -> None:
        """A scheduled command: header.stamp = the state it answers (t_s), one point with the
        efforts and time_from_start = d T, the delay the controller computed it for. Realtime:
        it acts from the first period boundary at or after t_s + d T (``_due``), never
        earlier, so the torque meets the state it was predicted for even when it arrives
        early; one that arrives after that boundary acts from the next (counted as a missed
        schedule). Lockstep: it is the answer to the state of its stamp, as a stamped one."""
        msg = self._decoded(self._in.scheduled, data, 'scheduled command')
        if msg is None:
            return
        names = msg.joint_names
        if len(msg.efforts) != 1 or self._order(tuple(names)) is None or len(msg.efforts[0]) != len(names):
            self._reject(f'scheduled command with joints {names} and {len(msg.efforts)} points: need one point '
                         f'with an effort for each of {self.world.joint_names} once')
            return
        delay_ns = msg.time_from_start_ns[0]
        if delay_ns < 0 or delay_ns > self._live['max_command_delay'] * self._T_ns:
            self._reject(f'scheduled command: time_from_start {delay_ns * 1e-9:.4f} s is not within '
                         f'[0, max_command_delay = {self._live["max_command_delay"]:g} periods]')
            return
        cmd = self._named_command(names, msg.efforts[0], 'scheduled efforts')
        if cmd is None:
            return
        ns = msg.stamp_ns
        if self.mode == 'lockstep':
            self._take_stamped(ns, cmd)
            return
        if ns > self._published_ns:
            self._reject_future(ns)
            return
        if self._stamped is not None and ns <= self._stamped[0]:
            self.counters['late_commands'] += 1         # older than the one acting: superseded
            self._window['late_commands'] += 1
            return
        due = ns + delay_ns
        if self._first_answer or due <= self._published_ns:
            if not self._first_answer:                  # its boundary has passed (that tick latched
                self.counters['missed_schedules'] += 1  # before it came): it acts from the next
            self._stamped = (ns, cmd)
            self._scheduled = [c for c in self._scheduled if c[0] > ns]
            if self._first_answer:
                self._start_clock()
            return
        self._scheduled.append((ns, due, cmd))

    def _promote_due(self) -> None:
        """Realtime, at a period boundary: the newest scheduled command that is due now acts
        (and every older one is dropped); the rest wait for their boundary."""
        if not self._scheduled:
            return
        now = self._published_ns
        due = [c for c in self._scheduled if c[1] <= now]
        if not due:
            return
        newest = max(due, key=lambda c: c[0])
        if self._stamped is None or newest[0] > self._stamped[0]:
            self._stamped = (newest[0], newest[2])
        self._scheduled = [c for c in self._scheduled if c[0] > newest[0]]

    def _watchdog(self) -> None:
        # A controller that was restarted (killed, then started again) never saw the state
        # this plant waits on (it was published before the new one listened). So: the command
        # writers matched in the first lockstep_timeout of a wait are the base (discovery
        # finishing at the start included); later a writer that leaves lowers it (a dead
        # participant may also linger until its lease ends), and one more than the base (a
        # new controller) gets the state once more, when our joint states reach it. An
        # observer that joins writes no commands; a stalled controller adds no writer.
        # The same for the readers of our joint states: the new controller's reader must be
        # there too (a dead one may linger, so a count of them alone says nothing).
        writers = sum(sub.get_publisher_count() for sub in self.hot_subscriptions)
        readers = self._pub_js.get_subscription_count()
        if self._awaiting:
            if self._base_ns != self._published_ns:
                self._base_ns, self._writers_base, self._readers_base = self._published_ns, writers, readers
            if self._now() - self._published_at <= self._live['lockstep_timeout']:
                self._writers_base = max(self._writers_base, writers)
                self._readers_base = max(self._readers_base, readers)
            elif writers < self._writers_base or readers < self._readers_base:
                self._writers_base = min(self._writers_base, writers)
                self._readers_base = min(self._readers_base, readers)
            elif writers > self._writers_base and readers > self._readers_base \
                    and self._resent_ns != self._published_ns:
                self._resent_ns, self._writers_base, self._readers_base = self._published_ns, writers, readers
                self.counters['state_resends'] += 1
                self.get_logger().info(f'a new controller: the state of t = {self.world.t:.4f} s goes out again')
                self._publish_state()
        if self._awaiting and not self._warned_wait and \
                self._now() - self._published_at > self._live['lockstep_timeout']:
            self._warned_wait = True
            self.counters['lockstep_misses'] += 1
            self.get_logger().warning(f'lockstep: no answer to the state of t = {self.world.t:.4f} s for '
                                      f"{self._live['lockstep_timeout']} s; waiting for the controller")

    def realtime_tick(self) -> None:
        """Publish the state of now, latch the newest command, integrate one period (docstring)."""
        if self.done or self.diverged:
            return
        now = self._now()
        if self._last_tick:
            gap = (now - self._last_tick) / self.T
            if gap >= 2.0:      # whole periods lost: sim time now lags wall time by them
                lost = int(gap) - 1
                self.counters['overruns'] += lost
                self._window['overruns'] += lost
            elif gap > 1.5:
                self.counters['late_ticks'] += 1
                self._window['late_ticks'] += 1
        self._last_tick = now
        self._publish_state()
        self._latch()
        self._advance()

    def _latch(self) -> None:
        """Realtime: the effort for the period that starts now (t_k = the state just published)."""
        d = math.nan
        self._promote_due()
        if self._stamped is not None:
            d = (self._published_ns - self._stamped[0]) / self._T_ns
            cmd = self._stamped[1] if d <= self._live['max_command_delay'] else None
        elif self._array is not None and self._now() - self._array[0] <= self._live['command_timeout']:
            cmd = self._array[1]
        else:
            cmd = None
        if cmd is None:
            cmd, d = self._zero, math.nan
            if self.world.t > 0.0 or self._stamped is not None or self._array is not None:
                self.counters['stale_steps'] += 1
                self._window['stale'] += 1
                b_s = self._live['stale_damping']   # the stale action: damping at the velocity just published
                cmd = stale_action(self._qd_published, b_s, self._tau_limits, self._zero)
                self._log('warning', 'stale', f'no fresh command: damping b_s = {b_s:g} N m s/rad' if b_s > 0.0
                          else 'no fresh command: zero effort')
        else:
            self._window['delays'].append(d)
        self._cmd, self._cmd_delay = cmd, d

    def _advance(self) -> None:
        """One control period with the latched command, then (lockstep) the next state or the end."""
        self._awaiting = False
        if self.diverged:
            return
        t_jump, k_jump = self._stiffness_jump
        if k_jump > 0 and self.world.t <= t_jump < self.world.t + self.T:
            self.world.set_surface_stiffness(k_jump)
            self.get_logger().warning(f'fault injected: surface stiffness is now {k_jump:g} N/m')
        info = self.world.step(self._cmd)
        self.counters['steps'] += 1
        self.counters['saturated_steps'] += True in info.saturated.tolist()
        why = state_within_limits(*self.world.joint_state(), self._state_limits)
        if why is not None:     # a diverged simulation is no plant to control: stop, say so, exit 4
            self.diverged = f'at t = {self.world.t:.4f} s the arm left its URDF limits: {why}'
            self.get_logger().error(f'DIVERGED: {self.diverged}; stopped integrating (~/reset starts again)')
            self._publish_diagnostics()
            self._awaiting = False
            self.done = self.duration > 0.0      # a run with an end ends now; otherwise wait, frozen
            return
        if self.duration > 0.0 and self.world.t >= self.duration - 0.5 * self.world.config.physics_step:
            self._finish()
            return
        if self.mode == 'lockstep':
            self._publish_state()

    def _publish_state(self) -> None:
        obs = self.world.observe()
        if obs.truth.f_n < 0.0:      # ground truth for benchmarks: periods off the surface after contact
            self._touched = True
        elif self._touched:
            self.counters['off_surface_periods'] += 1
        ns = round(obs.t * 1e9)
        sec, nanosec = divmod(ns, 1_000_000_000)
        out = self._out
        if (ns // self._T_ns) % self._clock_every == 0:
            self._pub_clock.publish(out.clock(sec, nanosec))
        gap_start, gap_length = self._wrench_gap
        if not gap_start <= obs.t < gap_start + gap_length:   # (fault injection: no wrench in the gap)
            self._pub_wrench.publish(out.wrench(sec, nanosec, obs.force.tolist(), obs.torque.tolist()))
        if ns >= self._readers_at_ns or ns < self._readers_at_ns - self._readers_ns:   # (or a reset)
            self._look_for_readers(ns)
        if self._truth_read:
            self._pub_truth.publish(out.truth(sec, nanosec, obs.truth.values()
                                              + [float(self._cmd_delay) if self.world.t > 0.0 else math.nan]))
        q, qd, tau = obs.q.tolist(), obs.qd.tolist(), self.world.tau.tolist()
        self._qd_published = qd
        if not self._identity:
            q, qd, tau = ([v[i] for i in self._perm_l] for v in (q, qd, tau))
        self._pub_js.publish(out.joint_state(sec, nanosec, q, qd, tau))
        resent = ns == self._published_ns and self._awaiting
        self._published_ns = ns
        self._published_at = self._now()
        if not self._loop_started:
            self._loop_started = self._published_at
        self._awaiting = self.mode == 'lockstep'
        if not resent:      # a state sent once more (a new controller) is the same wait: warned once
            self._warned_wait = False

    def _look_for_readers(self, ns: int) -> None:
        """Whether ~/ground_truth has readers now (looked at every READERS_CHECK_S)."""
        self._readers_at_ns = ns + self._readers_ns
        self._truth_read = self._pub_truth.get_subscription_count() > 0

    def _finish(self) -> None:
        self.done = True
        wall = self._now() - self._loop_started if self._loop_started else math.nan
        self.get_logger().info(f'duration {self.duration} s reached at t = {self.world.t:.4f} s '
                               f'({wall:.3f} s wall since state 0: {self.world.t / wall:.2f}x real time): '
                               + self.summary())

    def summary(self) -> str:
        return ', '.join(f'{k} {v}' for k, v in self.counters.items())

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.world.reset()
        self._cmd, self._cmd_delay = self._zero, math.nan
        self._array = self._stamped = None
        self._scheduled.clear()
        self._published_ns = -1
        self.done = False
        self.diverged = ''
        if not self._start_timer.is_canceled():
            response.success, response.message = True, f'reset to t = 0 ({self.mode} loop not started yet)'
            return response
        if self.mode == 'lockstep':
            self._publish_state()
            response.success, response.message = True, 'reset to t = 0; state 0 published'
        else:
            response.success, response.message = True, 'reset to t = 0; state 0 goes out at the next period'
        return response

    def _publish_diagnostics(self) -> None:
        """Counters since the start, and the last second's delays and events with the level
        they give (WARN: late or stale periods, rejected or late commands; OK otherwise)."""
        win, self._window = self._window, dict(delays=[], stale=0, late_ticks=0, overruns=0, rejected=0,
                                               late_commands=0)
        if self._pub_diag.get_subscription_count():    # (nobody reads them: not built)
            self._pub_diag.publish(self._diagnostics(win))

    def _diagnostics(self, win: dict[str, Any]) -> DiagnosticArray:
        """The diagnostics of the window ``win`` (plain Python: no array work once a second)."""
        status = DiagnosticStatus(name='vsa_plant_sim: loop', hardware_id='pybullet')
        events = win['stale'] + win['late_ticks'] + win['overruns'] + win['rejected']
        waiting = self._awaiting and self._warned_wait
        status.level = (DiagnosticStatus.ERROR if self.diverged else
                        DiagnosticStatus.WARN if events or waiting else DiagnosticStatus.OK)
        running = f'{self.mode}, t = {self.world.t:.3f} s' + (', waiting for the controller' if waiting else '')
        status.message = f'DIVERGED {self.diverged}' if self.diverged else running
        d = win['delays']
        known = bool(d) and not any(math.isnan(v) for v in d)      # (NaN: an unstamped command acted)
        window = {'delay_median_periods': statistics.median(d) if known else math.nan,
                  'delay_max_periods': max(d) if known else math.nan,
                  **{f'{k}_last_s': v for k, v in win.items() if k != 'delays'}}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in {**self.counters, **window}.items()]
        msg = DiagnosticArray(status=[status])
        ns = round(self.world.t * 1e9)
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return msg

    def wait_for_readers(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until every reader acknowledged what we published: a
        process that exits first takes its unsent samples with it."""
        for pub in (self._pub_clock, self._pub_wrench, self._pub_truth, self._pub_js):
            pub.wait_for_all_acked(Duration(seconds=timeout))

    def destroy_node(self) -> None:
        if self.world is not None:
            self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point: run the plant until duration, SIGINT or shutdown; 0 on a clean end."""
    print_help_and_exit_if_asked(sys.argv[1:] if args is None else args, 'vsa_plant_sim', __doc__,
                                 'the README\'s plant parameter table and `ros2 param list /vsa_plant_sim`')
    # SIGINT / SIGTERM, however many and whenever (also during the shutdown below, as under
    # `ros2 launch` or a repeated Ctrl-C), only set the flag: nothing is raised mid-call
    with StopFlag(final=True) as stop:
        return _run(args, stop)


def _run(args: list[str] | None, stop: StopFlag) -> int:
    prefer_synchronous_publishing()      # (before the context starts: vsa_shared.ros_loop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = PlantNode()
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        loop = LeanLoop(executor, node.hot_subscriptions, node.hot_timers, passive=node.passive_subscriptions,
                        service_period=SERVICE_PERIOD[node.mode])
        node.external_period = node.mode == 'realtime'
        while rclpy.ok() and not node.done and not stop:
            if node.clock_origin is not None and node.external_period:   # realtime, the clock runs
                run_periods(node, executor, lambda: node.done or bool(stop), SERVICE_PERIOD['realtime'])
                break
            loop.spin_once(0.05)
    except ExternalShutdownException:
        pass
    except (ValueError, FileNotFoundError, ParameterException) as e:   # a bad parameter: one line
        print(f'vsa_plant_sim: cannot start: {e}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            if not node.done:  # SIGINT or shutdown: the context may be gone, so no rosout
                print(f'vsa_plant_sim stopped at t = {node.world.t:.4f} s: {node.summary()}', file=sys.stderr)
            elif rclpy.ok():   # the end: what we published reaches every reader (a lagging recorder)
                node.wait_for_readers(5.0)
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_DIVERGED if node is not None and node.diverged else 0


if __name__ == '__main__':
    sys.exit(main())
