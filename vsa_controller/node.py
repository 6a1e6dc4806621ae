"""ROS 2 node around the VSA core (Yao, Chan and Wang, Automatica 30(9), 1994).

One control step of the core per answered joint state: ``joint_states`` +
``ft_sensor/wrench`` (matched by stamp) in; ``effort_controller/commands_stamped``
(sensor_msgs/JointState: header.stamp = the answered joint state's stamp, name = ``joints``,
effort [N m]) and ``effort_controller/commands`` (std_msgs/Float64MultiArray ordered by
``joints``, the ros2_control JointGroupEffortController convention) out, in realtime also
``effort_controller/commands_scheduled`` (trajectory_msgs/JointTrajectory: the same stamp,
one point with the efforts and time_from_start = d T, the delay the step was computed
for, so a scheduling plant applies it from t_s + d T on), computed at t = the
stamp of the answered joint state, never the node's own clock. ``~/errors`` and ``~/state``
carry e_p, e_f and the step's diagnostics (layout: docs/topics.md). All names relative.

Loop modes (``mode``, docs/architecture.md "Time"). ``lockstep``: every joint state is
answered, in order, from reliable deep queues; a joint state whose wrench is not there
waits up to ``wrench_wait`` wall seconds for it (plus a 1 ms grace for a wrench already
queued behind the deadline). ``realtime``: the node reads sensor-data QoS (best effort,
depth 1) and answers the newest joint state; states it never saw are counted
(``dropped_states``, from the stamps), never silently lost; a joint state whose wrench of
the same stamp is not there within ``wrench_wait`` (realtime params: 0.5 ms, as the plant
sends the pair back to back) uses the newest wrench at most ``wrench_timeout`` old with the
adaptation frozen.

Parameters: every gain of ``gains.GAIN_TABLE`` under its paper symbol (live; validated
with ``make_gains`` on the merged values, refused with the ValueError text), every
structural key of ``config.STRUCTURAL_DEFAULTS`` (read-only) and the node's own
``NODE_PARAMS``. The own gains of every law (``<law>.*``, ``robust.*``) are validated by
that law's table at write time, whether it is the active law or not. A write of
``adaptation``, ``beta_hat_0``, ``beta_min``, ``beta_max`` or ``projection`` moves beta_hat
when it is applied (into the new box; to beta_hat_0 when fixed), never in a later step.
The environment's unknowns (k_e, mu, r_fe) are never read from the plant.

Input policy: a JointState must name every joint of ``joints`` exactly once, with as many
positions and velocities as names and finite values for our joints; extra joints (e.g. a
gripper) are ignored. Anything else is rejected (throttled error) and answered with
nothing. A wrench must be finite and in ``tool_frame``. Without a matching wrench the step
uses the last wrench if it is at most ``wrench_timeout`` sim seconds old, with the
adaptation frozen, else ``hold_torque``; both are flagged ``wrench_stale`` in ``~/state``.
``main`` spins the two sensor subscriptions with :class:`vsa_shared.ros_loop.LeanLoop`.

The answer's cost (benchmarks/bench_node_answer.py). The joint state and the wrench are
taken as their serialized bytes and read by :mod:`vsa_shared.cdr_read` (no message
conversion; anything it does not read goes to the typesupport); the joint names are
checked once per list of names; the commands, ``~/errors`` and ``~/state`` go out as
serialized bytes with the numbers patched in (:mod:`vsa_controller.node_messages`); the
delay prediction, the normal force and the errors at the measurement share one kinematics
pass (``DelayCompensator.tool_pass``, ``normal_force``, ``observe_and_predict``, ``errors``:
the same numbers as ``force_from_wrench`` and ``errors_at``, bit for bit); f_nd(t) is
evaluated once per step, sim time read once per /clock message. The wrench sign check,
diagnostics, ``~/state`` and the bookkeeping follow the commands.
"""
from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict, deque
from typing import Any, NamedTuple

import numpy as np
import rclpy
import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from vsa_shared.cdr_read import JointStateLayout, JointStateView, Stamp, WrenchLayout, WrenchStampedView
from vsa_shared.cdr_read import read as read_message
from vsa_shared.param_check import ParamSpec
from vsa_shared.ros_loop import WRITER_DEPTH, LeanLoop, prefer_synchronous_publishing, take_one
from vsa_shared.cli import print_help_and_exit_if_asked
from vsa_shared.signals import StopFlag
from vsa_shared.throttle import Throttle, log_throttled

from .config import STRUCTURAL_DEFAULTS, STRUCTURAL_DOC, build
from .controller import ControllerState, Measurement
from .delay import (DELAY_PARAMS, MAX_LOOP_DELAY, DelayCompensator, ToolPass, check_loop_delay, errors_at,
                    measured_errors)
from .gains import GAIN_NAMES, GAIN_TABLE, GainSpec, make_gains
from .input_gate import InputGate
from .lean_step import Answer, LeanStep, Measured
from .laws import DEFAULT_LAW, LAW_GAIN_TABLES, LAW_NAMES, build_law, check_own_gains, law_of_parameter
from .robust_gains import PREFIX as ROBUST_PREFIX
from .robust_gains import ROBUST_TABLE
from .node_messages import EffortArray, ScheduledEffort, StampedValues
from .node_params import CONTROLLER_SPECS, validate_controller_parameters
from .plausibility import GATE_SPECS, adaptation_allowed, make_gate_limits, wrench_fresh
from .supervisor import (PREFIX, SUPERVISOR_TABLE, SupervisorInput, initial_supervisor_state, input_from_step,
                         make_limits, quiet_state, safe_torque, supervise)

NODE_NAME = 'vsa_controller'
READY = 'vsa_controller ready'
ACTIVE = 'vsa_controller active'
"""Logged when the lifecycle reaches 'active' (the launcher asks the lifecycle state itself)."""
"""Logged once the node listens (the launcher waits for it)."""

MODES = ('lockstep', 'realtime')
WRENCH_CONVENTIONS = ('force_on_environment', 'force_on_sensor')
SIGN_CHECK_STEPS = 40
"""Steps that want contact after which the measured normal force's sign is checked once."""
NODE_PARAMS: dict[str, ParamSpec] = CONTROLLER_SPECS
"""The node's own parameters (vsa_controller.node_params.NODE_TABLE) and the input gates'
(gate.*, vsa_controller.plausibility.GATE_TABLE), validated by their specs."""
EXIT_SAFE_MODE = 3
"""Exit status of a controller that ended in the supervisor's safe mode (the launcher reports it)."""
GRACE_NS = 1_000_000
"""When wrench_wait expires, one more millisecond in which a wrench already queued (the
process was descheduled past the deadline) is taken before the stale policy applies."""
REALTIME_GRACE_NS = 200_000
"""[ns] realtime: the grace after wrench_wait, for the same reason: a late wake finds the
expired deadline and the wrench together and serves the timer first. Seen under load
without it: runs whose steps were answered with the previous period's wrench, state after
state ("no wrench for t: using the one of t - T"), until the supervisor's stale-wrench
limit tripped, while the recorder got every wrench on time."""
LEAD_WINDOW = 32
"""Recent steps whose lead (deciding d to the commands out) the measured delay looks at: it
takes their 90th percentile, so a single stall does not inflate the next steps' d."""
STAMP_BUFFER = 32
"""Wrenches kept for matching by stamp (a few periods of reordering in realtime mode)."""
WRENCH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STAMP_BUFFER, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Realtime wrenches: sensor data too, but kept a few deep, since each is matched by stamp
to its joint state: with depth 1 a node that fell a period behind found the wrench of its
state already replaced by the next one's, and answered it stale or held."""
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable with a deep history on both sides: a momentarily slow reader (a recorder on a
loaded machine) still gets every sample we write, and a burst from a second, broken
joint_states publisher cannot push the plant's real state out of our reader queue."""
WRITER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=WRITER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
"""The commands and diagnostics writers: reliable, WRITER_DEPTH deep (vsa_shared.ros_loop),
so a reader that stalls for a few seconds still gets every sample."""
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Realtime joint states (REP 2003 sensor data): only the newest sample matters; a late one
is worth less than the next."""
_TYPES = {str: ParameterType.PARAMETER_STRING, float: ParameterType.PARAMETER_DOUBLE,
          bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER}


class _Pending(NamedTuple):
    key: tuple[int, int]
    t: float
    q: np.ndarray
    qd: np.ndarray
    stamp: Any
    sent_ns: int = 0        # the joint state's source timestamp (the plant's wall clock) [ns]
    received_ns: int = 0    # when our middleware received it [ns]


#: joint states read field by field, without a hit of the learned layout, before the node stops learning it
LAYOUT_RELEARN = 8


def _pending(sec: int, nanosec: int, q: np.ndarray, qd: np.ndarray, stamp: Any, info: dict[str, int] | None
             ) -> _Pending:
    """The _Pending of a joint state stamped (sec, nanosec), with the middleware's message
    info (its source and received timestamps, when given)."""
    info = info or {}
    return _Pending((sec, nanosec), sec + 1e-9 * nanosec, q, qd, stamp, int(info.get('source_timestamp', 0)),
                    int(info.get('received_timestamp', 0)))


def stamp_key(stamp: Any) -> tuple[int, int]:
    """A builtin_interfaces/Time as a hashable (sec, nanosec)."""
    return int(stamp.sec), int(stamp.nanosec)


def indexed(prefix: str, size: int, plain_if_one: bool = False) -> list[str]:
    """'s0', 's1', ... (or just 's' when size is 1 and ``plain_if_one``)."""
    return [prefix] if plain_if_one and size == 1 else [f'{prefix}{i}' for i in range(size)]


def gain_descriptor(spec: GainSpec) -> tuple[Any, ParameterDescriptor]:
    """Default value and descriptor of one GAIN_TABLE row as a ROS parameter."""
    desc = ParameterDescriptor(description=f'{spec.meaning} [{spec.unit}]; valid: {spec.valid_range()}')
    if spec.kind in ('choice', 'bool'):
        desc.type = _TYPES[str if spec.kind == 'choice' else bool]
        if spec.kind == 'choice':
            desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
        return spec.default, desc
    # numbers: dynamic typing, so `ros2 param set ... K_s "[50, 50]"` (integers) works; make_gains
    # validates the value (and _validate_parameters its type)
    desc.dynamic_typing = True
    if spec.kind.startswith('scalar_'):
        return float(spec.default), desc
    return [float(v) for v in spec.default], desc


def structural_descriptor(name: str, default: Any) -> tuple[Any, ParameterDescriptor]:
    """Default and read-only descriptor of one structural parameter (numbers: dynamic typing,
    so an integer in a params file or on the command line is accepted; build() validates)."""
    desc = ParameterDescriptor(description=STRUCTURAL_DOC.get(name, name), read_only=True)
    if isinstance(default, (list, tuple)):
        is_str = bool(default) and isinstance(default[0], str)
        if is_str:
            desc.type = ParameterType.PARAMETER_STRING_ARRAY
            return list(default), desc
        desc.dynamic_typing = True
        return [float(v) for v in default], desc
    if isinstance(default, (str, bool)):
        desc.type = _TYPES[type(default)]
        return default, desc
    desc.dynamic_typing = True
    return default, desc


GAIN_KINDS = {spec.name: spec.kind for spec in GAIN_TABLE}
ESTIMATE_GAINS = frozenset({'adaptation', 'beta_hat_0', 'beta_min', 'beta_max', 'projection'})
"""Gains whose change moves the estimate beta_hat by itself (into the new projection box, or
to beta_hat_0 when fixed): applied when the write is, so a step never moves it on their
account (a frozen step keeps beta_hat as it is)."""


def _check_number_type(name: str, value: Any, kind: str) -> None:
    """A numeric gain must be numbers (int or float), never a bool or a string."""
    if kind in ('choice', 'bool'):
        return
    items = value if isinstance(value, (list, tuple)) else [value]
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in items):
        raise ValueError(f'{name}: {value!r} must be a number or a list of numbers')


def _plain(value: Any) -> Any:
    return list(value) if hasattr(value, '__len__') and not isinstance(value, str) else value


class VSAControllerNode(LifecycleNode):
    """The controller node; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare()
        # the values a params file or -p gave at start-up get the same checks as live writes
        validate_controller_parameters({name: self._value(name) for name in NODE_PARAMS})
        for name, spec in GAIN_KINDS.items():
            _check_number_type(name, self._value(name), spec)
        structural = {k: self._value(k) for k in STRUCTURAL_DEFAULTS if k != 'effort_limits'}
        self._ctrl, self._gains = build({**structural, **self._gain_values(), 'effort_limits': []})
        limits = self._declare_effort_limits(self._ctrl.effort_limits)
        if not np.array_equal(limits, self._ctrl.effort_limits):
            self._ctrl, self._gains = build({**structural, **self._gain_values(), 'effort_limits': limits})
        self._ctrl.warm_up()    # compile (or load from numba's cache) the fast path before the first state
        self.dims = self._ctrl.dims
        self.joints: list[str] = list(structural['joints'])
        self.tool_frame: str = structural['tool_frame']
        self.mode: str = self._value('mode')
        if self.mode not in MODES:
            raise ValueError(f'mode: {self.mode!r} must be one of {", ".join(MODES)}')
        self._T_ns = round(self._ctrl.T * 1e9)
        self.wrench_frame: str = self._value('wrench_frame') or self.tool_frame
        self._wrench_frame_id = self._ctrl.model.frame_id(self.wrench_frame)
        convention = self._value('wrench_convention')
        if convention not in WRENCH_CONVENTIONS:
            raise ValueError(f'wrench_convention: {convention!r} must be one of {", ".join(WRENCH_CONVENTIONS)}')
        self._wrench_sign = 1.0 if convention == 'force_on_environment' else -1.0
        self._sign_check: list[float] = []    # f_n of the first steps that want contact
        self.law_name: str = self._value('law')
        if self.law_name not in LAW_NAMES:
            raise ValueError(f'law: {self.law_name!r} must be one of {", ".join(LAW_NAMES)}')
        self._lawobj = self._build_law()
        self._state = self._ctrl.initial_state(self._gains) if self._lawobj is None else self._lawobj.initial_state()
        self.loop_delay = check_loop_delay(self._value('loop_delay'))
        self._comp: DelayCompensator | None = None
        self._lean: tuple[Any, LeanStep | None] = (False, None)   # (the comp it was built for, it)
        # (state index k, the delay d it was computed for, tau): it acts from the period k + d on
        self._history: deque[tuple[int, int, np.ndarray]] = deque(maxlen=MAX_LOOP_DELAY + 2)
        self._step_d = 0                 # the d of the last step (delay_estimate when measured)
        self._decided_ns = 0             # wall time the last d was decided (0: none pending)
        self._leads: deque[int] = deque(maxlen=LEAD_WINDOW)   # decided-to-commands-out [ns]
        self._lead_ns = 0                # their 90th percentile
        self._prev: tuple[int, np.ndarray, np.ndarray] | None = None   # last answered: index, f_n, q'
        self._w_hat: np.ndarray | None = None
        self._limits = make_limits(self._supervisor_values())
        self._sup = initial_supervisor_state()
        self.trips: list[str] = []
        self._throttler = Throttle(self._value('log_throttle'))
        self._input_gate = InputGate(make_gate_limits(self._gate_values(), structural['robot_description_file'],
                                                      self.joints))
        self._last_arrival = time.monotonic()
        self._silent = False
        self._frozen = True
        self._clock_seen = False
        self._clock_ns: int | None = None          # the last reading of sim time (_clock_now)
        self._watched_clock_sub: Any = None
        self._pending: _Pending | None = None
        self._wait_armed = False        # the wrench_wait timer runs (armed for a pending joint state)
        self._js_names: list[str] | None = None     # the last joint names accepted, and the indices of
        self._js_idx: list[int] | None = None       # our joints in them (None: the same order)
        self._js_layout: JointStateLayout | None = None     # the serialized joint states' (exactly our joints)
        self._js_misses = 0                         # states since the layout last read one
        self._w_layout: WrenchLayout | None = None   # the serialized wrenches'
        self._w_misses = 0
        self._grace = False
        self._wrenches: OrderedDict[tuple[int, int], tuple[float, np.ndarray]] = OrderedDict()
        self._last_wrench: tuple[float, np.ndarray] | None = None
        self._last_state_t = -np.inf   # joint states come in order from one writer: a step back is a reset
        self._last_state_ns: int | None = None
        self.counters = dict(steps=0, dropped_states=0, rejected_joint_states=0, rejected_wrenches=0,
                             stale_wrench_steps=0, hold_steps=0)
        self._steps = 0
        self._age_ns = 0               # realtime: how old the answered state was when we published [ns]
        self.step_times: list[float] = []
        self.answer_times: list[float] = []
        self._names_state = self._state_names()
        n, m = self.dims.n, self.dims.m
        self._names_errors = indexed('e_p', n - m, True) + indexed('e_f', m, True)

        self._law_names = frozenset(n for n, _, _ in self._law_param_rows())
        self._other_names = self._law_names | frozenset(GAIN_NAMES) | frozenset(STRUCTURAL_DEFAULTS) | frozenset(
            DELAY_PARAMS) | {'law', 'autostart'} | {
            PREFIX + spec.name for spec in SUPERVISOR_TABLE} | {
            'mode', 'wrench_frame', 'wrench_convention', 'use_sim_time', 'start_type_description_service'}
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._sensor_qos = QOS if self.mode == 'lockstep' else SENSOR_QOS
        self._wrench_qos = QOS if self.mode == 'lockstep' else WRENCH_QOS
        self.hot_subscriptions: list[Any] = []
        self._pub_err = self.create_publisher(JointState, '~/errors', WRITER_QOS)
        self._pub_state = self.create_publisher(JointState, '~/state', WRITER_QOS)
        self.create_service(Trigger, '~/reset_adaptation', self._reset_adaptation)
        self.create_service(Trigger, '~/reset_supervisor', self._reset_supervisor)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._last_t = 0.0
        self._window = dict(steps=0, dropped=0, stale=0, hold=0, saturated=0, contact_lost=0, fault=0)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_status, clock=steady)
        self.create_timer(0.05, self._watch_plant, clock=steady)
        self._wait_timer = self.create_timer(self._value('wrench_wait'), self._on_wait_expired, clock=steady,
                                             autostart=False)
        self._warm_up()
        self._active = False           # lifecycle: only an active controller runs the law
        self._gate = self.create_timer(0.02, self._listen, clock=steady)
        self._listen()
        if self._value('autostart'):
            self.trigger_configure()
            self.trigger_activate()

    # --- lifecycle (managed node): unconfigured and inactive hold safely, active runs the law ---
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().info('configured: answering with the safe hold until activated')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        self.get_logger().info(f'{ACTIVE}: the law runs ({self.law_name})')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self.get_logger().info('deactivated: answering with the safe hold (hold_torque)')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._state = self._ctrl.initial_state(self._gains) if self._lawobj is None else self._lawobj.initial_state()
        self._sup = initial_supervisor_state()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return TransitionCallbackReturn.SUCCESS

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) the fast path and build the predictor now, so
        that the first control step costs what every other does: in realtime a first step of
        seconds would leave the arm uncommanded."""
        self._ctrl.warm_up()
        if self.loop_delay:
            self._comp = DelayCompensator(self._ctrl)
        # one throw-away pass through everything a step touches, on a state where the law is
        # defined: first calls load kernels, specialise numba's dispatch and fill caches
        n, m = self.dims.n, self.dims.m
        limits = self._input_gate.limits
        rng = np.random.default_rng(0)
        lo, hi = np.maximum(limits.q_min, -np.pi), np.minimum(limits.q_max, np.pi)
        for _ in range(50):
            meas = Measurement(0.0, rng.uniform(lo, hi), np.zeros(n), np.full(m, -5.0))
            res = self._ctrl.step(self._gains, self._state, meas)
            if not res.diagnostics.fault:
                break
        self._ctrl.force_from_wrench(meas.q, np.zeros(3), 0.0)
        if self._comp is not None:
            sent = [np.zeros(n)] * self.loop_delay
            w = self._comp.observe(meas, meas.qd, np.zeros(n), meas.f_n, None)
            self._comp.step(self._gains, self._state, meas, sent, meas.f_n, w)
            tool = self._comp.tool_pass(meas.q)             # the node's one-pass path (compiled kernels)
            self._force_from_wrench(meas.q, np.zeros(3), 0.0, tool)
            self._comp.observe_and_predict(self._gains, meas, meas.qd, np.zeros(n), sent, meas.f_n, w, self._state,
                                           tool)
            if tool is not None:
                self._comp.errors(tool, 0.0, meas.f_n, meas.f_n)
            measured_errors(self._ctrl, meas)
        if (lean := self._lean_step()) is not None:
            lean.warm(self._gains)                            # the whole law call (lean_kernel)
        if self._lawobj is not None:
            self._lawobj.step(self._state, meas)
        inp = input_from_step(0.0, res.diagnostics, meas.f_n, self._ctrl.f_nd(0.0)[0], self._gains.Delta)
        supervise(self._limits, initial_supervisor_state(), inp)
        safe_torque(self._ctrl, meas.q, meas.qd, 0.0, self._limits)

    def _listen(self) -> None:
        """Create the command publisher and the subscriptions (once ``wait_for_state_subscribers`` hear us)."""
        if self._pub_state.get_subscription_count() < self._value('wait_for_state_subscribers'):
            return
        self._gate.cancel()
        if hasattr(self, '_pub_cmd'):
            return
        # the outgoing messages (serialized once, numbers patched in) before any writer appears:
        # a lockstep plant sends its state when it sees our command writers, and the readers
        # below must be there by then
        self._msg_cmd = StampedValues(self.joints, 'effort')
        self._msg_scheduled = ScheduledEffort(self.joints)
        self._msg_array = EffortArray(len(self.joints))
        self._msg_errors = StampedValues(self._names_errors, 'position')
        self._msg_state = StampedValues(self._names_state, 'position')
        self._pub_cmd = self.create_publisher(Float64MultiArray, 'effort_controller/commands', WRITER_QOS)
        self._pub_cmd_stamped = self.create_publisher(JointState, 'effort_controller/commands_stamped', WRITER_QOS)
        # realtime: the same command with the delay it was computed for (a plant with
        # command_input 'scheduled' applies it from t_k + d T on, never earlier)
        self._pub_cmd_scheduled = (self.create_publisher(JointTrajectory, 'effort_controller/commands_scheduled',
                                                         WRITER_QOS)
                                   if self.mode == 'realtime' else None)
        # the clock first (the stamp gate compares with it), then the wrench: a pair that arrived
        # together is matched in one turn of the loop. (rclpy's sim-time subscription is private:
        # without it the executor's turns serve /clock, tens of ms late.)
        clock_sub = getattr(getattr(self, '_time_source', None), '_clock_sub', None)
        if clock_sub is not None:
            self.hot_subscriptions.append(clock_sub)
            # sim time changes only when a /clock message is taken: the node's reading of it is
            # kept until the next one (_clock_now)
            on_clock = clock_sub.callback

            def clock_callback(msg: Any) -> None:
                on_clock(msg)
                self._clock_ns = None
            clock_sub.callback = clock_callback
            self._watched_clock_sub = clock_sub
        # (both taken as their serialized bytes and read by vsa_shared.cdr_read: no message conversion)
        self._wrench_sub = self.create_subscription(WrenchStamped, 'ft_sensor/wrench', self._on_wrench_bytes,
                                                    self._wrench_qos, raw=True)
        self.hot_subscriptions += [
            self._wrench_sub,
            self.create_subscription(JointState, 'joint_states', self._on_joint_state_bytes, self._sensor_qos,
                                     raw=True)]
        self._passive_clock = [clock_sub] if clock_sub is not None else []
        self._passive_both = self._passive_clock + [self._wrench_sub]
        self.get_logger().info(f'{READY}: {self.mode}, joints {self.joints}, n={self.dims.n} m={self.dims.m} '
                               f'k={self.dims.k}, switching {self._gains.switching}, '
                               f'adaptation {self._gains.adaptation}')

    # --- parameters ------------------------------------------------------------------
    def _declare(self) -> None:
        decl = [(s.name, *gain_descriptor(s)) for s in GAIN_TABLE]
        for name, default in STRUCTURAL_DEFAULTS.items():
            if name == 'effort_limits':
                continue        # declared once the URDF is read, with its limits (_declare_effort_limits)
            value, desc = structural_descriptor(name, default)
            decl.append((name, value, desc))
        for spec in NODE_PARAMS.values():
            decl.append((spec.name, spec.default, ParameterDescriptor(
                description=f'{spec.meaning} [{spec.unit}]; valid: {spec.valid_range()}', dynamic_typing=True)))
        for name, (default, meaning, _low) in DELAY_PARAMS.items():
            decl.append((name, default, ParameterDescriptor(description=meaning, dynamic_typing=True)))
        for spec in SUPERVISOR_TABLE:
            decl.append((PREFIX + spec.name, spec.default, ParameterDescriptor(
                description=f'{spec.meaning} [{spec.unit}]; valid: {spec.valid_range()}',
                dynamic_typing=not isinstance(spec.default, bool))))
        decl.append(('wrench_frame', '', ParameterDescriptor(
            description="URDF frame the wrench is measured in ('' = tool_frame); its force is rotated into "
                        'the tool frame with our kinematics (only the force is used, so no lever arm)',
            type=ParameterType.PARAMETER_STRING, read_only=True)))
        decl.append(('wrench_convention', 'force_on_environment', ParameterDescriptor(
            description="the wrench's sign: 'force_on_environment' (the force the tool exerts on the surface, "
                        "this project's plant) or 'force_on_sensor' (the force acting on the sensor, common "
                        'for F/T drivers and force_torque_sensor_broadcaster)', type=ParameterType.PARAMETER_STRING,
            read_only=True, additional_constraints='one of: ' + ', '.join(WRENCH_CONVENTIONS))))
        decl.append(('autostart', True, ParameterDescriptor(
            description='configure and activate at start (false: a managed node that waits in unconfigured, '
                        'answering with the safe hold, for `ros2 lifecycle set` or a manager)',
            type=ParameterType.PARAMETER_BOOL, read_only=True)))
        decl.append(('law', DEFAULT_LAW, ParameterDescriptor(
            description="the control law: 'vsa' (the paper's), 'robust_vsa' (beyond the paper), or a baseline "
                        "on the same estimated model: 'vsc' (non-adaptive, case 3), 'hybrid_pi', 'impedance', "
                        "'arc'", type=ParameterType.PARAMETER_STRING, read_only=True,
            additional_constraints='one of: ' + ', '.join(LAW_NAMES))))
        for name, default, meaning in self._law_param_rows():
            decl.append((name, default, ParameterDescriptor(description=meaning, dynamic_typing=True)))
        decl.append(('mode', 'lockstep', ParameterDescriptor(
            description="the plant's loop: 'lockstep' (answer every state, in order) or 'realtime' (answer "
                        'the newest state, count the dropped ones)', type=ParameterType.PARAMETER_STRING,
            read_only=True, additional_constraints='one of: ' + ', '.join(MODES))))
        self.declare_parameters('', decl)

    @staticmethod
    def _law_param_rows() -> list[tuple[str, Any, str]]:
        """(name, default, description) of every law's own gains (<law>.<name>; robust.<name>)."""
        rows = [(f'{law}.{g.name}', g.default, f'{g.meaning} [{getattr(g, "unit", "")}]; used with law: {law}')
                for law, table in LAW_GAIN_TABLES.items() for g in table]
        rows += [(ROBUST_PREFIX + r.name, r.default, f'{r.meaning} [{r.unit}]; valid: {r.valid_range()}; '
                  'used with law: robust_vsa') for r in ROBUST_TABLE]
        return [(n, [float(x) for x in d] if isinstance(d, (list, tuple)) else d, m) for n, d, m in rows]

    def _law_own_values(self, law: str) -> dict[str, Any]:
        """The current values of the own gains of ``law`` (<law>.<name>; robust.<name>)."""
        return {n: self._value(n) for n, _, _ in self._law_param_rows() if law_of_parameter(n) == law}

    def _law_values(self) -> dict[str, Any]:
        """Everything build_law reads: structure, gains, the law's own gains."""
        values = {k: self._value(k) for k in STRUCTURAL_DEFAULTS}
        values.update(self._gain_values())
        values.update({n: self._value(n) for n, _, _ in self._law_param_rows()})
        values['law'] = self.law_name
        return values

    def _build_law(self, overrides: dict[str, Any] | None = None) -> Any:
        """The law object for a law other than the paper's (None for 'vsa': the fast core path)."""
        if self.law_name == 'vsa':
            return None
        return build_law(self.law_name, {**self._law_values(), **(overrides or {})})

    def _declare_effort_limits(self, urdf_limits: np.ndarray) -> list[float]:
        """effort_limits, declared with the URDF's limits as its value (so `ros2 param dump`
        shows what is used and a dump starts the node unchanged); read-only."""
        value, desc = structural_descriptor('effort_limits', [float(v) for v in urdf_limits])
        return [float(v) for v in self.declare_parameter('effort_limits', value, desc).value]

    def _value(self, name: str) -> Any:
        """A parameter's value, read from rclpy once and kept until a write changes it (the
        control step reads several every period; _apply_parameters drops what changed)."""
        cache = self.__dict__.setdefault('_values', {})
        if name not in cache:
            cache[name] = _plain(self.get_parameter_or(name, Parameter(name, value=[])).value)
        return cache[name]

    def _gain_values(self) -> dict[str, Any]:
        return {name: self._value(name) for name in GAIN_NAMES}

    def _gate_values(self) -> dict[str, Any]:
        return {name: self._value(name) for name in GATE_SPECS}

    def _supervisor_values(self) -> dict[str, Any]:
        return {spec.name: self._value(PREFIX + spec.name) for spec in SUPERVISOR_TABLE}

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Every write, by its table: names (no '' or other non-names), types (an int for a
        double is fine, a bool or a string for a number is not), ranges, times that must fit a
        timer; gains, supervisor limits and gates as a whole. A refusal changes nothing."""
        updates = {p.name: _plain(p.value) for p in params}
        changed = {k: v for k, v in updates.items() if k in GAIN_NAMES}
        limits = {k[len(PREFIX):]: v for k, v in updates.items() if k.startswith(PREFIX)}
        gates = {k: v for k, v in updates.items() if k in GATE_SPECS}
        try:
            validate_controller_parameters(updates, self._other_names)
            for name, value in changed.items():
                _check_number_type(name, value, GAIN_KINDS[name])
            if changed:
                make_gains({**self._gain_values(), **changed}, self.dims, self._ctrl.parameterization)
            if gates:
                make_gate_limits({**self._gate_values(), **gates}, self._value('robot_description_file'), self.joints)
            law_own = {k: v for k, v in updates.items() if k in self._law_names}
            if self.law_name != 'vsa' and (law_own or changed):
                self._build_law({**law_own, **changed})         # the law validates its own gains
            for law in {law_of_parameter(k) for k in law_own} - {self.law_name, None}:
                # a law that is not the active one: its own table (the active one was built above)
                check_own_gains(law, {**self._law_own_values(law), **law_own}, self.dims)
            if limits:
                make_limits({**self._supervisor_values(), **limits})
            for p in params:
                if p.name == 'loop_delay':
                    check_loop_delay(p.value)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            self.__dict__.get('_values', {}).pop(p.name, None)
        if any(p.name in GAIN_NAMES for p in params):
            self._gains = make_gains(self._gain_values(), self.dims, self._ctrl.parameterization)  # validated before
            if self._lawobj is None and any(p.name in ESTIMATE_GAINS for p in params):
                self._state = self._ctrl.conform_state(self._gains, self._state)
            self.get_logger().info('gains changed: ' + ', '.join(f'{p.name}={_plain(p.value)}' for p in params))
        if any(p.name.startswith(PREFIX) for p in params):
            self._limits = make_limits(self._supervisor_values())   # validated just before
        if self.law_name != 'vsa' and any(p.name in GAIN_NAMES or p.name in self._law_names for p in params):
            self._lawobj = self._build_law()     # validated just before; the law's state carries on
        if any(p.name in GATE_SPECS for p in params):
            self._input_gate.set_limits(make_gate_limits(self._gate_values(), self._value('robot_description_file'),
                                                         self.joints))
        for p in params:
            if p.name == 'log_throttle':
                self._throttler.period = float(p.value)
            if p.name == 'loop_delay':
                self.loop_delay = check_loop_delay(p.value)
        # (a new wrench_wait applies from the next joint state on: _arm_wait reads it)

    def _reset_supervisor(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        """Leave the safe mode (the only way out of it): the law commands again from the next step."""
        was = self._sup.reason
        self._sup = initial_supervisor_state()
        resp.success = True
        resp.message = f'supervisor reset (was: {was})' if was else 'supervisor reset (was not tripped)'
        self.get_logger().info(resp.message)
        return resp

    def _reset_adaptation(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        law = self._lawobj
        self._state = (self._ctrl.initial_state(self._gains) if law is None else
                       law.reset_adaptation(self._state) if hasattr(law, 'reset_adaptation') else law.initial_state())
        resp.success, resp.message = True, f'beta_hat = beta_hat_0 = {self._state.beta_hat.tolist()}'
        self.get_logger().info(resp.message)
        return resp

    # --- input -----------------------------------------------------------------------
    def _log(self, level: str, key: str, text: str) -> None:
        """A warning or error at most once per ``log_throttle`` seconds per key (our own
        throttle: rclpy's per-call-site filter cannot change its period and inspects the
        caller's frame on every call, suppressed or not)."""
        log_throttled(self.get_logger(), self._throttler, level, key, text, time.monotonic())

    def _parse_joint_state(self, msg: Any, info: dict[str, int] | None = None) -> _Pending | None:
        names, position, velocity = msg.name, msg.position, msg.velocity
        if len(position) != len(names) or len(velocity) != len(names):
            self._log('error', 'js_lengths', f'joint state rejected: {len(names)} names, '
                      f'{len(position)} positions, {len(velocity)} velocities')
            return None
        if names != self._js_names:       # checked once per list of names (a driver sends the same each time)
            names = list(names)
            bad = [j for j in self.joints if names.count(j) != 1]
            if bad:
                self._log('error', 'js_names', f'joint state rejected: joints {bad} missing or repeated in {names}')
                return None
            idx = [names.index(j) for j in self.joints]
            self._js_names, self._js_idx = names, (None if idx == list(range(len(names))) else idx)
        idx = self._js_idx
        if idx is None:                   # exactly our joints, in our order
            q, qd = np.array(position, dtype=float), np.array(velocity, dtype=float)
        else:
            q = np.array([position[i] for i in idx], dtype=float)
            qd = np.array([velocity[i] for i in idx], dtype=float)
        if not (all(map(math.isfinite, q.tolist())) and all(map(math.isfinite, qd.tolist()))):
            self._log('error', 'js_nonfinite', f'joint state rejected: non-finite q {q.tolist()} / qd {qd.tolist()}')
            return None
        stamp = msg.header.stamp
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
        return _pending(sec, nanosec, q, qd, stamp, info)

    def _on_joint_state_bytes(self, data: bytes, info: dict[str, int]) -> None:
        """A serialized joint state (the subscription is raw): by the layout of the last ones
        where it has it (cdr_read.JointStateLayout, learned from a state of exactly our
        joints in our order, whose lengths the parse checked), else read as a view and
        parsed (_on_joint_state), which also answers what the layout reads but is not finite."""
        layout = self._js_layout
        got = layout.read(data) if layout is not None else None
        if got is not None:
            sec, nanosec, position, velocity = got
            if all(map(math.isfinite, position)) and all(map(math.isfinite, velocity)):
                self._js_misses = 0
                self._arrived()
                self._accept_state(_pending(sec, nanosec, np.array(position), np.array(velocity),
                                            Stamp(sec, nanosec), info))
                return
        msg = read_message(data, JointState)
        self._on_joint_state(msg, info)
        if got is None and self._js_misses < LAYOUT_RELEARN:     # (a writer whose layout keeps changing: parse)
            self._js_misses += 1
            if (isinstance(msg, JointStateView) and self._js_idx is None and msg.name == self._js_names
                    and len(msg.position) == len(msg.velocity) == len(msg.name)):
                try:
                    self._js_layout = JointStateLayout(data)
                except ValueError:
                    self._js_layout = None

    def _on_wrench_bytes(self, data: bytes) -> None:
        """A serialized wrench (the subscription is raw): by the layout of the last ones where
        it has it (cdr_read.WrenchLayout), else read as a view (_on_wrench)."""
        layout = self._w_layout
        got = layout.read(data) if layout is not None else None
        if got is not None:
            sec, nanosec, v = got
            self._w_misses = 0
            self._accept_wrench(sec, nanosec, layout.frame_id, [v[0], v[1], v[2]], [v[3], v[4], v[5]])
            return
        msg = read_message(data, WrenchStamped)
        self._on_wrench(msg)
        if self._w_misses < LAYOUT_RELEARN and isinstance(msg, WrenchStampedView):
            self._w_misses += 1
            try:
                self._w_layout = WrenchLayout(data)
            except ValueError:
                self._w_layout = None

    def _on_joint_state(self, msg: Any, info: dict[str, int]) -> None:
        """A joint state (a JointState or a vsa_shared.cdr_read view of one)."""
        self._arrived()
        new = self._parse_joint_state(msg, info)
        if new is None:
            self._input_gate.reject('joint_state', 'shape: names, positions and velocities do not match')
            self._count_rejections()
            return
        self._accept_state(new)

    def _accept_state(self, new: _Pending) -> None:
        """A parsed joint state: the gate, then answered now or when its wrench comes."""
        reason = self._input_gate.joint_state(new.t, new.q, new.qd, self._clock_now())
        if reason is not None:          # implausible: answered like a missing sample (no command)
            self._count_rejections()
            self._log('error', 'js_implausible', f'joint state at t = {new.t:.4f} s rejected: {reason}')
            return
        ns = new.key[0] * 1_000_000_000 + new.key[1]
        if self.mode == 'realtime' and self._last_state_ns is not None and ns > self._last_state_ns:
            self.counters['dropped_states'] += max(0, round((ns - self._last_state_ns) / self._T_ns) - 1)
        self._last_state_ns = ns
        if self._pending is not None:  # its wrench did not come within a whole period
            self._take_queued_wrenches()
            if self._pending is not None:
                self._answer_stale()
        if new.t < self._last_state_t - 1e-12:
            self.get_logger().info(f'time went back from {self._last_state_t:.4f} s to {new.t:.4f} s (plant reset?): '
                                   'the wrenches stamped after it dropped')
            for key in [k for k, (t_w, _) in self._wrenches.items() if t_w > new.t + 1e-12]:
                del self._wrenches[key]
            self._last_wrench = None
            self._history.clear()
            self._prev, self._w_hat = None, None
        self._last_state_t = new.t
        self._pending = new
        match = self._wrenches.get(new.key) or self._nearest_wrench(new.t)
        if match is not None:
            self._answer(match[1], stale=False, t_wrench=match[0])
            return
        self._take_queued_wrenches()        # (one that came while this state was read)
        if self._pending is not None:
            self._arm_wait()

    def _take_queued_wrenches(self) -> None:
        """Take the wrenches already in the middleware's queue now, without waiting, while a
        joint state waits for its own (``_on_wrench`` answers it when it is among them). A
        loop serves a wake's timers before its messages, so a wake that came late (the
        process descheduled on a loaded machine) finds the expired ``wrench_wait`` and the
        wrench it waited for together, and without this the deadline would call that wrench
        missing: the state would be answered with an older wrench, adaptation frozen, and a
        run of such wakes trips the supervisor's stale-wrench limit."""
        while self._pending is not None and take_one(self._wrench_sub):
            pass

    def passive_subscriptions(self) -> list[Any]:
        """The sensor subscriptions that need not wake the loop now (LeanLoop's ``passive``):
        /clock always; in lockstep also the wrench unless a joint state waits for it. The
        plant sends a state's clock and wrench before its joint state, so the joint state's
        wake takes them first (one wake per step instead of three), and a wrench that comes
        after its joint state wakes the loop as before. In realtime the wrench keeps its own
        wake: handled while the joint state is still on its way, it stays off the answer's
        path (measured: about 0.2 ms more from receipt to commands out when passive)."""
        if not hasattr(self, '_passive_both'):
            return []
        if self.mode == 'realtime' or self._pending is not None:
            return self._passive_clock
        return self._passive_both

    def _clock_now(self) -> float | None:
        """The node's clock [s] for the stamp window (sim time from /clock; None before it runs).
        With sim time from the /clock subscription _listen watches, the reading is kept until
        that subscription takes the next message (nothing else moves sim time)."""
        ns = self._clock_ns
        source = getattr(self, '_time_source', None)
        watched = (source is not None and source.ros_time_is_active and self._watched_clock_sub is not None
                   and source._clock_sub is self._watched_clock_sub)
        if ns is None or not watched:
            ns = self.get_clock().now().nanoseconds
            self._clock_ns = ns if watched else None
        self._clock_seen = self._clock_seen or ns > 0     # (a plant reset takes sim time back to 0)
        return 1e-9 * ns if self._clock_seen else None

    def _count_rejections(self) -> None:
        counts = self._input_gate.counts()
        self.counters['rejected_joint_states'] = counts['rejected_joint_states']
        self.counters['rejected_wrenches'] = counts['rejected_wrenches']
        for stream in self._input_gate.take_failure_news():
            self.get_logger().error(f'{stream} input failed: {self._input_gate.limits.max_consecutive_rejects} '
                                    'implausible samples in a row (answered like missing ones)')

    def _arrived(self) -> None:
        self._last_arrival = time.monotonic()
        if self._silent:
            self._silent = False
            self.get_logger().info('the plant is back: joint states arrive again')

    def _watch_plant(self) -> None:
        """Watchdog: no joint state for silent_plant_timeout wall seconds once the loop ran
        says so once (log, /diagnostics) until states arrive again."""
        if self._steps and not self._silent and \
                time.monotonic() - self._last_arrival > float(self._value('silent_plant_timeout')):
            self._silent = True
            self.get_logger().warning('the plant is silent: no joint state for '
                                      f'{self._value("silent_plant_timeout")} s')
            self._publish_status()

    @property
    def _tolerance(self) -> float:
        return self._value('stamp_tolerance')

    def _nearest_wrench(self, t: float) -> tuple[float, np.ndarray] | None:
        """The buffered wrench nearest in stamp to t, if within stamp_tolerance."""
        tol = self._tolerance
        if tol <= 0.0 or not self._wrenches:
            return None
        best = min(self._wrenches.values(), key=lambda w: abs(w[0] - t))
        return best if abs(best[0] - t) <= tol else None

    def _arm_wait(self) -> None:
        self._grace = False
        self._wait_armed = True
        self._wait_timer.timer_period_ns = int(self._value('wrench_wait') * 1e9)
        self._wait_timer.reset()

    def _on_wrench(self, msg: Any) -> None:
        """A wrench (a WrenchStamped or a vsa_shared.cdr_read view of one)."""
        f, tq, stamp = msg.wrench.force, msg.wrench.torque, msg.header.stamp
        self._accept_wrench(stamp.sec, stamp.nanosec, msg.header.frame_id, [f.x, f.y, f.z], [tq.x, tq.y, tq.z])

    def _accept_wrench(self, sec: int, nanosec: int, frame_id: str, force_xyz: list[float],
                       torque_xyz: list[float]) -> None:
        """A wrench stamped (sec, nanosec) in frame_id: the gate, kept by its stamp, and the
        answer of the joint state that waits for it."""
        t_w = sec + 1e-9 * nanosec
        reason = self._input_gate.wrench(t_w, force_xyz, torque_xyz, self._clock_now(),
                                         frame_ok=frame_id == self.wrench_frame)
        if reason is not None:          # never used: the stale path takes the last trusted one
            self._count_rejections()
            self._log('error', 'wrench_rejected', f'wrench at t = {t_w:.4f} s in frame {frame_id!r} '
                      f'(need {self.wrench_frame!r}) rejected: {reason}')
            return
        sign = self._wrench_sign                  # (+-1.0: exact, as the product of the arrays was)
        force = np.array((sign * force_xyz[0], sign * force_xyz[1], sign * force_xyz[2]))
        key = (int(sec), int(nanosec))
        self._last_wrench = self._wrenches[key] = (key[0] + 1e-9 * key[1], force)
        while len(self._wrenches) > STAMP_BUFFER:
            self._wrenches.popitem(last=False)
        if self._pending is not None and (self._pending.key == key or
                                          abs(self._pending.t - self._last_wrench[0]) <= self._tolerance):
            self._answer(force, stale=False, t_wrench=self._last_wrench[0])

    def _on_wait_expired(self) -> None:
        if self._pending is not None:
            self._take_queued_wrenches()    # (queued behind this timer in the same wake)
        if self._pending is not None and not self._grace:
            # A deadline seen late (the process was descheduled) may find the wrench already
            # queued behind this timer (the loop serves a wake's timers before its messages,
            # and the plant's wrench often lands a little after its joint state): let the
            # wrench be taken first. In realtime the grace is short: the wrench is either in
            # the queue of this very wake or missing.
            self._grace = True
            self._wait_timer.timer_period_ns = GRACE_NS if self.mode == 'lockstep' else REALTIME_GRACE_NS
            self._wait_timer.reset()
            return
        self._wait_timer.cancel()
        self._wait_armed = False
        if self._pending is not None:
            self._answer_stale()

    def _answer_stale(self) -> None:
        t = self._pending.t
        last = self._last_wrench
        self.counters['stale_wrench_steps'] += 1
        if last is not None and 0.0 <= t - last[0] <= self._value('wrench_timeout'):
            self._log('warning', 'wrench_stale', f'no wrench for t = {t:.4f} s: using the one of {last[0]:.4f} s, '
                                      'adaptation frozen')
            self._answer(last[1], stale=True)
        else:
            self.counters['hold_steps'] += 1
            self._log('error', 'wrench_hold',
                      f'no wrench within wrench_timeout for t = {t:.4f} s: holding (hold_torque)')
            self._answer(None, stale=True)

    # --- the step --------------------------------------------------------------------
    def _acting(self, j: int) -> np.ndarray:
        """The command that acts over [t_j, t_j+1): the plant takes the newest command there
        at each period tick, and a command for state i computed for a delay d_i is there
        from the tick i + d_i on, so: the newest one sent with i + d_i <= j (zeros before any)."""
        for i, d, tau in reversed(self._history):
            if i + d <= j:
                return tau
        return np.zeros(self.dims.n)

    def _delay_for(self, p: _Pending) -> int:
        """The delay d [periods] this step predicts over: loop_delay (0: no prediction); in
        realtime with ``delay_measured`` the delay this answer will really have. The plant
        published the state at its tick t_k (source timestamp t_s, wall) and applies a
        command from the first tick after it arrived. The command leaves ``lead`` after now
        (the rest of this step and the publish: the 90th percentile over the last
        LEAD_WINDOW steps) and arrives ``delay_margin`` later
        (the transport, plus the plant's own lag from its tick to the publication), so
        d = floor((now + lead + margin - t_s) / T) + 1 (at least 1: the plant latches at
        ticks). A fixed loop_delay is right only while the
        loop keeps its nominal timing; the measured d keeps the prediction of (23) on the
        state the torque will act at after a late wake or a dropped state as well. State 0
        (resent until answered) is the exception: its answer starts the clock and acts at
        once, d = 0."""
        L = self.loop_delay
        if not L or self.mode != 'realtime' or not p.sent_ns or not self._value('delay_measured'):
            return L
        if p.key == (0, 0):     # the answer to state 0 starts the plant's clock: it acts at once
            return 0
        self._decided_ns = now = time.time_ns()
        ahead = now + self._lead_ns + round(float(self._value('delay_margin')) * 1e9) - p.sent_ns
        return int(min(MAX_LOOP_DELAY, max(1, ahead // self._T_ns + 1)))

    def _force_from_wrench(self, q: np.ndarray, force: np.ndarray, t: float, tool: ToolPass | None) -> np.ndarray:
        """f_n (m,) [N] of the force on the environment ``force`` (3,) [N] in the tool frame at
        q, t (VSAController.force_from_wrench); from the tool's placement of ``tool`` (the delay
        compensation's pass at this q) when given and the fast path's kernel answers."""
        f_n = self._comp.normal_force(tool, force, t) if tool is not None else None
        return self._ctrl.force_from_wrench(q, force, t) if f_n is None else f_n

    def _lean_step(self) -> LeanStep | None:
        """The lean law calls (vsa_controller.lean_step) for the paper's law and this node's
        controller and, with loop_delay, its predictor; None where they never answer."""
        if self._lawobj is not None:
            return None
        comp = self._comp if self.loop_delay else None
        lean = self._lean[1]
        if self._lean[0] is not comp or (lean is not None and not lean.current()):
            self._lean = (comp, LeanStep.build(self._ctrl, comp))
        return self._lean[1]

    def _lean_answer(self, lean: LeanStep, p: _Pending, k: int, L: int, force: np.ndarray, f_nd: np.ndarray,
                     stale: bool, t_wrench: float | None) -> Answer | None:
        """The whole law call for the pending state k in one compiled call (LeanStep.answer):
        f_n of (9) from ``force`` (3,) [N] (tool frame), the veto of (17)'s adaptation that
        _answer's public path makes (adaptation_allowed on this state's trusted wrench,
        stamped t_wrench), and the step, predicted L periods ahead when L > 0 (the
        commands acting over the horizon from _acting, the previous sample from _prev).
        None where it does not answer (no previous sample with L > 0, a kernel refusing its
        input or faulting): the public path answers then."""
        age_ok = wrench_fresh(self._input_gate.limits, p.t if t_wrench is None else t_wrench, p.t)
        threshold = self._gains.contact_threshold
        if not L:
            return lean.answer(self._gains, self._state, p.q, p.qd, force, p.t, f_nd, stale, age_ok, threshold)
        prev = self._prev if self._prev is not None and self._prev[0] == k - 1 else None
        if prev is None:
            return None
        sent = [self._acting(j) for j in range(k, k + L)]
        return lean.answer(self._gains, self._state, p.q, p.qd, force, p.t, f_nd, stale, age_ok, threshold, sent,
                           prev[2], self._acting(k - 1), prev[1], self._w_hat)

    def _law(self, p: _Pending, k: int, f_n: np.ndarray, stale: bool, tool: ToolPass | None = None,
             f_nd: np.ndarray | None = None, measured: Measured | None = None,
             L: int | None = None) -> tuple[Any, np.ndarray, np.ndarray]:
        """One step of the law for the pending state k; with loop_delay L > 0 computed for the
        measurement predicted L periods ahead (vsa_controller.delay; ``tool``: its kinematics
        pass at p.q, made already; f_nd (m,) [N]: f_nd(p.t) when known; ``measured``: f_n and
        the errors from LeanStep.measure, whose calls then answer the step where they can;
        ``L``: the delay when decided already, else _delay_for's).
        Returns the step result and e_p, e_f at the measurement."""
        meas = Measurement(p.t, p.q, p.qd, f_n)
        L = self._step_d = self._delay_for(p) if L is None else L
        law = self._lawobj
        lean = self._lean[1] if measured is not None else None
        if not L:
            res = lean.step(self._gains, self._state, p.q, p.qd, p.t, f_n, stale) if lean is not None else None
            if res is None:
                res = (self._ctrl.step(self._gains, self._state, meas, freeze_adaptation=stale) if law is None
                       else law.step(self._state, meas, freeze_adaptation=stale))
            return res, res.diagnostics.e_p, res.diagnostics.e_f
        if self._comp is None:
            self._comp = DelayCompensator(self._ctrl)
        prev = self._prev if self._prev is not None and self._prev[0] == k - 1 else None
        f_prev = prev[1] if prev is not None else None
        sent = [self._acting(j) for j in range(k, k + L)]
        if lean is not None and measured.e_p is not None:
            out = lean.predicted_step(self._gains, self._state, p.q, p.qd, p.t, f_n, stale, sent,
                                      prev[2] if prev is not None else None,
                                      self._acting(k - 1) if prev is not None else None, f_prev, self._w_hat)
            if out is not None:
                res, self._w_hat = out
                return res, measured.e_p, measured.e_f
        # the disturbance estimate from the last period, then the prediction, on one kinematics pass
        pred, self._w_hat, x = self._comp.observe_and_predict(
            self._gains, meas, prev[2] if prev is not None else None,
            self._acting(k - 1) if prev is not None else None, sent, f_prev, self._w_hat,
            self._state if law is None else None, tool)
        res = (self._ctrl.step(self._gains, self._state, pred, freeze_adaptation=stale) if law is None
               else law.step(self._state, pred, freeze_adaptation=stale))
        if x is None:
            e_p, e_f = measured_errors(self._ctrl, meas)
        elif measured is not None and measured.e_p is not None:
            e_p, e_f = measured.e_p, measured.e_f
        elif tool is not None and tool.q is p.q and f_nd is not None:
            e_p, e_f = self._comp.errors(tool, p.t, f_n, f_nd)
        else:
            e_p, e_f = errors_at(self._ctrl, x, p.t, f_n)
        return res, e_p, e_f

    def _f_nd(self, t: float) -> np.ndarray:
        """f_nd(t) (m,) [N] (CosineTrajectory.value: within an ulp of numpy's; it feeds the
        supervisor, the errors and the diagnostics, never the step, which evaluates its own)."""
        return self._ctrl.f_nd.value(t)

    def _answer(self, force: np.ndarray | None, stale: bool, t_wrench: float | None = None) -> None:
        """One control step for the pending joint state; ``force`` None = hold; ``t_wrench``
        [s] the stamp of the wrench ``force`` came from (None: the joint state's own)."""
        p, self._pending = self._pending, None
        if self._wait_armed:
            self._wait_timer.cancel()
            self._wait_armed = False
        c0 = time.perf_counter()
        beta_used = self._state.beta_hat
        k = (p.key[0] * 1_000_000_000 + p.key[1]) // self._T_ns
        e = lazy = None
        self._frozen = True
        f_nd = self._f_nd(p.t)                             # f_nd(t) (m,) [N], once per step
        if force is None or not self._active:     # (not active: the lifecycle's safe hold)
            tau, diag, f_n = self._ctrl.hold_torque(p.q, p.qd, float(self._value('hold_damping'))), None, None
        else:
            if self._wrench_frame_id != self._ctrl.model.tool_frame_id:
                force = self._ctrl.model.rotation_to_tool(p.q, self._wrench_frame_id) @ force
            L = self._step_d = self._delay_for(p)
            lean = self._lean_step()
            # the whole law call compiled where it answers (f_n, the veto, the step), bit for bit:
            got = self._lean_answer(lean, p, k, L, force, f_nd, stale, t_wrench) if lean is not None else None
            if got is not None:     # (its records are made once the commands are out)
                tau, f_n, e, self._frozen = got.tau, got.f_n, (got.e_p, got.e_f), got.frozen
                self._state, diag, lazy = ControllerState(beta_hat=got.beta_hat), None, (lean, got)
                if L:
                    self._w_hat = got.w_hat
            else:
                # f_n of (9) (and with the prediction the errors) by the lean calls where they answer
                measured = lean.measure(p.q, force, p.t, f_nd) if lean is not None else None
                tool = None
                if measured is not None:
                    f_n = measured.f_n
                else:   # with the delay compensation its kinematics pass at q goes first: f_n from its placement
                    tool = self._comp.tool_pass(p.q) if self.loop_delay and self._comp is not None else None
                    f_n = self._force_from_wrench(p.q, force, p.t, tool)
                # (17) adapts only on a trusted wrench of this state while in contact (a stale one: frozen)
                # (a wrench paired within stamp_tolerance is only as fresh as its own stamp)
                frozen = stale or not adaptation_allowed(self._input_gate.limits, None,
                                                         p.t if t_wrench is None else t_wrench, p.t, f_n,
                                                         self._gains.contact_threshold)
                self._frozen = frozen
                res, e_p, e_f = self._law(p, k, f_n, frozen, tool, f_nd, measured, L)
                tau, diag, self._state, e = res.tau, res.diagnostics, res.state, (e_p, e_f)
            self._prev = (k, f_n, p.qd)
        if lazy is None or not self._quiet(p, *lazy, f_nd, stale):
            if lazy is not None:
                diag = lazy[0].result(lazy[1]).diagnostics
            tau = self._supervise(p, tau, diag, f_n, e, stale, f_nd)
        compute = time.perf_counter() - c0
        tau_list = tau.tolist()
        d = self._step_d if diag is not None or lazy is not None else self.loop_delay
        if self._pub_cmd_scheduled is not None:     # realtime: first, the one a scheduling plant reads
            self._pub_cmd_scheduled.publish(self._msg_scheduled.fill(
                p.key, divmod(d * self._T_ns, 1_000_000_000), tau_list))
        self._pub_cmd_stamped.publish(self._msg_cmd.fill(p.key, tau_list))
        out_ns = time.time_ns() if self._decided_ns else 0     # (the lead: deciding d to the command out)
        self._pub_cmd.publish(self._msg_array.fill(tau_list))
        now_ns = time.time_ns()
        # the commands are out: the rest is bookkeeping and diagnostics
        if out_ns:
            self._leads.append(out_ns - self._decided_ns)
            self._lead_ns = sorted(self._leads)[(9 * len(self._leads)) // 10]
            self._decided_ns = 0
        self._history.append((k, d, tau))
        self._age_ns = now_ns - p.sent_ns if p.sent_ns else 0   # the state's age when the answer left
        self.step_times.append(compute)
        self.answer_times.append(1e-9 * (now_ns - p.received_ns) if p.received_ns else time.perf_counter() - c0)
        self._steps += 1
        self.counters['steps'] = self._steps
        if diag is None and lazy is not None:
            diag = lazy[0].result(lazy[1]).diagnostics
        if f_n is not None:         # (a check of the wrench's sign convention: it only logs)
            self._check_sign(f_n, f_nd)
        self._publish_diagnostics(p, tau, diag, f_n, beta_used, stale, compute, e)

    def _check_sign(self, f_n: np.ndarray, f_nd: np.ndarray) -> None:
        """Once, after SIGN_CHECK_STEPS steps that want contact (f_nd (m,) [N] < 0): a normal
        force f_n (m,) [N] that is mostly positive (pulling) means the wrench's sign convention
        is wrong, which turns the force loop into positive feedback; say so (wrench_convention)."""
        if len(self._sign_check) > SIGN_CHECK_STEPS or not any(v < 0 for v in f_nd.tolist()):
            return
        self._sign_check.append(float(np.max(f_n)))
        if len(self._sign_check) == SIGN_CHECK_STEPS + 1:
            median = float(np.median(self._sign_check))
            if median > self._gains.contact_threshold:
                self.get_logger().error(
                    f'the measured normal force is {median:+.3g} N (median of the first {SIGN_CHECK_STEPS} steps) '
                    'while the task presses: f_n must be <= 0 in contact. Is wrench_convention right '
                    f'({"force_on_environment" if self._wrench_sign > 0 else "force_on_sensor"})?')

    def _quiet(self, p: _Pending, lean: LeanStep, ans: Answer, f_nd: np.ndarray, stale: bool) -> bool:
        """The supervisor's common step on the answer of the whole law call, judged without
        the step's records (LeanStep.quiet): True, with the supervisor's next state set, when
        no condition holds (the law's tau stands); False when _supervise must judge it (the
        supervisor tripped or off, or a condition holds)."""
        limits = self._limits
        if self._sup.tripped or not limits.enabled:
            return False
        Delta = self._gains.Delta if self._gains.switching == 'sat' else None
        if not lean.quiet(ans, f_nd, stale, self.delay_estimate(), Delta, limits):
            return False
        self._sup = quiet_state(p.t)
        return True

    def _supervise(self, p: _Pending, tau: np.ndarray, diag: Any, f_n: np.ndarray | None,
                   e: tuple[np.ndarray, np.ndarray] | None, stale: bool, f_nd: np.ndarray) -> np.ndarray:
        """The supervisor's verdict on this step (vsa_controller.supervisor): the law's tau,
        or, once tripped (latched until ~/reset_supervisor), its safe hold. f_nd (m,) [N]: f_nd(t)."""
        Delta = self._gains.Delta if self._gains.switching == 'sat' else None
        delay = self.delay_estimate()      # (0 in lockstep)
        if diag is not None:
            inp = input_from_step(p.t, diag, f_n, f_nd, Delta, stale, e_p=e[0], e_f=e[1], delay=delay)
        else:   # holding: no law quantities, the wrench is stale
            n, m = self.dims.n, self.dims.m
            inp = SupervisorInput(t=p.t, e_p=np.full(n - m, np.nan), e_f=np.full(m, np.nan), f_n=np.full(m, np.nan),
                                  f_nd=f_nd, s=np.full(n, np.nan), Delta=Delta, saturated=False, contact_lost=False,
                                  wrench_stale=True, fault=False, delay=delay)
        was = self._sup.tripped
        self._sup = supervise(self._limits, self._sup, inp)
        if not self._sup.tripped:
            return tau
        if not was:
            self.trips.append(self._sup.reason)
            self.get_logger().error(f'SAFE MODE at t = {p.t:.4f} s: {self._sup.reason}; holding (gravity, damping, '
                                    f'back-off) until ~/reset_supervisor is called')
            self._publish_status()
        return safe_torque(self._ctrl, p.q, p.qd, p.t, self._limits)

    def _state_names(self) -> list[str]:
        n, m, k = self.dims.n, self.dims.m, self.dims.k
        sizes = [('q', n), ('qd', n), ('f_n', m), ('e_p', n - m), ('e_f', m), ('r', n), ('r_dot', n), ('s', n),
                 ('z', n), ('delta_r', n), ('T_r', n), ('tau_raw', n), ('tau', n), ('beta_hat', k)]
        return ([name for prefix, size in sizes for name in indexed(prefix, size)]
                + ['saturated', 'contact_lost', 'wrench_stale', 'hold', 'fault', 'compute_time',
                   'dropped_states', 'delay_estimate', 'safe_mode', 'adaptation_frozen', 'rejected_inputs'])

    def delay_estimate(self) -> float:
        """The loop delay d [periods] this node measures: lockstep 0; realtime with a
        measured delay (loop_delay > 0, delay_measured) the d the last step predicted over
        (_delay_for), otherwise the number of period boundaries the answered state had
        already passed when the answer left (the plant latches commands at its boundaries,
        so the answer acts from the next one)."""
        if self.mode == 'lockstep':
            return 0.0
        if self.loop_delay and self._value('delay_measured'):
            return float(self._step_d)
        return float(max(0, self._age_ns) // self._T_ns + 1)

    def _publish_diagnostics(self, p: _Pending, tau: np.ndarray, diag: Any, f_n: np.ndarray | None,
                             beta: np.ndarray, stale: bool, compute: float,
                             e: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        n, m = self.dims.n, self.dims.m
        nan = np.full(n, np.nan)
        d = diag
        law = ([e[0], e[1], d.r, d.r_dot, d.s, d.z, d.delta_r, d.T_r, d.tau_raw] if d is not None
               else [np.full(n - m, np.nan), np.full(m, np.nan)] + [nan] * 7)
        w = self._window
        w['steps'] += 1
        w['stale'] += int(stale)
        w['hold'] += int(d is None)
        if d is not None:
            w['saturated'] += int(d.saturated)
            w['contact_lost'] += int(d.contact_lost)
            w['fault'] += int(d.fault)
        self._last_t = p.t
        f = f_n if f_n is not None else np.full(m, np.nan)
        flags = [d.saturated, d.contact_lost] if d is not None else [False, False]
        flags += [stale, d is None, bool(d.fault) if d is not None else False]
        self._pub_err.publish(self._msg_errors.fill(p.key, np.concatenate(law[:2]).tolist()))
        if self._steps % max(1, int(self._value('state_decimation'))) == 0:
            values = np.concatenate([p.q, p.qd, f, *law, tau, beta, np.array(flags, dtype=float), [compute],
                                     [self.counters['dropped_states'], self.delay_estimate(),
                                      float(self._sup.tripped), float(self._frozen),
                                      self.counters['rejected_joint_states'] + self.counters['rejected_wrenches']]])
            self._pub_state.publish(self._msg_state.fill(p.key, values.tolist()))
        if d is not None and d.fault:
            self._log('error', 'fault', f'fault at t = {p.t:.4f} s: {d.fault_reason} (holding against gravity)')
        if d is not None and d.contact_lost:
            self._log('warning', 'contact_lost', f'contact lost at t = {p.t:.4f} s: f_n = {f.tolist()} N')
        if d is not None and d.saturated:
            self._log('warning', 'saturated',
                      f'effort saturated at t = {p.t:.4f} s: tau_raw = {d.tau_raw.tolist()} N m')

    def _publish_status(self) -> None:
        """/diagnostics (1 Hz and at a trip), stamped with the sim time of the last answered
        state: ERROR in safe mode or on faults, WARN when the last second had stale or held
        wrenches, saturation, lost contact or dropped states, OK otherwise; counters since
        the start and the last second's events."""
        win = self._window
        self._window = dict.fromkeys(win, 0)
        win['dropped'] = self.counters['dropped_states'] - getattr(self, '_dropped_at_status', 0)
        self._dropped_at_status = self.counters['dropped_states']
        status = DiagnosticStatus(name=f'{self.get_name()}: control loop', hardware_id=self.get_namespace())
        if self._sup.tripped or win['fault']:
            status.level = DiagnosticStatus.ERROR
        elif win['stale'] or win['hold'] or win['saturated'] or win['contact_lost'] or win['dropped'] or self._silent:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        status.message = (f'SAFE MODE: {self._sup.reason}' if self._sup.tripped
                          else 'the plant is silent' if self._silent
                          else f'{self.mode}, t = {self._last_t:.3f} s, loop delay {self.loop_delay}')
        values = {**self.counters, **self._input_gate.counts(), **{f'{k}_last_s': v for k, v in win.items()},
                  'plant_silent': self._silent,
                  'delay_estimate': self.delay_estimate(), 'safe_mode': self._sup.tripped}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        ns = round(self._last_t * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        self._pub_diag.publish(msg)


def step_time_summary(times: list[float], answers: list[float] | None = None) -> str:
    """Median, p99 and max of the per-step compute times [s] and of the whole answer (from
    the joint state's arrival in our middleware: wake, take, step, commands out), in words."""
    if not times:
        return 'no control step computed'
    out = []
    for label, values in (('compute time per step', times), ('answer (arrival to commands out)', answers or [])):
        if values:
            ms = 1e3 * np.asarray(values)
            out.append(f'{label}: median {np.median(ms):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms, '
                       f'max {ms.max():.3f} ms')
    return f'{len(times)} steps, ' + '; '.join(out)


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run vsa_control vsa_controller``, ``python -m vsa_controller.node``)."""
    print_help_and_exit_if_asked(sys.argv[1:] if args is None else args, NODE_NAME, __doc__,
                                 'the README\'s "Parameters" (gains), docs/topics.md and '
                                 '`ros2 param list /vsa_controller`')
    # SIGINT / SIGTERM, however many and whenever (also during the shutdown below, as under
    # `ros2 launch` or a repeated Ctrl-C), only set the flag: nothing is raised mid-call
    with StopFlag(final=True) as stop:
        return _run(args, stop)


def _run(args: list[str] | None, stop: StopFlag) -> int:
    prefer_synchronous_publishing()      # (before the context starts: vsa_shared.ros_loop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node, code = None, 0
    try:
        node = VSAControllerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        loop = LeanLoop(executor, node.hot_subscriptions, [node._wait_timer], passive=node.passive_subscriptions)
        while not stop and rclpy.ok():
            loop.spin_once(0.05)   # (the sensor subscriptions exist once the node listens)
    except ExternalShutdownException:
        pass
    except (ValueError, FileNotFoundError, ParameterException) as err:   # a bad parameter: one line
        print(f'[{NODE_NAME}] cannot start: {err}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            summary = step_time_summary(node.step_times, node.answer_times) + '; ' + ', '.join(
                f'{k} {v}' for k, v in node.counters.items())
            if node.trips:
                summary += f'; supervisor trips {len(node.trips)}, the first: {node.trips[0]}'
            if node._sup.tripped:
                summary += '; ended in SAFE MODE'
                code = EXIT_SAFE_MODE
            if rclpy.ok() and hasattr(node, '_pub_cmd'):   # what we published reaches every reader
                end = time.monotonic() + 2.0                   # (a lagging recorder) before we go
                for pub in (node._pub_cmd_stamped, node._pub_cmd, node._pub_state, node._pub_err,
                            node._pub_cmd_scheduled):
                    if pub is not None:                            # (no scheduled commands in lockstep)
                        pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))
            node.destroy_node()
            rclpy.logging.get_logger(NODE_NAME).info(summary)
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
