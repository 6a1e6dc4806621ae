"""The controller node's answer in one process: its callbacks driven directly, part by part.

For each params file (default: the paper's case 1 in lockstep and the realtime case 1 with
its delay prediction) a ``VSAControllerNode`` and the plant's ``World`` run in one process,
closed loop: per period the world's observation becomes a real ``sensor_msgs/JointState``
and ``geometry_msgs/WrenchStamped``, serialized as the plant would send them; the timed part
deserializes them (what the middleware's take does) and calls the node's callbacks, which
publish through the node's own DDS publishers (to readers in this process that are never
spun, so each publish pays for a matched reader). The world then applies the command that
acts over the period (lockstep: the answer itself; realtime: ``_acting``, the command of the
delay each answer was computed for). No DDS transport and no wake-up are in the figures.

Printed per params file:

- the answer: from the take of the joint state (in lockstep the wrench taken in the same
  wake before it) to the commands out, median / p99 / max over each of ``--repeats``
  consecutive chunks of ``--steps`` steps; the best chunk (lowest median) is the figure
  (the machine is shared: the best of several repeats is the code's own cost); also the
  whole callback (with ~/errors, ~/state, logging after the commands) and the node's own
  ``answer_times`` (received_timestamp = the take's start);
- a breakdown per part, from a separate instrumented chunk (each part's median, and its
  share of the summed medians): every part is wrapped by name where the node has it, so
  the same script measures older and newer node code alike;
- a digest of the commands (lockstep is deterministic: two versions of the node that
  answer alike print the same digest; realtime's d depends on the wall clock).

No asserts: timing figures on a shared machine are noisy.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_node_answer.py [--steps 800] [--repeats 5]
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))

import rclpy  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

import vsa_controller.node as node_module  # noqa: E402
from vsa_controller.node import VSAControllerNode  # noqa: E402
from vsa_plant_sim.world import World  # noqa: E402
from vsa_tools.fast_run import world_config  # noqa: E402
from vsa_tools.params_file import CONTROLLER, PLANT, load_params  # noqa: E402

CONFIGS = ('paper_case1', 'realtime_case1')
COMMAND_PUBLISHERS = ('_pub_cmd_scheduled', '_pub_cmd_stamped', '_pub_cmd')
NODE_METHODS = ('_on_wrench', '_on_joint_state', '_answer', '_law', '_parse_joint_state', '_clock_now',
                '_delay_for', '_supervise', '_publish_diagnostics', '_check_sign', '_acting', '_arrived')
"""Node methods timed as parts where the node has them (instance attributes shadow them)."""
MODULE_FUNCTIONS = ('read_message', 'measured_errors', 'errors_at', 'trajectory_value', 'adaptation_allowed',
                    'input_from_step', 'supervise', 'safe_torque')
"""Functions the node module calls by name, timed where it has them."""


class Timer:
    """Accumulates the wall time of wrapped calls per part for the current step."""

    def __init__(self) -> None:
        self.step: dict[str, float] = defaultdict(float)
        self.rows: list[dict[str, float]] = []
        self.depth: list[str] = []

    def wrap(self, name: str, fn: Callable) -> Callable:
        step, depth = self.step, self.depth

        def timed(*args: Any, **kwargs: Any) -> Any:
            depth.append(name)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                depth.pop()
                step[name] += dt
                if depth:               # exclusive times: the caller's part loses what its callees took
                    step[depth[-1]] -= dt
        return timed

    def end_step(self) -> None:
        self.rows.append(dict(self.step))
        self.step.clear()


def instrument(node: VSAControllerNode, timer: Timer) -> list[Callable[[], None]]:
    """Wrap the node's parts by name; returns the undo actions."""
    undo: list[Callable[[], None]] = []
    # (a part's figure is its own time: what the parts it calls took is theirs)

    def patch(obj: Any, attr: str, label: str) -> None:
        if obj is None or not hasattr(obj, attr):
            return
        old = getattr(obj, attr)
        had_own = attr in getattr(obj, '__dict__', {})
        setattr(obj, attr, timer.wrap(label, old))
        undo.append(lambda: setattr(obj, attr, old) if had_own else delattr(obj, attr))

    for name in NODE_METHODS:
        patch(node, name, 'node ' + name.lstrip('_'))
    for name in MODULE_FUNCTIONS:
        patch(node_module, name, name)
    for attr in COMMAND_PUBLISHERS + ('_pub_err', '_pub_state'):
        patch(getattr(node, attr, None), 'publish', f'publish {attr[5:]}')
    ctrl = node._ctrl
    for attr in ('step', 'force_from_wrench', 'hold_torque'):
        patch(ctrl, attr, f'core {attr}')
    patch(node._input_gate, 'joint_state', 'gate joint_state')
    patch(node._input_gate, 'wrench', 'gate wrench')
    comp = getattr(node, '_comp', None)
    for attr in ('observe', 'predict', 'observe_and_predict', 'tool_pass', 'normal_force', 'errors'):
        patch(comp, attr, f'delay {attr}')
    return undo


class Loop:
    """One params file's node and world, closed loop, one period per ``period()``."""

    def __init__(self, config: str, context: rclpy.Context) -> None:
        path = ROOT / 'config' / f'{config}.yaml'
        params = load_params(path)
        self.realtime = params[CONTROLLER].get('mode') == 'realtime'
        overrides = [Parameter(k, value=v) for k, v in params[CONTROLLER].items()]
        self.node = VSAControllerNode(context=context, parameter_overrides=overrides)
        if not hasattr(self.node, '_pub_cmd'):
            raise RuntimeError('the node did not start listening')
        # readers of everything the node publishes (never spun: a publish pays for a matched reader)
        self.readers = Node('bench_readers', context=context)
        for pub in (getattr(self.node, a, None) for a in COMMAND_PUBLISHERS + ('_pub_err', '_pub_state')):
            if pub is not None:
                self.readers.create_subscription(pub.msg_type, pub.topic_name, lambda _m: None, 100)
        self.world = World(world_config(params[PLANT])[0])
        self.joints = list(self.world.joint_names)
        idx = [self.joints.index(j) for j in self.node.joints]
        self.to_world = np.argsort(idx)
        self.frame = self.node.wrench_frame
        subs = {sub.topic_name.rsplit('/', 1)[-1]: sub for sub in self.node.hot_subscriptions}
        self.subs = subs['joint_states'], subs['wrench']
        self.take_js, self.take_w = take(self.subs[0]), take(self.subs[1])
        self.k = 0
        self.commands = hashlib.sha256()
        self.delays: dict[int, int] = defaultdict(int)
        end = time.monotonic() + 5.0     # the readers matched (discovery within the process)
        while time.monotonic() < end and self.node._pub_cmd.get_subscription_count() == 0:
            time.sleep(0.01)

    def messages(self) -> tuple[bytes, bytes]:
        obs = self.world.observe()
        ns = round(obs.t * 1e9)
        js = JointState(name=self.joints, position=obs.q.tolist(), velocity=obs.qd.tolist())
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = js.header.stamp, self.frame
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in obs.force)
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(v) for v in obs.torque)
        return serialize_message(js), serialize_message(w)

    def period(self, spans: dict[str, list[float]], sent: list[float], start: Callable[[], None] | None = None
               ) -> None:
        """One answered period: the timed take and callbacks, then the world's step
        (``start`` is called where the answer's timing starts)."""
        b_js, b_w = self.messages()
        node = self.node
        steps = node._steps
        if self.realtime:                # the wrench in its own wake, before the joint state
            t0 = time.perf_counter()
            self.take_w(b_w, None)
            spans['wrench wake (realtime, apart)'].append(time.perf_counter() - t0)
        sent.clear()
        if start is not None:
            start()
        t0_ns = time.time_ns()
        t0, c0 = time.perf_counter(), time.thread_time()
        if not self.realtime:
            self.take_w(b_w, None)
        self.take_js(b_js, {'source_timestamp': t0_ns, 'received_timestamp': t0_ns})
        t1 = time.perf_counter()
        if node._steps != steps + 1:
            raise RuntimeError(f'state {self.k} was not answered (counters {node.counters})')
        spans['answer (take to commands out)'].append(max(sent[0::2]) - t0)
        spans['answer, thread CPU time'].append(max(sent[1::2]) - c0)
        spans['whole callback'].append(t1 - t0)
        i, d, tau = node._history[-1]
        self.delays[d] += 1
        self.commands.update(np.asarray(tau, dtype=float).tobytes())
        acting = tau if not self.realtime else node._acting(self.k)
        self.world.step(np.asarray(acting, dtype=float)[self.to_world])
        self.k += 1

    def close(self) -> None:
        self.world.close()
        self.readers.destroy_node()
        self.node.destroy_node()


def take(sub: Any, timer: Timer | None = None) -> Callable[[bytes, dict | None], None]:
    """What the node's loop does with a queued message of ``sub`` (vsa_shared.ros_loop's
    take): the serialized bytes to a raw subscription's callback, else the deserialized
    message; with the message info when the callback takes one. With ``timer`` the
    deserialization is a part of its own ('take: deserialize')."""
    deserialize = deserialize_message if timer is None else timer.wrap('take: deserialize', deserialize_message)

    def handle(data: bytes, info: dict | None) -> None:
        msg = data if sub.raw else deserialize(data, sub.msg_type)
        if sub._callback_type is sub.CallbackType.MessageOnly:
            sub.callback(msg)
        else:
            sub.callback(msg, info or {})
    return handle


def core_step_time(loop: Loop, calls: int = 2000) -> float:
    """Median wall time [us] of the core step alone, called back to back on the world's last
    state: how fast this host runs right now (not part of the answer)."""
    from vsa_controller.controller import Measurement
    ctrl, gains = loop.node._ctrl, loop.node._gains
    obs = loop.world.observe()
    meas = Measurement(obs.t, obs.q[loop.to_world.argsort()], obs.qd[loop.to_world.argsort()],
                       np.full(ctrl.dims.m, -10.0))
    state = loop.node._state
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        ctrl.step(gains, state, meas)
        times[i] = time.perf_counter() - t0
    return float(np.median(times)) * 1e6


def reference_time(calls: int = 2000) -> float:
    """Median wall time [us] of a fixed workload that is none of this project's code (a few
    small numpy operations and some Python arithmetic, about the mix of a control step):
    how fast this host runs right now, comparable across versions of the node."""
    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 6)) + 6.0 * np.eye(6)
    b = rng.standard_normal(6)
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        x = np.linalg.solve(A, b)
        y = (A @ x - b).tolist()
        acc = 0.0
        for v in y * 20:
            acc += abs(v) if v == v else 0.0
        times[i] = time.perf_counter() - t0
    return float(np.median(times)) * 1e6


def stats(values: list[float]) -> tuple[float, float, float]:
    us = 1e6 * np.asarray(values)
    return float(np.median(us)), float(np.percentile(us, 99)), float(us.max())


def mark_commands(node: VSAControllerNode, sent: list[float]) -> list[Callable[[], None]]:
    """Each command publish records when it returned (the answer ends at the last one)."""
    undo = []
    for attr in COMMAND_PUBLISHERS:
        pub = getattr(node, attr, None)
        if pub is None:
            continue
        old = pub.publish

        def publish(msg: Any, _old: Callable = old) -> None:
            _old(msg)
            sent.extend((time.perf_counter(), time.thread_time()))
        pub.publish = publish
        undo.append(lambda p=pub: delattr(p, 'publish'))
    return undo


def run(config: str, context: rclpy.Context, steps: int, repeats: int, warm: int) -> None:
    loop = Loop(config, context)
    node = loop.node
    sent: list[float] = []
    undo = mark_commands(node, sent)
    gc.collect()
    gc.disable()                           # the node's loop (LeanLoop) collects between periods
    try:
        spans: dict[str, list[float]] = defaultdict(list)
        for _ in range(warm):
            loop.period(spans, sent)
        chunks = []
        for _ in range(repeats):
            spans = defaultdict(list)
            own = len(node.answer_times)
            for i in range(steps):
                loop.period(spans, sent)
                if i % 50 == 49:
                    gc.collect(0)
            spans['node answer_times'] = node.answer_times[own:]
            chunks.append(spans)
            gc.collect(0)
        timer = Timer()
        undo_parts = instrument(node, timer)
        loop.take_js, loop.take_w = take(loop.subs[0], timer), take(loop.subs[1], timer)
        parts_spans: dict[str, list[float]] = defaultdict(list)
        for i in range(steps):
            loop.period(parts_spans, sent, start=timer.step.clear)
            timer.end_step()
            if i % 50 == 49:
                gc.collect(0)
        for u in undo_parts:
            u()
    finally:
        gc.enable()
        for u in undo:
            u()
    host, step_alone = reference_time(), core_step_time(loop)
    mode = 'realtime' if loop.realtime else 'lockstep'
    print(f'\n{config} ({mode}, law {node.law_name}, loop_delay {node.loop_delay}): {repeats} x {steps} steps '
          f'after {warm} warm-up; d of the answers {dict(sorted(loop.delays.items()))}; commands digest '
          f'{loop.commands.hexdigest()[:16]}; supervisor trips {len(node.trips)}; counters {node.counters}')
    print(f'  host speed: a fixed reference workload (none of this code) {host:.1f} us median; the parts '
          f'below scale with it. VSAController.step alone in a tight loop: {step_alone:.1f} us median')
    best = min(range(repeats), key=lambda r: np.median(chunks[r]['answer (take to commands out)']))
    print(f'  {"[us]":40s} {"best median":>11s} {"p99":>8s} {"max":>8s}   medians of every chunk')
    for label in chunks[0]:
        med, p99, mx = stats(chunks[best][label])
        every = ' '.join(f'{stats(c[label])[0]:.0f}' for c in chunks)
        print(f'  {label:40s} {med:11.1f} {p99:8.1f} {mx:8.1f}   {every}')
    names = sorted({k for row in timer.rows for k in row})
    med_parts = {k: float(np.median([row.get(k, 0.0) for row in timer.rows])) * 1e6 for k in names}
    whole = stats(parts_spans['whole callback'])[0]
    accounted = sum(med_parts.values())
    med_parts['rest of the callbacks (unwrapped Python)'] = whole - accounted
    print(f'  breakdown (instrumented chunk, median per step; whole callback {whole:.1f} us there)')
    for k, v in sorted(med_parts.items(), key=lambda kv: -kv[1]):
        print(f'    {k:44s} {v:7.1f} us')
    loop.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--configs', nargs='+', default=list(CONFIGS), help='params files of config/ (stems)')
    ap.add_argument('--steps', type=int, default=800, help='steps per chunk')
    ap.add_argument('--repeats', type=int, default=5, help='timed chunks (the best median is the figure)')
    ap.add_argument('--warm', type=int, default=200, help='steps before the first chunk')
    a = ap.parse_args(argv)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        print(f'node code: {Path(node_module.__file__).resolve().parents[1]}')
        for config in a.configs:
            run(config, context, a.steps, a.repeats, a.warm)
    finally:
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
