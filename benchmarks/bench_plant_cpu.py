"""CPU of the realtime plant node per control period, with a breakdown of where it goes.

Runs the plant node (its own ``main``, the params file's plant section, default the 400 Hz
``config/realtime_case1.yaml``) in a child process for ``--duration`` sim seconds against a
minimal command source in another process (a joint PD hold answering every joint state
with a scheduled command for ``--delay`` periods ahead, as the controller's realtime mode
does), optionally with an observer process that reads every plant topic raw and reliably,
as the recorder does (``--observer``). The child measures, from the period clock's start
to the end of the run:

- CPU per period: process time (every thread: the node's and the middleware's) / periods
  stepped, and the main thread's share (thread time). On a shared machine this is far
  steadier than a CPU share of wall time (a descheduled process uses no CPU).
- ``--profile parts``: thread CPU accumulated per part of the main thread's work per
  period (physics step and observe, each publish, each command take and its callback, the
  latch, the state-limit check, diagnostics, the lean loop's wait, its executor turns and
  collections), and how the loop waits (wakes per period, wall time blocked per wake).
  The wrappers cost about a microsecond each, included in the figures.
- ``--profile cprofile``: the top functions by own time (cProfile slows everything down;
  read the proportions).

The package comes from PYTHONPATH (so one checkout's benchmark measures another's node:
``PYTHONPATH=<checkout> python benchmarks/bench_plant_cpu.py``); without it, this checkout.
Prints, never asserts: timings on a shared machine are noisy.

    python benchmarks/bench_plant_cpu.py [--duration 10] [--profile none|parts|cprofile] [--observer]
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
if not os.environ.get('PYTHONPATH'):
    sys.path.insert(0, str(ROOT))

RESULT = 'BENCH_PLANT_CPU '
"""Prefix of the child's one result line (JSON)."""
KP, KD = 20.0, 2.0
"""[N m/rad], [N m s/rad] the source's joint PD hold about the first state."""


# --- the command source and the observer (children) -------------------------------------
def serve_source(delay: int, period: float, observer: bool) -> None:
    """Answer every joint state with a scheduled PD-hold command (or, ``observer``, only read
    every plant topic raw, reliably and keep-all, as the recorder does)."""
    import rclpy
    import rclpy.executors
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rclpy.init()
    node = rclpy.create_node('bench_plant_observer' if observer else 'bench_plant_source')
    if observer:
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        for cls, topic in ((Clock, '/clock'), (JointState, 'joint_states'), (WrenchStamped, 'ft_sensor/wrench'),
                           (JointState, 'vsa_plant_sim/ground_truth'), (DiagnosticArray, '/diagnostics')):
            node.create_subscription(cls, topic, lambda data: None, qos, raw=True)
    else:
        best = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        pub = node.create_publisher(JointTrajectory, 'effort_controller/commands_scheduled',
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(WrenchStamped, 'ft_sensor/wrench', lambda msg: None,
                                 QoSProfile(depth=32, reliability=ReliabilityPolicy.BEST_EFFORT))
        hold: list[list[float]] = []
        delay_ns = round(delay * period * 1e9)

        def answer(msg: JointState) -> None:
            if not hold:
                hold.append(list(msg.position))
            u = [KP * (q0 - q) - KD * qd for q0, q, qd in zip(hold[0], msg.position, msg.velocity)]
            point = JointTrajectoryPoint(effort=u)
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(delay_ns, 1_000_000_000)
            out = JointTrajectory(joint_names=list(msg.name), points=[point])
            out.header.stamp = msg.header.stamp
            pub.publish(out)
        node.create_subscription(JointState, 'joint_states', answer, best)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


# --- the plant (child) --------------------------------------------------------------------
class Parts:
    """Thread-CPU accumulators [ns] and call counts per part, filled by :meth:`wrap`."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = defaultdict(int)
        self.calls: dict[str, int] = defaultdict(int)
        self.on = False

    def wrap(self, key: str, fn: Callable[..., Any],
             clock: Callable[[], int] = time.thread_time_ns) -> Callable[..., Any]:
        ns, calls = self.ns, self.calls

        def timed(*args: Any, **kwargs: Any) -> Any:
            if not self.on:
                return fn(*args, **kwargs)
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                ns[key] += clock() - t0
                calls[key] += 1
        return timed


def _patch_class(parts: Parts, cls: type, names: list[str], prefix: str) -> None:
    for name in names:
        fn = getattr(cls, name, None)
        if fn is not None:
            setattr(cls, name, parts.wrap(f'{prefix}{name}', fn))


class _TimedWaitSet:
    """rclpy's wait set with its ``wait`` timed (thread CPU and wall) and its wakes counted."""

    def __init__(self, inner: Any, parts: Parts) -> None:
        self._inner, self._parts = inner, parts

    def wait(self, timeout_ns: int) -> None:
        p = self._parts
        if not p.on:
            return self._inner.wait(timeout_ns)
        c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
        try:
            return self._inner.wait(timeout_ns)
        finally:
            p.ns['loop.wait (cpu)'] += time.thread_time_ns() - c0
            p.ns['loop.wait (wall, blocked)'] += time.perf_counter_ns() - w0
            p.calls['loop.wait (cpu)'] += 1
            p.calls['loop.wait (wall, blocked)'] += 1
            p.calls['wait timeout_ms<=0'] += timeout_ns <= 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def instrument(parts: Parts) -> None:
    """Wrap the plant's parts (whatever of them exist in the checkout on the path)."""
    import rclpy.executors
    import vsa_plant_sim.node as plant_node
    import vsa_plant_sim.world as world
    import vsa_shared.ros_loop as ros_loop

    _patch_class(parts, world.World, ['step', 'observe'], 'physics.')
    _patch_class(parts, plant_node.PlantNode,
                 ['_realtime_tick', 'realtime_tick', '_publish_state', '_latch', '_advance', '_promote_due',
                  '_publish_diagnostics', '_on_scheduled_command', '_on_stamped_command', '_on_command', '_watchdog',
                  '_log'], 'node.')
    for name in ('gate_command', 'state_within_limits'):
        if hasattr(plant_node, name):
            setattr(plant_node, name, parts.wrap(f'gate.{name}', getattr(plant_node, name)))
    _patch_class(parts, ros_loop.LeanLoop, ['spin_once'], 'loop.')
    if hasattr(ros_loop.LeanLoop, '_take'):
        ros_loop.LeanLoop._take = staticmethod(parts.wrap('loop._take (incl. callback)',
                                                          ros_loop.LeanLoop.__dict__['_take'].__func__))
    _patch_class(parts, rclpy.executors.SingleThreadedExecutor, ['spin_once'], 'loop.executor ')
    real_gc = ros_loop.gc

    class _Gc:
        def __getattr__(self, name: str) -> Any:
            return getattr(real_gc, name)
    timed_gc = _Gc()
    timed_gc.collect = parts.wrap('loop.gc.collect', real_gc.collect)
    ros_loop.gc = timed_gc
    if getattr(ros_loop, '_rclpy', None) is not None:
        real = ros_loop._rclpy

        class _Impl:
            def __getattr__(self, name: str) -> Any:
                return getattr(real, name)

            @staticmethod
            def WaitSet(*args: Any) -> _TimedWaitSet:      # noqa: N802 (rclpy's name)
                return _TimedWaitSet(real.WaitSet(*args), parts)
        ros_loop._rclpy = _Impl()
    try:
        import vsa_plant_sim.node_periods as periods
    except ImportError:          # (a checkout whose realtime plant is ticked by the lean loop's timer)
        periods = None
    if periods is not None:
        periods.take_queued = parts.wrap('periods.take_queued (incl. callback)', periods.take_queued)
        real_time = periods.time

        class _Time:
            def __getattr__(self, name: str) -> Any:
                return getattr(real_time, name)

            @staticmethod
            def sleep(seconds: float) -> None:
                if not parts.on:
                    return real_time.sleep(seconds)
                c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
                real_time.sleep(seconds)
                parts.ns['periods.sleep (cpu)'] += time.thread_time_ns() - c0
                parts.ns['periods.sleep (wall, blocked)'] += time.perf_counter_ns() - w0
                parts.calls['periods.sleep (cpu)'] += 1
                parts.calls['periods.sleep (wall, blocked)'] += 1
        periods.time = _Time()
    if hasattr(plant_node.PlantNode, '_publish_state'):      # (its wall time: blocking shows as wall > CPU)
        cls = plant_node.PlantNode
        cls._publish_state = parts.wrap('node._publish_state (wall)', cls._publish_state, time.perf_counter_ns)
    real_init = plant_node.PlantNode.__init__

    def init(self: Any, *args: Any, **kwargs: Any) -> None:
        real_init(self, *args, **kwargs)
        for attr in dir(self):
            if attr.startswith('_pub_'):
                pub = getattr(self, attr)
                pub.publish = parts.wrap(f'publish.{attr[5:]}', pub.publish)
    plant_node.PlantNode.__init__ = init


def run_plant(params: Path, duration: float, profile: str, top: int) -> int:
    import vsa_plant_sim.node as plant_node

    parts = Parts()
    if profile == 'parts':
        instrument(parts)
    prof = None
    if profile == 'cprofile':
        import cProfile
        prof = cProfile.Profile()
    mark: dict[str, Any] = {}
    cls = plant_node.PlantNode
    real_start, real_finish = cls._start_clock, cls._finish

    def start_clock(self: Any) -> None:
        real_start(self)          # (the first period's step is startup, not the loop)
        mark.update(steps=self.counters['steps'], process=time.process_time(), thread=time.thread_time(),
                    wall=time.perf_counter(), gc=gc.get_count())
        parts.on = True
        if prof is not None:
            prof.enable()

    def finish(self: Any) -> None:
        if prof is not None:
            prof.disable()
        parts.on = False
        periods = self.counters['steps'] - mark['steps']
        process, thread = time.process_time() - mark['process'], time.thread_time() - mark['thread']
        wall = time.perf_counter() - mark['wall']
        out = dict(periods=periods, wall=wall, process=process, thread=thread, counters=dict(self.counters),
                   parts={k: [parts.ns[k], parts.calls[k]] for k in parts.ns},
                   calls={k: v for k, v in parts.calls.items() if k not in parts.ns})
        print(RESULT + json.dumps(out), flush=True)
        if prof is not None:
            import pstats
            pstats.Stats(prof, stream=sys.stdout).sort_stats('tottime').print_stats(top)
        real_finish(self)
    cls._start_clock, cls._finish = start_clock, finish
    args = ['--ros-args', '--params-file', str(params), '-p', f'duration:={duration}', '-p', 'start_timeout:=60.0']
    # (the default log level, as in a launched run: the first message emitted loads the
    # /rosout path, 8-50 ms; at 'warn' that would be the first warning, inside the loop)
    return plant_node.main(args)


# --- the parent ---------------------------------------------------------------------------
def report(result: dict, label: str) -> None:
    n = max(1, result['periods'])
    T = result['wall'] / n
    print(f'{label}: {result["periods"]} periods in {result["wall"]:.2f} s wall ({1e3 * T:.3f} ms each); '
          f'process CPU {1e6 * result["process"] / n:.0f} us/period = {100 * result["process"] / result["wall"]:.1f} % '
          f'of a core (main thread {1e6 * result["thread"] / n:.0f} us, other threads '
          f'{1e6 * (result["process"] - result["thread"]) / n:.0f} us)')
    c = result['counters']
    print('  plant counters: ' + ', '.join(f'{k} {c[k]}' for k in ('steps', 'late_ticks', 'overruns', 'stale_steps',
                                                                      'missed_schedules', 'rejected_commands')
                                           if k in c))
    if result['parts']:
        print(f'  {"part (main thread CPU)":<36} {"us/period":>9} {"us/call":>8} {"calls/period":>12}')
        for key, (ns, calls) in sorted(result['parts'].items(), key=lambda kv: -kv[1][0]):
            print(f'  {key:<36} {1e-3 * ns / n:9.1f} {1e-3 * ns / max(1, calls):8.1f} {calls / n:12.2f}')
        for key, v in result['calls'].items():
            print(f'  {key:<36} {"":9} {"":8} {v / n:12.2f}')
        parts = result['parts']
        for key, how in (('periods.sleep', 'time.sleep to each period boundary (clock_nanosleep)'),
                         ('loop.wait', "the lean loop's rcl wait set on the period timer")):
            if f'{key} (cpu)' in parts:
                cpu, wakes = parts[f'{key} (cpu)']
                blocked = parts[f'{key} (wall, blocked)'][0]
                zero = result['calls'].get('wait timeout_ms<=0', 0)
                print(f'  waits: {how}; {wakes / n:.2f} waits per period, {1e-3 * cpu / max(1, wakes):.1f} us of CPU '
                      f'and {1e-6 * blocked / max(1, wakes):.2f} ms blocked per wait'
                      + (f', {zero} of them with timeout 0 (polls)' if zero else ', none with timeout 0 (no polling)'))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--params', type=Path, default=ROOT / 'config' / 'realtime_case1.yaml')
    ap.add_argument('--duration', type=float, default=10.0, help='sim seconds of the plant run')
    ap.add_argument('--profile', choices=('none', 'parts', 'cprofile'), default='none')
    ap.add_argument('--top', type=int, default=30, help='cprofile: functions shown')
    ap.add_argument('--delay', type=int, default=1, help='periods the source schedules its commands ahead')
    ap.add_argument('--observer', action='store_true', help='also a recorder-like reader of every plant topic')
    ap.add_argument('--role', choices=('parent', 'plant', 'source', 'observer'), default='parent',
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == 'plant':
        return run_plant(args.params, args.duration, args.profile, args.top)
    if args.role in ('source', 'observer'):
        import yaml
        period = yaml.safe_load(args.params.read_text())['vsa_plant_sim']['ros__parameters']['control_period']
        serve_source(args.delay, float(period), args.role == 'observer')
        return 0
    env = dict(os.environ)
    if not env.get('PYTHONPATH'):
        env['PYTHONPATH'] = str(ROOT)
    me = [sys.executable, str(Path(__file__).resolve()), '--params', str(args.params), '--delay', str(args.delay)]
    quiet = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    helpers = [subprocess.Popen(me + ['--role', 'source'], **quiet)]
    if args.observer:
        helpers.append(subprocess.Popen(me + ['--role', 'observer'], **quiet))
    with tempfile.TemporaryFile('w+') as log:
        try:
            plant = subprocess.run(me + ['--role', 'plant', '--duration', str(args.duration), '--profile',
                                         args.profile, '--top', str(args.top)],
                                   env=env, stdout=subprocess.PIPE, stderr=log, text=True,
                                   timeout=10 * args.duration + 120)
        finally:
            for h in helpers:
                h.terminate()
            for h in helpers:
                try:
                    h.wait(timeout=5)
                except subprocess.TimeoutExpired:     # (a reader still draining a backlog)
                    h.kill()
                    h.wait()
        log.seek(0)
        errors = log.read()
    lines = plant.stdout.splitlines()
    result = next((json.loads(s[len(RESULT):]) for s in lines if s.startswith(RESULT)), None)
    if result is None:
        print(f'no result (exit {plant.returncode}):\n{plant.stdout}\n{errors}')
        return 1
    print(f'plant from {env["PYTHONPATH"]}, {args.params.name}, {args.duration:g} s, profile {args.profile}'
          + (', with an observer' if args.observer else ''))
    report(result, 'plant')
    rest = [s for s in lines if not s.startswith(RESULT)]
    if rest:
        print('\n'.join(rest))
    return plant.returncode


if __name__ == '__main__':
    sys.exit(main())
