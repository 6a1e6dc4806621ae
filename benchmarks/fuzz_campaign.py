"""Fuzz campaign against both nodes over DDS: bad input, absurd input, live parameter calls.

Controller phase: the controller runs alone (started by vsa_tools.launch, ``plant=False``)
and this script plays the plant, publishing ``/clock``, ``/ft_sensor/wrench`` and
``/joint_states`` at ``--rate`` Hz, each pair valid or broken in one of many categories
(non-finite, absurd but finite, wrong shape or names, wrong frame, negative / future /
repeated / older stamps, zero wrench), while a second thread makes parameter calls through
the node's ``~/set_parameters`` service (what ``ros2 param set`` does): valid and invalid
gains, node and gate parameters, read-only and undeclared ones, names that are not names.
Plant phase: the plant runs alone in realtime and gets effort commands at ``--rate`` Hz, as
arrays and as stamped commands (valid, absurd 1e300, wrong length or names, non-finite,
stamps of no published state, old stamps) plus parameter calls; then again with
``command_input: scheduled`` and JointTrajectory commands (the same, plus no or two points,
a negative time_from_start or one beyond any max_command_delay). The controller runs in the
mode of its params file (default paper_case1: lockstep, reliable deep queues, every sample
read, so its counters can be exact; in realtime it reads only the newest sample).

Printed counts (the goal is the second column of each: 0, or equal):
crashes; commands non-finite or above the effort limits; commands computed from an
implausible sample (a command, stamped state or ~/state answering a rejected joint state,
or a step that used a rejected wrench as fresh); adaptation on a zero wrench; invalid
parameters accepted; valid ones refused; the nodes' rejected counters against the bad
inputs sent; plant joint states that still moved after the first one beyond the URDF limits
(the plant must stop integrating there).

    .venv/bin/python benchmarks/fuzz_campaign.py --rate 400 --messages 10000 --params 1000
    .venv/bin/python benchmarks/fuzz_campaign.py --rate 1000 --messages 10000 --params 1000
    .venv/bin/python benchmarks/fuzz_campaign.py --messages 300 --params 50      # smoke test

Exact bookkeeping of the controller phase. Every input's verdict follows from its category
alone (the count of bad inputs is the campaign's own, never read back): the valid values the
campaign writes to the parameters that decide its inputs' verdicts stay inside
``safe_bands`` (the invalid ones are still sent and must be refused), and flow control keeps at
most ``--window`` pairs in flight (a pair waits until the node has answered a state at most
that many periods older), so the reliable queues never overflow and the node's clock is
never further ahead of the state it judges than the stamp window allows; a run of bad joint
states is broken by a plausible pair after window/2 - 1 of them (counted). A wait that
gives up (2 s) is counted as a flow-control timeout: the exactness then no longer holds.
Adaptation on a zero wrench: a zero-wrench step whose beta_hat (on ~/state, the value the
step used) differs from the very next answered step's, unless a write that moves beta_hat by
itself overlapped the two (the node applies such writes at once, a frozen step keeps beta_hat).

The nodes' rejected counters are read from their ``/diagnostics`` status values (the keys of
``--controller-reject-keys`` summed, default rejected_joint_states + rejected_wrenches, as
vsa_controller.input_gate counts them; ``--plant-reject-keys``, default rejected_commands);
the expected verdict of each parameter call comes from the project's own
validators (make_gains, the node tables), mirrored as values are accepted.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsa_controller.gains import GAIN_NAMES, GAIN_TABLE, Dims, make_gains  # noqa: E402
from vsa_controller.node_params import CONTROLLER_SPECS  # noqa: E402
from vsa_plant_sim.command_gate import urdf_limits  # noqa: E402
from vsa_plant_sim.params import check_node_value  # noqa: E402
from vsa_shared.param_check import check_parameter_name, check_value  # noqa: E402
from vsa_shared.paths import resolve  # noqa: E402

JOINTS = ['joint1', 'joint2']
URDF = resolve('urdf/two_link_arm.urdf')
LIMITS = urdf_limits(URDF, JOINTS)
Q0 = np.array([1.0, -2.0])
TOOL = 'tool'

JS_BAD = ('q_nan', 'q_inf', 'qd_nan', 'qd_neg_inf', 'q_1e20', 'qd_1e20', 'q_beyond_limit', 'qd_beyond_limit',
          'short_position', 'no_velocity', 'missing_joint', 'repeated_joint', 'empty', 'stamp_negative',
          'stamp_far_future', 'stamp_repeated', 'stamp_older')
WR_BAD = ('force_nan', 'force_inf', 'torque_nan', 'force_1e20', 'force_1e300', 'torque_1e20', 'wrong_frame')
VALID = ('valid', 'valid_extra_joint', 'valid_zero_wrench')
CMD_BAD = ('len0', 'len1', 'len3', 'len100', 'nan', 'inf', 'neg_inf', 'nan_and_finite',
           'stamped_wrong_names', 'stamped_missing_joint', 'stamped_len_mismatch', 'stamped_nan', 'stamped_future')
CMD_OK = ('valid', 'absurd_1e300', 'just_over_limit', 'stamped_valid', 'stamped_absurd_1e300')
CMD_LATE = ('stamped_old', 'stamped_negative')
"""Stamped commands answering a state older than the newest: counted as late, not rejected."""
SCHED_BAD = ('sched_two_points', 'sched_no_points', 'sched_wrong_names', 'sched_missing_joint',
             'sched_len_mismatch', 'sched_nan', 'sched_inf', 'sched_future', 'sched_beyond_max_delay',
             'sched_negative_delay')
SCHED_OK = ('sched_valid', 'sched_absurd_1e300', 'sched_just_over_limit')
SCHED_LATE = ('sched_old',)
"""The scheduled plant's categories (trajectory_msgs/JointTrajectory commands): a valid one
is scheduled for time_from_start 0 (due at once, within any max_command_delay the
parameter calls may set); 'beyond' asks for 1001 periods, more than any valid
max_command_delay (<= 1000)."""


LIVE_PLANT = ('lockstep_timeout', 'command_timeout', 'max_command_delay')
"""The plant's parameters that may change while it runs."""
BETA_PARAMS = ('adaptation', 'beta_hat_0', 'beta_min', 'beta_max', 'projection')
"""Gains whose write moves beta_hat by itself when the node applies it (not an adaptation)."""
WINDOW = 32
"""Flow control [periods]: a pair stamped t is sent only when the controller has answered a
joint state stamped t - WINDOW periods or later, so at most WINDOW pairs are in flight: the
reliable queues (depth 100) never overflow and the node's clock is never more than WINDOW
periods ahead of the state it judges (the stamp gate's gate.stamp_past is kept above that)."""


def safe_bands(rate: float) -> dict[str, tuple[Any, Any]]:
    """[low, high] of the *valid* values the campaign writes to the controller's parameters
    that decide its own inputs' verdicts, so that a live change never turns one of its
    plausible inputs implausible or a bad one plausible (the count of bad inputs stays exact
    and derived from the categories alone). Invalid values of these parameters are still
    sent (and must be refused); inside the bands every write is a real live change.

    - gate.position_margin < 0.5 rad: 'q_beyond_limit' is 0.5 rad past the URDF limit;
    - gate.velocity_factor < 3: 'qd_beyond_limit' is 3x the URDF velocity limit;
    - gate.force_range >= 50 N: a valid force is about 10 N (at most 1e6 N, below 1e20);
    - gate.stamp_check_clock true: without the clock a far-future stamp is plausible;
    - gate.stamp_past >= 0.25 s (> WINDOW periods at 400 Hz and 1 kHz: a state in flight is
      never that far behind the clock); gate.stamp_future >= 20 ms (a state judged before its
      own /clock message, or after a missed one, a few periods ahead);
    - stamp_tolerance < 0.4 period: a state pairs only with the wrench of its own stamp (a
      larger one pairs it with a neighbour's, which this per-stamp bookkeeping cannot follow);
    - wrench_wait <= 1 s: the last state's stale answer comes before the counts are read.
    """
    return {'gate.position_margin': (0.0, 0.4), 'gate.velocity_factor': (1.0, 2.5),
            'gate.force_range': (50.0, 1.0e6), 'gate.stamp_check_clock': (True, True),
            'gate.stamp_past': (0.25, 100.0), 'gate.stamp_future': (0.02, 100.0),
            'stamp_tolerance': (0.0, 0.4 / rate), 'wrench_wait': (0.0, 1.0)}


def stamp_of(t: float) -> tuple[int, int]:
    ns = stamp_ns(t)
    return ns // 1_000_000_000, ns % 1_000_000_000


def stamp_ns(t: float) -> int:
    return round(t * 1e9)


@dataclass
class Tally:
    """What was sent and what came back."""

    sent: Counter = field(default_factory=Counter)
    valid_keys: set = field(default_factory=set)            # stamps of plausible joint states sent
    bad_wrench_stamps: set = field(default_factory=set)     # steps whose wrench must not be used fresh
    zero_wrench_stamps: set = field(default_factory=set)
    stamped_keys: Counter = field(default_factory=Counter)  # stamps answered on commands_stamped
    state_keys: Counter = field(default_factory=Counter)    # stamps answered on ~/state
    state: dict = field(default_factory=dict)               # stamp -> (names, values) of ~/state
    commands: int = 0
    bad_commands: int = 0
    diag: dict = field(default_factory=dict)                # node -> {key: value}
    params: Counter = field(default_factory=Counter)
    beta_changes: list = field(default_factory=list)        # wall [sent, answered] of accepted calls that move beta_hat
    state_wall: dict = field(default_factory=dict)          # stamp -> wall time the ~/state message came
    send_wall: dict = field(default_factory=dict)           # stamp -> wall time its joint state was sent
    latest_answered_ns: int = 0                             # newest stamp answered (flow control)
    flow_waits: int = 0                                     # sends held back until the node caught up
    flow_timeouts: int = 0                                  # ... that gave up (the exactness no longer holds)
    forced_valid: int = 0                                   # plausible pairs chosen to keep answers coming
    param_examples: dict = field(default_factory=dict)
    max_speed: float = 0.0
    first_over: tuple | None = None                         # the first joint state beyond the URDF limits
    integrated_past_limit: int = 0                          # later states that still moved
    lock: threading.Lock = field(default_factory=threading.Lock)


def _check_tau(tally: Tally, tau: Any) -> None:
    a = np.asarray(tau, dtype=float)
    ok = a.shape == (len(JOINTS),) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= LIMITS.effort)
    with tally.lock:
        tally.commands += 1
        tally.bad_commands += 0 if ok else 1


# --- parameter calls -----------------------------------------------------------------------
class ParamFuzzer:
    """Random parameter writes with the verdict the node must give, for one node."""

    def __init__(self, rng: np.random.Generator, node: str, current: dict[str, Any],
                 bands: dict[str, tuple[Any, Any]] | None = None) -> None:
        self.rng, self.node, self.current = rng, node, dict(current)
        self.dims = Dims(2, 1, 1)
        self.bands = bands or {}

    def _bad_names(self) -> list[str]:
        return ['', '.', 'a..b', '1abc', 'a b', 'a-b', 'K_s.', '.K_s', 'no_such_parameter', 'gate.nope']

    def draw(self) -> tuple[str, Any, bool]:
        """(name, value, expected_success)."""
        r = self.rng
        roll = r.random()
        if roll < 0.06:
            name = str(r.choice(self._bad_names()))
            return name, float(r.uniform(0, 2)), False
        name = str(r.choice(sorted(self.current)))
        value = self._value(name, valid=r.random() < 0.5)
        return name, value, self.expect(name, value)

    def _value(self, name: str, valid: bool) -> Any:
        r, cur = self.rng, self.current[name]
        pool_bad = [math.nan, math.inf, -math.inf, -1.0, 1e300, 9.3e9, True, 'text', [1.0, 2.0, 3.0, 4.0, 5.0]]
        if not valid:
            return pool_bad[r.integers(len(pool_bad))]
        if name in self.bands:
            return self._in_band(name, cur)
        if isinstance(cur, bool):
            return bool(r.integers(2))
        if isinstance(cur, str):
            spec = next((g for g in GAIN_TABLE if g.name == name), None)
            return str(r.choice(spec.choices)) if spec is not None and spec.choices else cur
        if isinstance(cur, list):
            return [float(v) * float(r.uniform(0.5, 2.0)) for v in cur]
        if isinstance(cur, int):
            return int(max(1, cur * r.uniform(0.5, 2.0)))
        x = float(cur) * float(r.uniform(0.5, 2.0)) + (float(r.uniform(0, 1)) if cur == 0 else 0.0)
        return int(round(x)) if r.random() < 0.2 and x >= 1 else x   # an int for a double, sometimes

    def _in_band(self, name: str, cur: Any) -> Any:
        """A valid value for a parameter of safe_bands: the usual draw, kept inside the band."""
        lo, hi = self.bands[name]
        if isinstance(cur, bool):
            return bool(lo) if lo == hi else bool(self.rng.integers(2))
        x = float(cur) * float(self.rng.uniform(0.5, 2.0)) + float(self.rng.uniform(0, hi - lo)) * (cur == 0)
        return float(min(max(x, lo), hi))

    def expect(self, name: str, value: Any) -> bool:
        try:
            check_parameter_name(name)
        except ValueError:
            return False
        if name not in self.current:
            return False
        if isinstance(value, bool) != isinstance(self.current[name], bool):
            return False
        if isinstance(value, str) != isinstance(self.current[name], str):
            return False
        if isinstance(value, list) != isinstance(self.current[name], list):
            return False
        try:
            if self.node == 'vsa_controller':
                if name in CONTROLLER_SPECS:
                    check_value(CONTROLLER_SPECS[name], value)
                else:
                    gains = {k: v for k, v in self.current.items() if k in GAIN_NAMES}
                    make_gains({**gains, name: value}, self.dims)
            else:
                check_node_value(name, value)
        except ValueError:
            return False
        return True

    def accepted(self, name: str, value: Any) -> None:
        if name in self.current:
            self.current[name] = value


def _to_parameter(name: str, value: Any):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    else:
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(x) for x in value]
    return Parameter(name=name, value=v)


def _wait(future, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        time.sleep(0.001)
    return future.done()


def fuzz_parameters(node, target: str, fuzzer: ParamFuzzer, calls: int, tally: Tally, stop: threading.Event,
                    period: float) -> None:
    """``calls`` SetParameters requests to ``target`` (one parameter each), counted in tally.params.
    Only parameters the node declares are drawn (the others of our tables are listed as
    'not declared'), plus names that are not parameters."""
    from rcl_interfaces.srv import ListParameters, SetParameters
    client = node.create_client(SetParameters, f'/{target}/set_parameters')
    lister = node.create_client(ListParameters, f'/{target}/list_parameters')
    if not (client.wait_for_service(timeout_sec=10.0) and lister.wait_for_service(timeout_sec=10.0)):
        tally.params[f'{target}: service missing'] += 1
        return
    listed = lister.call_async(ListParameters.Request())
    if not _wait(listed, 10.0):
        tally.params[f'{target}: list_parameters unanswered'] += 1
    else:
        declared = set(listed.result().result.names)
        missing = sorted(set(fuzzer.current) - declared)
        if missing:
            tally.param_examples[f'{target}: in our tables, not declared'] = [(m, None, '') for m in missing]
        fuzzer.current = {k: v for k, v in fuzzer.current.items() if k in declared}
    for _ in range(calls):
        if stop.is_set():
            break
        name, value, expected = fuzzer.draw()
        try:
            req = SetParameters.Request(parameters=[_to_parameter(name, value)])
        except (AssertionError, TypeError, ValueError):   # the message itself refuses (e.g. huge int)
            continue
        sent_at = time.monotonic()
        try:
            future = client.call_async(req)
        except Exception:   # noqa: BLE001 - the request cannot be serialized (e.g. an infinite double)
            tally.params[f'{target}: not sendable'] += 1
            continue
        if not _wait(future):
            tally.params[f'{target}: no answer'] += 1
            continue
        ok = bool(future.result().results[0].successful)
        key = ('valid accepted' if ok else 'valid refused') if expected else \
              ('invalid accepted' if ok else 'invalid refused')
        tally.params[f'{target}: {key}'] += 1
        if key in ('valid refused', 'invalid accepted'):
            tally.param_examples.setdefault(f'{target}: {key}', []).append(
                (name, value, future.result().results[0].reason))
        if ok:
            fuzzer.accepted(name, value)
            if name in BETA_PARAMS and target == 'vsa_controller':
                with tally.lock:
                    tally.beta_changes.append((sent_at, time.monotonic()))
        time.sleep(period)


# --- controller phase ----------------------------------------------------------------------
def _controller_params(params_file: Path) -> dict[str, Any]:
    import yaml
    data = yaml.safe_load(params_file.read_text())['vsa_controller']['ros__parameters']
    flat: dict[str, Any] = {}

    def walk(prefix: str, d: dict) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f'{prefix}{k}.', v)
            else:
                flat[prefix + k] = v
    walk('', data)
    current = {g.name: flat.get(g.name, g.default) for g in GAIN_TABLE}
    current.update({n: flat.get(n, s.default) for n, s in CONTROLLER_SPECS.items()})
    return current


def _joint_state(t: float, kind: str, rng: np.random.Generator, last_t: float):
    from sensor_msgs.msg import JointState
    q = Q0 + 0.05 * rng.standard_normal(2)
    qd = 0.2 * rng.standard_normal(2)
    names = list(JOINTS)
    t_msg = t
    if kind == 'q_nan':
        q[0] = math.nan
    elif kind == 'q_inf':
        q[1] = math.inf
    elif kind == 'qd_nan':
        qd[0] = math.nan
    elif kind == 'qd_neg_inf':
        qd[1] = -math.inf
    elif kind == 'q_1e20':
        q[int(rng.integers(2))] = 1e20
    elif kind == 'qd_1e20':
        qd[int(rng.integers(2))] = -1e20
    elif kind == 'q_beyond_limit':
        q[1] = LIMITS.q_max[1] + 0.5
    elif kind == 'qd_beyond_limit':
        qd[0] = 3.0 * LIMITS.qd_max[0]
    elif kind == 'stamp_negative':
        t_msg = -5.0
    elif kind == 'stamp_far_future':
        t_msg = t + 1e6
    elif kind == 'stamp_repeated':
        t_msg = last_t
    elif kind == 'stamp_older':
        t_msg = max(0.0, last_t - 1.0)
    msg = JointState()
    sec, ns = stamp_of(t_msg) if t_msg >= 0 else (-5, 0)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, ns
    position, velocity = [float(v) for v in q], [float(v) for v in qd]
    if kind == 'valid_extra_joint':
        names, position, velocity = names + ['gripper'], position + [0.3], velocity + [0.0]
    elif kind == 'short_position':
        position = position[:1]
    elif kind == 'no_velocity':
        velocity = []
    elif kind == 'missing_joint':
        names, position, velocity = names[:1], position[:1], velocity[:1]
    elif kind == 'repeated_joint':
        names = [names[0], names[0]]
    elif kind == 'empty':
        names, position, velocity = [], [], []
    msg.name, msg.position, msg.velocity = names, position, velocity
    return msg, (sec, ns)


def _wrench(key: tuple[int, int], kind: str, rng: np.random.Generator):
    from geometry_msgs.msg import WrenchStamped
    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec = key
    w.header.frame_id = TOOL
    f = np.array([0.0, 10.0, 0.0]) + rng.standard_normal(3)
    m = np.zeros(3)
    if kind == 'valid_zero_wrench':
        f = np.zeros(3)
    elif kind == 'force_nan':
        f[0] = math.nan
    elif kind == 'force_inf':
        f[1] = math.inf
    elif kind == 'torque_nan':
        m[2] = math.nan
    elif kind == 'force_1e20':
        f[1] = 1e20
    elif kind == 'force_1e300':
        f[0] = -1e300
    elif kind == 'torque_1e20':
        m[0] = 1e20
    elif kind == 'wrong_frame':
        w.header.frame_id = 'world'
    (w.wrench.force.x, w.wrench.force.y, w.wrench.force.z) = (float(v) for v in f)
    (w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z) = (float(v) for v in m)
    return w


class Spinner:
    """A node spun in a background thread: the campaign's hot subscriptions (the answers it
    counts, ``subscribe_hot``) by a LeanLoop that takes their messages directly, the rest
    (diagnostics, the parameter clients' responses) by a non-blocking turn of a
    SingleThreadedExecutor every ``service_period``. The campaign is a single Python process
    that publishes, receives and checks every message and makes the parameter calls
    meanwhile; spun by rclpy's MultiThreadedExecutor it took a whole core at 1 kHz and held
    the controller phase to about 400 Hz (the controller idled at 15-60 % of a core)."""

    def __init__(self, name: str, service_period: float = 0.002) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from vsa_shared.ros_loop import LeanLoop
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.hot: list[Any] = []
        self._stop = threading.Event()
        self.loop = LeanLoop(self.executor, self.hot, service_period=service_period, quiet_gc=False)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.loop.spin_once(0.01)
            except Exception:   # noqa: BLE001 - shutting down (the context went away under the wait)
                if not self._stop.is_set():
                    raise
                return

    def subscribe_hot(self, msg_type: Any, topic: str, callback: Any, qos: Any) -> Any:
        """A subscription served by the loop itself (every message, at once)."""
        sub = self.node.create_subscription(msg_type, topic, callback, qos)
        self.hot.append(sub)
        return sub

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()


def _diag_callback(tally: Tally):
    def on(msg) -> None:
        for st in msg.status:
            node = st.name.split(':')[0].strip()
            with tally.lock:
                tally.diag[node] = {kv.key: kv.value for kv in st.values}
    return on


def _publish_paced(rate: float, count: int, send, stop: threading.Event, stall: tuple[int, float] | None = None,
                   ready=None, tally: Tally | None = None, timeout: float = 2.0) -> float:
    """Call send(i) ``count`` times at ``rate`` Hz (deadline-paced); returns the achieved rate.
    ``stall`` = (pid, seconds): SIGSTOP that process halfway through for that long, then SIGCONT
    (a node descheduled or stopped in a debugger: its queues must hold what comes meanwhile).
    ``ready``: flow control, a callable that says whether the next send may go (held back
    up to ``timeout`` s, counted in tally.flow_waits / flow_timeouts; the schedule restarts
    after a wait rather than catching up in a burst)."""
    period, t0 = 1.0 / rate, time.perf_counter()
    start = t0
    stopped_at = None
    base = 0
    for i in range(count):
        if stop.is_set():
            break
        if stall and stall[1] > 0 and i == count // 2:
            os.kill(stall[0], signal.SIGSTOP)
            stopped_at = time.perf_counter()
        if ready is not None and not ready():
            tally.flow_waits += 1
            end = time.perf_counter() + timeout
            while not ready() and not stop.is_set():
                if stopped_at is not None and time.perf_counter() - stopped_at >= stall[1]:
                    os.kill(stall[0], signal.SIGCONT)
                    stopped_at = None
                if time.perf_counter() > end:
                    tally.flow_timeouts += 1
                    break
                time.sleep(0.0002)
            t0, base = time.perf_counter() - period, i    # (no catch-up burst after a wait)
        if stopped_at is not None and time.perf_counter() - stopped_at >= stall[1]:
            os.kill(stall[0], signal.SIGCONT)
            stopped_at = None
        send(i)
        next_t = t0 + (i + 1 - base) * period
        while True:
            left = next_t - time.perf_counter()
            if left <= 0:
                break
            time.sleep(min(left, 0.0005) if left > 0.0002 else 0)
    if stopped_at is not None:
        os.kill(stall[0], signal.SIGCONT)
    return count / max(time.perf_counter() - start, 1e-9)


def _settle_diag(tally: Tally, node: str, keys: str, seconds: float) -> None:
    """Wait until the node's counters ``keys`` (comma-separated) stop changing over two 1 Hz
    diagnostics, at most ``seconds`` (a backlog still in the node's queue is counted first)."""
    end, last, same = time.monotonic() + seconds, None, 0
    while time.monotonic() < end and same < 2:
        time.sleep(1.05)
        with tally.lock:
            values = tally.diag.get(node, {})
            now = {k: values.get(k) for k in keys.split(',')}
        same = same + 1 if now == last and values else 0
        last = now


def rejected_count(values: dict[str, str], keys: str) -> int | None:
    """The sum of the comma-separated ``keys`` among diagnostics ``values`` (None: none there)."""
    found = [int(float(values[k])) for k in keys.split(',') if k in values]
    return sum(found) if found else None


def _warm_up(tally: Tally, state: dict, pub_clock, pub_w, pub_js, rng: np.random.Generator, rate: float,
             timeout: float = 60.0) -> int:
    """Valid pairs at 20 Hz until the controller has answered one and then 5 more (its first
    step may compile for seconds, and a queue that overflows meanwhile would lose the
    campaign's samples); they are left out of every count. Returns the pairs sent."""
    from rosgraph_msgs.msg import Clock
    end, sent, first = time.monotonic() + timeout, 0, None
    while time.monotonic() < end:
        state['t'] += 1.0 / rate
        js, key = _joint_state(state['t'], 'valid', rng, state['last'])
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = key
        pub_clock.publish(clock)
        pub_w.publish(_wrench(key, 'valid', rng))
        pub_js.publish(js)
        state['last'], sent = state['t'], sent + 1
        time.sleep(0.05)
        with tally.lock:
            answered = len(tally.state_keys) + len(tally.stamped_keys)
        if answered and first is None:
            first = sent
        if first is not None and sent >= first + 5:
            break
    time.sleep(0.3)
    with tally.lock:   # forget the warm-up
        tally.state_keys.clear()
        tally.stamped_keys.clear()
        tally.state.clear()
        tally.state_wall.clear()
        tally.commands = tally.bad_commands = 0
        tally.diag.clear()
    return sent


def controller_phase(args, rng: np.random.Generator, logs: Path) -> dict[str, Any]:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from vsa_tools.launch import READY as READY_LINES
    from vsa_tools.launch import Launch
    READY = READY_LINES['vsa_controller']
    tally = Tally()
    launch = Launch(args.controller_params, plant=False, output_dir=logs / 'controller')  # its file's mode
    launch.start()
    sp = Spinner('fuzz_controller')
    stop = threading.Event()
    pthread = threading.Thread()
    try:
        n = sp.node
        qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
        pub_clock = n.create_publisher(Clock, '/clock', qos)
        pub_w = n.create_publisher(WrenchStamped, '/ft_sensor/wrench', qos)
        pub_js = n.create_publisher(JointState, '/joint_states', qos)

        def answered(key: tuple[int, int]) -> None:   # (under tally.lock)
            tally.latest_answered_ns = max(tally.latest_answered_ns, key[0] * 1_000_000_000 + key[1])

        def on_stamped(msg) -> None:
            key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            _check_tau(tally, msg.effort)
            with tally.lock:
                tally.stamped_keys[key] += 1
                answered(key)

        def on_cmd(msg) -> None:
            if not tally.sent['has_stamped']:
                _check_tau(tally, msg.data)

        def on_state(msg) -> None:
            key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            with tally.lock:
                tally.state_keys[key] += 1
                tally.state[key] = (list(msg.name), list(msg.position))
                tally.state_wall[key] = time.monotonic()
                answered(key)
        sp.subscribe_hot(JointState, '/effort_controller/commands_stamped', on_stamped, qos)
        sp.subscribe_hot(Float64MultiArray, '/effort_controller/commands', on_cmd, qos)
        sp.subscribe_hot(JointState, '/vsa_controller/state', on_state, qos)
        n.create_subscription(DiagnosticArray, '/diagnostics', _diag_callback(tally), 10)
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not (pub_js.get_subscription_count() and pub_w.get_subscription_count()):
            time.sleep(0.02)
        time.sleep(0.5)
        tally.sent['has_stamped'] = int(n.count_publishers('/effort_controller/commands_stamped') > 0)

        state = {'t': 0.0, 'last': 0.0}
        warm = _warm_up(tally, state, pub_clock, pub_w, pub_js, rng, args.rate)
        current = _controller_params(launch.params)
        fuzzer = ParamFuzzer(np.random.default_rng([args.seed, int(args.rate), 1]), 'vsa_controller',
                             current, safe_bands(args.rate) if args.window > 0 else None)
        duration = args.messages / 2 / args.rate
        pthread = threading.Thread(target=fuzz_parameters, daemon=True, args=(
            n, 'vsa_controller', fuzzer, args.params, tally, stop, max(0.0, duration / max(args.params, 1) * 0.5)))
        pthread.start()
        kinds = list(VALID) * 3 + list(JS_BAD) + list(WR_BAD)
        window_ns = round(args.window * 1e9 / args.rate)
        run = {'bad': 0}

        def ready() -> bool:      # flow control: at most args.window periods ahead of the newest answer
            with tally.lock:
                return stamp_ns(state['t'] + 1.0 / args.rate) - tally.latest_answered_ns <= window_ns

        def send(_i: int) -> None:
            kind = kinds[int(rng.integers(len(kinds)))]
            if kind in JS_BAD and run['bad'] >= args.window // 2 - 1:
                kind = VALID[0]            # a plausible state now and then keeps the answers (and the window) moving
                tally.forced_valid += 1
            run['bad'] = run['bad'] + 1 if kind in JS_BAD else 0
            state['t'] += 1.0 / args.rate
            t = state['t']
            js, key = _joint_state(t, kind if kind in JS_BAD or kind == 'valid_extra_joint' else 'valid',
                                   rng, state['last'])
            wkey = stamp_of(t)
            w = _wrench(wkey, kind if kind in WR_BAD or kind == 'valid_zero_wrench' else 'valid', rng)
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = wkey
            pub_clock.publish(clock)
            pub_w.publish(w)
            pub_js.publish(js)
            with tally.lock:
                tally.sent[kind] += 1
                tally.sent['messages'] += 2
                if kind in JS_BAD:
                    tally.sent['bad joint states'] += 1
                else:
                    tally.valid_keys.add(key)
                    tally.send_wall[key] = time.monotonic()
                    state['last'] = t
                if kind in WR_BAD:
                    tally.bad_wrench_stamps.add(wkey)
                    tally.sent['bad wrenches'] += 1
                if kind == 'valid_zero_wrench':
                    tally.zero_wrench_stamps.add(wkey)
        achieved = _publish_paced(args.rate, args.messages // 2, send, stop,
                                  (launch.procs['vsa_controller'].pid, args.stall),
                                  ready=ready if args.window > 0 else None, tally=tally)
        pthread.join(timeout=max(30.0, args.params * 0.1))
        stop.set()
        time.sleep(1.0)
        _settle_diag(tally, 'vsa_controller', args.controller_reject_keys, 6.0)
        crashed = launch.procs['vsa_controller'].poll()
        lockstep = 'lockstep' in launch.log('vsa_controller').split(READY, 1)[-1][:40]
    finally:
        stop.set()
        if pthread.is_alive():
            pthread.join(timeout=10.0)
        sp.close()
        launch.stop()
    def from_implausible(keys: Counter) -> int:
        # each plausible state is answered at most once; any other answer came from an implausible one
        return sum(c if k not in tally.valid_keys else c - 1 for k, c in keys.items() if k not in tally.valid_keys
                   or c > 1)
    from_bad = max(from_implausible(tally.state_keys), from_implausible(tally.stamped_keys))
    answered_keys = set(tally.state_keys) | set(tally.stamped_keys)
    answered = len(answered_keys)
    unanswered = len(tally.valid_keys - answered_keys)
    used_bad_wrench = zero_adapt = 0
    for key, (names, values) in tally.state.items():
        if key in tally.bad_wrench_stamps and key in tally.valid_keys:
            if 'wrench_stale' in names and values[names.index('wrench_stale')] < 0.5:
                used_bad_wrench += 1
    # ~/state carries the beta_hat a step used (before it): a zero-wrench step a moved it when
    # the next step b (the very next answered one, both on ~/state) shows another; a write
    # that moves beta_hat by itself (BETA_PARAMS) applied between the two is excluded when its
    # call overlaps [a sent, b's ~/state received] (wall clock; never misses such a write)
    answered_sorted = sorted(answered_keys)
    nxt = dict(zip(answered_sorted, answered_sorted[1:]))
    zero_checked = 0
    for a in sorted(tally.zero_wrench_stamps & set(tally.state)):
        b = nxt.get(a)
        if b is None or b not in tally.state or a not in tally.send_wall:
            continue
        names = tally.state[a][0]
        beta_idx = [i for i, nm in enumerate(names) if nm.startswith('beta_hat')]
        w0, w1 = tally.send_wall[a], tally.state_wall[b]
        if any(s0 <= w1 and s1 >= w0 for s0, s1 in tally.beta_changes):
            continue
        zero_checked += 1
        if [tally.state[a][1][i] for i in beta_idx] != [tally.state[b][1][i] for i in beta_idx]:
            zero_adapt += 1
    diag = tally.diag.get('vsa_controller', {})
    return dict(phase='controller', rate=args.rate, achieved_rate=achieved, crashed=crashed, sent=tally.sent,
                commands=tally.commands, bad_commands=tally.bad_commands, from_implausible=from_bad,
                used_rejected_wrench=used_bad_wrench, adapted_on_zero_wrench=zero_adapt,
                bad_inputs=tally.sent['bad joint states'] + tally.sent['bad wrenches'],
                rejected_counter=rejected_count(diag, args.controller_reject_keys), diagnostics=diag,
                params=tally.params, param_examples=tally.param_examples,
                lockstep=lockstep, answered=answered, unanswered=unanswered, warm_up_pairs=warm,
                has_stamped=bool(tally.sent['has_stamped']), zero_checked=zero_checked,
                flow=(tally.flow_waits, tally.flow_timeouts, tally.forced_valid))


# --- plant phase ---------------------------------------------------------------------------
def _stamped(kind: str, rng: np.random.Generator, last_ns: int):
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(JOINTS), effort=[float(v) for v in rng.uniform(-5, 5, 2)])
    ns = {'stamped_future': last_ns + 10_000_000_000, 'stamped_old': max(0, last_ns - 1_000_000_000)}.get(kind, last_ns)
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    if kind == 'stamped_negative':
        msg.header.stamp.sec, msg.header.stamp.nanosec = -5, 0
    elif kind == 'stamped_wrong_names':
        msg.name = ['a', 'b']
    elif kind == 'stamped_missing_joint':
        msg.name, msg.effort = msg.name[:1], msg.effort[:1]
    elif kind == 'stamped_len_mismatch':
        msg.effort = msg.effort[:1]
    elif kind == 'stamped_nan':
        msg.effort = [math.nan, 0.0]
    elif kind == 'stamped_absurd_1e300':
        msg.effort = [1e300, -1e300]
    return msg


def _scheduled(kind: str, rng: np.random.Generator, last_ns: int, T_ns: int):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    u = [float(v) for v in rng.uniform(-5, 5, 2)]
    u = {'sched_absurd_1e300': [1e300, -1e300], 'sched_just_over_limit': list(LIMITS.effort * 1.01),
         'sched_len_mismatch': u[:1], 'sched_nan': [math.nan, 0.0], 'sched_inf': [0.0, -math.inf]}.get(kind, u)
    point = JointTrajectoryPoint(effort=[float(v) for v in u])
    delay = {'sched_beyond_max_delay': 1001 * T_ns}.get(kind, 0)
    point.time_from_start.sec, point.time_from_start.nanosec = divmod(delay, 1_000_000_000)
    if kind == 'sched_negative_delay':
        point.time_from_start.sec = -1
    names = {'sched_wrong_names': ['a', 'b'], 'sched_missing_joint': list(JOINTS)[:1]}.get(kind, list(JOINTS))
    if kind == 'sched_missing_joint':
        point.effort = point.effort[:1]
    points = {'sched_two_points': [point, point], 'sched_no_points': []}.get(kind, [point])
    msg = JointTrajectory(joint_names=names, points=points)
    ns = {'sched_future': last_ns + 10_000_000_000, 'sched_old': max(0, last_ns - 1_000_000_000)}.get(kind, last_ns)
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg


def _command(kind: str, rng: np.random.Generator) -> list[float]:
    u = [float(v) for v in rng.uniform(-5, 5, 2)]
    return {'len0': [], 'len1': u[:1], 'len3': u + [0.0], 'len100': [0.0] * 100, 'nan': [math.nan, 0.0],
            'inf': [0.0, math.inf], 'neg_inf': [-math.inf, -math.inf], 'nan_and_finite': [1.0, math.nan],
            'absurd_1e300': [1e300, -1e300], 'just_over_limit': list(LIMITS.effort * 1.01)}.get(kind, u)


def plant_phase(args, rng: np.random.Generator, logs: Path, command_input: str = 'auto') -> dict[str, Any]:
    """The plant alone in realtime against a stream of commands: ``command_input`` 'auto'
    (arrays and stamped JointStates, both read and checked) or 'scheduled'
    (trajectory_msgs/JointTrajectory commands)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from vsa_tools.launch import PACKAGE_ROOT, die_with_parent, params_path
    tally = Tally()
    logs.mkdir(parents=True, exist_ok=True)
    log = open(logs / 'vsa_plant_sim.log', 'w')
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=os.pathsep.join(
        filter(None, [str(PACKAGE_ROOT), os.environ.get('PYTHONPATH')])))
    proc = subprocess.Popen([sys.executable, '-m', args.plant_module, '--ros-args', '--params-file',
                             str(params_path(args.plant_params)), '-p', 'mode:=realtime', '-p', 'start_timeout:=0.0',
                             '-p', f'command_input:={command_input}'],   # auto: both command topics
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
                            preexec_fn=die_with_parent(signal.SIGTERM))
    sp = Spinner('fuzz_plant')
    stop = threading.Event()
    pthread = threading.Thread()
    try:
        n = sp.node
        qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
        pub = n.create_publisher(Float64MultiArray, '/effort_controller/commands', qos)
        pub_stamped = n.create_publisher(JointState, '/effort_controller/commands_stamped', qos)
        from trajectory_msgs.msg import JointTrajectory
        pub_sched = n.create_publisher(JointTrajectory, '/effort_controller/commands_scheduled', qos)
        last_ns = [0]

        def on_js(msg) -> None:
            if len(msg.velocity) != len(JOINTS) or len(msg.position) != len(JOINTS):
                return
            last_ns[0] = max(last_ns[0], msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            speed = max(abs(v) / lim for v, lim in zip(msg.velocity, LIMITS.qd_max))
            q = tuple(msg.position)
            outside = speed > 1.0 or any(not lo <= x <= hi for x, lo, hi in zip(q, LIMITS.q_min, LIMITS.q_max))
            with tally.lock:
                tally.max_speed = max(tally.max_speed, speed)
                if tally.first_over is None and outside:
                    tally.first_over = q
                elif tally.first_over is not None and q != tally.first_over:
                    tally.integrated_past_limit += 1
        sp.subscribe_hot(JointState, '/joint_states', on_js, qos)
        n.create_subscription(DiagnosticArray, '/diagnostics', _diag_callback(tally), 10)
        end = time.monotonic() + 30.0
        reader = pub_sched if command_input == 'scheduled' else pub
        while time.monotonic() < end and not reader.get_subscription_count():
            time.sleep(0.02)
        time.sleep(0.5)
        current = {'lockstep_timeout': 0.5, 'command_timeout': 0.05, 'max_command_delay': 4.0, 'mode': 'realtime',
                   'duration': 0.0, 'start_timeout': 0.0, 'wait_for_observers': 0.0, 'command_input': 'auto',
                   'clock_decimation': 1.0}
        fuzzer = ParamFuzzer(np.random.default_rng([args.seed, int(args.rate), 2]), 'vsa_plant_sim', current)
        expect_plant = fuzzer.expect

        def expect(name: str, value: Any) -> bool:       # the others are read-only
            return name in LIVE_PLANT and expect_plant(name, value)
        fuzzer.expect = expect
        n_params = max(1, args.params // 5)
        duration = args.messages / args.rate
        pthread = threading.Thread(target=fuzz_parameters, daemon=True, args=(
            n, 'vsa_plant_sim', fuzzer, n_params, tally, stop, max(0.0, duration / n_params * 0.5)))
        pthread.start()
        scheduled = command_input == 'scheduled'
        kinds = (list(SCHED_OK) * 2 + list(SCHED_BAD) + list(SCHED_LATE) if scheduled
                 else list(CMD_OK) * 2 + list(CMD_BAD) + list(CMD_LATE))
        bad, late = (SCHED_BAD, SCHED_LATE) if scheduled else (CMD_BAD, CMD_LATE)
        from vsa_tools.params_file import PLANT, load_params
        T_ns = round(1e9 * float(load_params(params_path(args.plant_params))[PLANT].get('control_period', 0.0025)))

        def send(_i: int) -> None:
            kind = kinds[int(rng.integers(len(kinds)))]
            if scheduled:
                pub_sched.publish(_scheduled(kind, rng, last_ns[0], T_ns))
            elif kind.startswith('stamped'):
                pub_stamped.publish(_stamped(kind, rng, last_ns[0]))
            else:
                pub.publish(Float64MultiArray(data=_command(kind, rng)))
            with tally.lock:
                tally.sent[kind] += 1
                tally.sent['messages'] += 1
                tally.sent['bad commands'] += kind in bad
                tally.sent['late commands'] += kind in late
        achieved = _publish_paced(args.rate, args.messages, send, stop, (proc.pid, args.stall))
        pthread.join(timeout=max(30.0, n_params * 0.1))
        stop.set()
        _settle_diag(tally, 'vsa_plant_sim', args.plant_reject_keys, 6.0)
        crashed = proc.poll()
    finally:
        stop.set()
        if pthread.is_alive():
            pthread.join(timeout=10.0)
        sp.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
    diag = tally.diag.get('vsa_plant_sim', {})
    phase = 'plant' if command_input == 'auto' else f'plant ({command_input} commands)'
    return dict(phase=phase, rate=args.rate, achieved_rate=achieved, crashed=crashed, sent=tally.sent,
                bad_inputs=tally.sent['bad commands'],
                rejected_counter=rejected_count(diag, args.plant_reject_keys),
                diagnostics=diag, params=tally.params, param_examples=tally.param_examples,
                max_speed_over_limit=tally.max_speed, integrated_past_limit=tally.integrated_past_limit)


# --- report --------------------------------------------------------------------------------
def summary(res: dict[str, Any]) -> dict[str, int | None]:
    """The counts that must be 0 (or, for the counter, equal), per phase."""
    p = res['params']
    out = {'crashes': int(res['crashed'] is not None),
           'invalid params accepted': sum(v for k, v in p.items() if k.endswith('invalid accepted')),
           'valid params refused': sum(v for k, v in p.items() if k.endswith('valid refused')
                                       and not k.endswith('invalid refused')),
           'rejected counter - bad inputs sent': (None if res['rejected_counter'] is None
                                                  else res['rejected_counter'] - res['bad_inputs'])}
    if res['phase'] == 'controller':
        out.update({'non-finite or over-limit commands': res['bad_commands'],
                    'plausible joint states unanswered': res['unanswered'] if res['lockstep'] else 0,
                    'commands from implausible joint states': res['from_implausible'],
                    'steps that used a rejected wrench as fresh': res['used_rejected_wrench'],
                    'adaptation on a zero wrench': res['adapted_on_zero_wrench'],
                    'flow-control timeouts': res['flow'][1]})
    else:
        out['joint states integrated past the URDF limits'] = res['integrated_past_limit']
    return out


def print_report(res: dict[str, Any]) -> None:
    print(f"\n== {res['phase']} at {res['rate']:g} Hz (achieved {res['achieved_rate']:.0f} Hz) ==")
    sent = {k: v for k, v in res['sent'].items() if k != 'has_stamped'}
    print('sent:', ', '.join(f'{k} {v}' for k, v in sorted(sent.items())))
    if res['phase'] == 'controller':
        print(f"answered steps {res['answered']} ({res['unanswered']} plausible joint states unanswered; "
              f"{'lockstep: must be 0' if res['lockstep'] else 'realtime: the newest only'}), "
              f"commands checked {res['commands']} "
              f"({'commands_stamped' if res['has_stamped'] else 'commands (no commands_stamped publisher)'})")
        waits, timeouts, forced = res['flow']
        print(f"flow control: {waits} sends held back until the node caught up ({timeouts} gave up), "
              f"{forced} plausible pairs chosen after a run of bad joint states; "
              f"zero-wrench steps checked for adaptation {res['zero_checked']}")
    else:
        print(f"max joint speed / URDF limit: {res['max_speed_over_limit']:.3f}; joint states that still moved "
              f"after the first one beyond the limits: {res['integrated_past_limit']}")
    if res['phase'].startswith('plant'):
        print(f"late_commands counter {res['diagnostics'].get('late_commands')} vs late stamped commands sent "
              f"{res['sent']['late commands']} (a late one may also be superseded by the plant's own count)")
    print(f"rejected counter {res['rejected_counter']} vs bad inputs sent {res['bad_inputs']} "
          f"(diagnostics: {res['diagnostics'] or 'none received'})")
    print('parameter calls:', ', '.join(f'{k} {v}' for k, v in sorted(res['params'].items())) or 'none')
    for k, examples in res['param_examples'].items():
        print(f'  {k}, e.g.:', '; '.join(f'{n!r}={v!r} ({why})' for n, v, why in examples[:3]))
    for k, v in summary(res).items():
        print(f'  {k}: {"not reported by the node" if v is None else v}')


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rate', type=float, action='append', help='Hz (repeatable; default 400 and 1000)')
    ap.add_argument('--messages', type=int, default=10_000, help='messages per node and rate (default 10000)')
    ap.add_argument('--params', type=int, default=1000, help='parameter calls to the controller per rate '
                    '(the plant gets a fifth as many; default 1000)')
    ap.add_argument('--phase', choices=('controller', 'plant', 'both'), default='both')
    ap.add_argument('--controller-params', default='paper_case1',
                    help="params file of the controller (its mode: lockstep reads every sample)")
    ap.add_argument('--plant-params', default='realtime_case1')
    ap.add_argument('--controller-reject-keys', default='rejected_joint_states,rejected_wrenches',
                    help="the controller's diagnostics keys summed as its rejected counter")
    ap.add_argument('--plant-reject-keys', default='rejected_commands',
                    help="the plant's diagnostics keys summed as its rejected counter")
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--window', type=int, default=WINDOW, help='flow control of the controller phase: pairs '
                    f'in flight at most (default {WINDOW}; 0: off, the old open loop whose bursts overflow '
                    'the queues and outrun the stamp gate)')
    ap.add_argument('--depth', type=int, default=100, help='history depth of our publishers (reliable; '
                    'default 100, the nodes\' own depth)')
    ap.add_argument('--plant-input', choices=('auto', 'scheduled', 'both'), default='both',
                    help="the plant's command_input in the plant phase: 'auto' (arrays and stamped commands), "
                    "'scheduled' (JointTrajectory commands) or both, one after the other (default)")
    ap.add_argument('--plant-module', default='vsa_plant_sim.node', help='module run as the plant (an '
                    'instrumented variant, for experiments)')
    ap.add_argument('--logs', type=Path, help='node logs (default: a temporary directory)')
    ap.add_argument('--strict', action='store_true', help='exit 3 when a count is not zero')
    ap.add_argument('--stall', type=float, default=0.0, metavar='S', help='SIGSTOP the node under test for S '
                    'seconds halfway through (a fault test: its queues must hold what comes meanwhile)')
    a = ap.parse_args(argv)
    if a.messages < 2 or a.params < 0 or any(r <= 0 or r > 5000 for r in a.rate or []):
        ap.error('need --messages >= 2, --params >= 0 and 0 < --rate <= 5000')
    import rclpy
    rclpy.init()
    logs = a.logs or Path(tempfile.mkdtemp(prefix='vsa_fuzz_'))
    results = []
    try:
        for rate in a.rate or [400.0, 1000.0]:
            run = argparse.Namespace(**{**vars(a), 'rate': rate})
            rng = np.random.default_rng([a.seed, int(rate)])
            if a.phase in ('controller', 'both'):
                results.append(controller_phase(run, rng, logs / f'{rate:g}Hz'))
                print_report(results[-1])
            if a.phase in ('plant', 'both'):
                for command_input in ('auto', 'scheduled') if a.plant_input == 'both' else (a.plant_input,):
                    results.append(plant_phase(run, rng, logs / f'{rate:g}Hz' / f'plant_{command_input}',
                                               command_input))
                    print_report(results[-1])
    finally:
        rclpy.try_shutdown()
    print(f'\nlogs in {logs}')
    bad = [(r['phase'], r['rate'], k, v) for r in results for k, v in summary(r).items() if v]
    print('all counts zero' if not bad else f'{len(bad)} nonzero counts: {bad}')
    return 3 if bad and a.strict else 0


if __name__ == '__main__':
    sys.exit(main())
