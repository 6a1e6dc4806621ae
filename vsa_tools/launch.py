"""Plain Python launcher: the plant, the controller (and the recorder) as separate processes.

Each node is ``sys.executable -m <module> --ros-args --params-file F ...`` with one params
file holding both nodes' sections (``config/paper_case1.yaml`` ...). Without a recording the
controller starts first and the plant once it listens. With one, the plant starts first (in
lockstep it waits for the controller's command publisher), then the recorder, then, once
the recorder hears the plant, the controller, which listens and commands only once the
recorder subscribes to its state: on a loaded machine DDS discovery packets lost in the
burst of a running loop delay a match by seconds, so every match is made before the loop
(the lockstep plant itself also waits for the recorder's ground-truth subscription:
``wait_for_observers``). ``--markers`` adds the visualizer (robot_description and RViz
markers), started before the controller and waited for like the recorder.
When the plant exits (``duration`` sim seconds reached) the others get SIGINT, then SIGKILL
after ``stop_timeout``; the recorder last, once the loop's nodes have exited: it keeps reading
(and acknowledging) while they shut down, and nothing is published after its final drain.
``--record out.npz`` writes the bag ``out_bag/`` (rosbag2, MCAP) and the table ``out.npz`` +
``out.csv`` derived from it. Ctrl-C is forwarded as SIGINT to every child (children run in
their own session, so a terminal's Ctrl-C reaches them once).
No orphans: on Linux every child asks the kernel for SIGTERM when the launcher dies
(``prctl(PR_SET_PDEATHSIG)``, set between fork and exec; it survives the rclpy wheels'
re-exec of Python, an ``execve`` in the same process), so even a SIGKILL of the launcher
stops the nodes, and the recorder writes what it has. The signal follows the *thread* that
started the child: start a Launch from a thread that outlives it (the main thread).
Each node's output goes to ``<output_dir>/<node>.log``.

    vsa_launch --params paper_case1 --duration 4 --record runs/case1.npz
    python -m vsa_tools.launch --params config/paper_case2.yaml --mode realtime --gui
"""
from __future__ import annotations

import argparse
import ctypes
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vsa_shared.paths import resolve, shipped_params

from .bag import bag_path

MODULES = {'vsa_recorder': 'vsa_tools.recorder', 'vsa_controller': 'vsa_controller.node',
           'vsa_plant_sim': 'vsa_plant_sim.node', 'vsa_visualizer': 'vsa_tools.visualizer'}
READY = {'vsa_recorder': 'vsa_recorder ready', 'vsa_controller': 'vsa_controller ready',
         'vsa_recorder_plant': 'vsa_recorder hears the plant', 'vsa_visualizer': 'vsa_visualizer ready'}
"""Log lines that say a node listens (the nodes' READY constants; a test keeps them equal)."""
MODES = ('lockstep', 'realtime')
EXIT_SAFE_MODE = 3
"""The controller's exit status when it ended in the supervisor's safe mode (vsa_controller.node)."""
EXIT_DIVERGED = 4
"""The plant's exit status when it stopped because the arm left its URDF limits (vsa_plant_sim.node)."""
SAFE_MODE_LINE = re.compile(r'SAFE MODE at (t = [0-9.]+ s: [^;\n]*)')
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
PR_SET_PDEATHSIG = 1


@dataclass
class LaunchResult:
    """returncode: 0 all nodes ended cleanly, 1 a node failed or the run timed out, 3 the
    controller ended in the supervisor's safe mode, 130 interrupted by Ctrl-C (143 by SIGTERM);
    exit_codes per node (None: killed); log_dir; recording path (None without --record);
    wall_time [s]; message: what happened, in words; bag: the run's rosbag2 directory (None
    without --record)."""

    returncode: int
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    log_dir: Path | None = None
    recording: Path | None = None
    wall_time: float = 0.0
    message: str = ''
    bag: Path | None = None


def params_path(params: str | os.PathLike) -> Path:
    """A params file path, or a shipped name ('paper_case1' -> config/paper_case1.yaml)."""
    text = os.fspath(params)
    if Path(text).is_file():
        return Path(text).resolve()
    name = text if text.endswith(('.yaml', '.yml')) else f'{text}.yaml'
    try:
        return resolve(name if '/' in name else f'config/{name}')
    except FileNotFoundError:
        raise ValueError(f'params: {text!r} is neither a params file nor a shipped params name '
                         f'({" | ".join(shipped_params())})') from None


def _libc_prctl():
    try:
        return ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith('linux') else None
    except (OSError, AttributeError):
        return None


_PRCTL = _libc_prctl()  # resolved here: the child between fork and exec only calls it


def die_with_parent(signum: int = signal.SIGTERM):
    """A ``preexec_fn`` that makes the child get ``signum`` when the process starting it
    dies (Linux; elsewhere None: no such guarantee). A parent already gone by the time the
    child runs it (the race between fork and prctl) ends the child at once."""
    if _PRCTL is None:
        return None
    parent = os.getpid()

    def preexec() -> None:
        _PRCTL(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
        if os.getppid() != parent:
            os._exit(128 + int(signum))
    return preexec


LOOP_PRIORITY = 40
"""SCHED_FIFO priority of the plant and the controller in a realtime run (as ros2_control's
realtime_tools gives its control thread; the kernel's RT throttling keeps 5 % for the rest)."""
OBSERVER_NICE = 10
"""Nice value of the recorder and the visualizer in a realtime run: their keep-all reliable
readers buffer what they cannot take at once, so they may wait; the loop may not."""


def scheduling(node: str, realtime: bool):
    """What to ask of the scheduler for ``node`` (in the child, before exec): in a realtime
    run the loop's nodes run SCHED_FIFO and the observers at a lower priority; nothing in
    lockstep. Returns a function, or None. Refused (no privilege): silently the default."""
    if not realtime or not hasattr(os, 'sched_setscheduler'):
        return None
    if node in ('vsa_plant_sim', 'vsa_controller'):
        def fifo() -> None:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LOOP_PRIORITY))
            except OSError:
                pass
        return fifo

    def lower() -> None:
        try:
            os.nice(OBSERVER_NICE)
        except OSError:
            pass
    return lower


def _chain(*steps):
    steps = [f for f in steps if f is not None]
    if not steps:
        return None

    def preexec() -> None:
        for f in steps:
            f()
    return preexec


def _yaml_str(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


class Launch:
    """The node processes of one run. ``start()``, then ``wait()`` for the plant's end,
    ``stop()`` for the rest (also on ``with`` exit). Tests use it to talk to a live run."""

    def __init__(self, params: str | os.PathLike, mode: str | None = None, duration: float | None = None,
                 record: str | os.PathLike | None = None, gui: bool = False, domain_id: int | None = None,
                 output_dir: str | os.PathLike | None = None, ready_timeout: float = 60.0,
                 stop_timeout: float = 10.0, plant: bool = True, observers: int | None = None,
                 markers: bool = False, namespace: str | None = None, ros_args: list[str] | tuple = (),
                 priority: bool = True) -> None:
        if mode is not None and mode not in MODES:
            raise ValueError(f'mode: {mode!r} must be one of {", ".join(MODES)}')
        if duration is not None and not (duration > 0 and duration < float('inf')):
            raise ValueError(f'duration: {duration!r} must be > 0 sim seconds')
        self.params = params_path(params)
        self.mode, self.duration, self.gui, self.plant = mode, duration, gui, plant
        self.record = Path(record).resolve().with_suffix('.npz') if record else None
        self.bag = bag_path(self.record) if self.record else None
        self.markers = markers
        # subscribers besides the controller that the lockstep plant waits for (the recorder and
        # the visualizer each read joint_states and ground_truth; both read the controller's state)
        self.state_observers = int(bool(self.record)) + int(markers)
        self.observers = self.state_observers if observers is None else int(observers)
        stamp = time.strftime('%Y%m%d-%H%M%S')
        default_dir = (self.record.parent / f'{self.record.stem}_logs' if self.record
                       else Path.cwd() / 'vsa_runs' / f'{self.params.stem}_{stamp}')
        self.log_dir = Path(output_dir).resolve() if output_dir else default_dir
        self.domain_id, self.ready_timeout, self.stop_timeout = domain_id, ready_timeout, stop_timeout
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, object] = {}
        self.namespace = '/' + namespace.strip('/') if namespace and namespace.strip('/') else None
        self.priority = priority
        self.ros_args = list(ros_args)
        self._node_params = self.params     # the params file the nodes read (a namespaced copy, see start)

    def _realtime(self) -> bool:
        """Whether this run's plant is realtime (the mode given, else the params file's)."""
        if self.mode is not None:
            return self.mode == 'realtime'
        doc = yaml.safe_load(self.params.read_text()) or {}
        for key, body in doc.items():
            if str(key).rsplit('/', 1)[-1] == 'vsa_plant_sim' and isinstance(body, dict):
                return (body.get('ros__parameters') or {}).get('mode') == 'realtime'
        return False

    def _namespaced_params(self) -> Path:
        """A copy of the params file whose sections match the nodes in our namespace
        (``/**/vsa_plant_sim``: rcl matches a section by the node's fully qualified name)."""
        doc = yaml.safe_load(self.params.read_text()) or {}
        out = {f'/**/{str(k).rsplit("/", 1)[-1]}': v for k, v in doc.items()}
        self.log_dir.mkdir(parents=True, exist_ok=True)
        path = self.log_dir / f'{self.params.stem}_namespaced.yaml'
        path.write_text(yaml.safe_dump(out, sort_keys=False))
        return path
    def command(self, node: str) -> list[str]:
        """The command line of one node."""
        cmd = [sys.executable, '-m', MODULES[node], '--ros-args', '--params-file', str(self._node_params)]
        if self.namespace:   # the whole loop moves, its sim clock too (two simulated arms: two clocks)
            cmd += ['-r', f'__ns:={self.namespace}', '-r', f'/clock:={self.namespace}/clock']
        if node == 'vsa_controller' and self.state_observers:
            cmd += ['-p', f'wait_for_state_subscribers:={float(self.state_observers)!r}']
        if node == 'vsa_visualizer':
            cmd += ['-p', f'params_file:={_yaml_str(str(self.params))}']
        if node == 'vsa_controller' and self.mode is not None:
            cmd += ['-p', f'mode:={self.mode}']
        if node == 'vsa_plant_sim':
            if self.observers:
                cmd += ['-p', f'wait_for_observers:={float(self.observers)!r}']
            for name, value in (('mode', self.mode), ('duration', self.duration),
                                ('gui', 'true' if self.gui else None)):
                if value is not None:
                    cmd += ['-p', f'{name}:={float(value)!r}' if name == 'duration' else f'{name}:={value}']
        if node == 'vsa_recorder':
            cmd += ['-p', f'output:={_yaml_str(str(self.record))}', '-p', f'bag:={_yaml_str(str(self.bag))}',
                    '-p', f'scenario:={_yaml_str(self.params.stem)}',
                    '-p', f'params_file:={_yaml_str(str(self.params))}']
        return cmd + self.ros_args

    def _env(self) -> dict[str, str]:
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(PACKAGE_ROOT), env.get('PYTHONPATH')]))
        if self.domain_id is not None:
            env['ROS_DOMAIN_ID'] = str(int(self.domain_id))
        return env

    def _spawn(self, node: str) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f'{node}.log', 'w')
        self._logs[node] = log
        self.procs[node] = subprocess.Popen(self.command(node), stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, env=self._env(), start_new_session=True,
                                            preexec_fn=_chain(die_with_parent(signal.SIGTERM),
                                                              scheduling(node, self._realtime() and self.priority)))

    def log(self, node: str) -> str:
        """The node's output so far."""
        path = self.log_dir / f'{node}.log'
        return path.read_text(errors='replace') if path.exists() else ''

    def _wait_active(self, node: str) -> None:
        """Wait until the managed node ``node`` reports the lifecycle state 'active' (asked
        through its ``~/get_state`` service, as `ros2 lifecycle get` does); RuntimeError when
        it exits first or ready_timeout passes."""
        import rclpy
        from lifecycle_msgs.srv import GetState
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        ctx = rclpy.Context()
        domain = self.domain_id if self.domain_id is not None else None
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        probe = rclpy.create_node('vsa_launch_lifecycle_probe', context=ctx)
        client = probe.create_client(GetState, f'{self.namespace or ""}/{node}/get_state')
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(probe)
        end = time.monotonic() + self.ready_timeout
        try:
            while True:
                if self.procs[node].poll() is not None:
                    raise RuntimeError(f'{node} exited with {self.procs[node].returncode} before it was active; '
                                       f'see {self.log_dir / (node + ".log")}')
                if time.monotonic() > end:
                    raise RuntimeError(f'{node} not active within {self.ready_timeout} s; see {self.log_dir}')
                if client.wait_for_service(timeout_sec=0.1):
                    future = client.call_async(GetState.Request())
                    deadline = time.monotonic() + 2.0
                    while not future.done() and time.monotonic() < deadline:
                        executor.spin_once(timeout_sec=0.05)
                    if future.done() and future.result() is not None and \
                            future.result().current_state.label == 'active':
                        return
                    time.sleep(0.05)
        finally:
            executor.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)

    def _wait_ready(self, nodes: list[str], marker: str | None = None) -> None:
        end = time.monotonic() + self.ready_timeout
        waiting = list(nodes)
        while waiting:
            for node in list(waiting):
                if (marker or READY[node]) in self.log(node):
                    waiting.remove(node)
                elif self.procs[node].poll() is not None:
                    raise RuntimeError(f'{node} exited with {self.procs[node].returncode} before it was ready; '
                                       f'see {self.log_dir / (node + ".log")}')
            if waiting and time.monotonic() > end:
                raise RuntimeError(f'{waiting} not ready within {self.ready_timeout} s; see {self.log_dir}')
            time.sleep(0.05)

    def start(self) -> None:
        """Start the nodes in the order of the module docstring (``plant=False``: not the plant)."""
        if self.namespace:
            self._node_params = self._namespaced_params()
        try:
            if self.record and self.plant:
                self.start_plant()
                self._spawn('vsa_recorder')
                self._wait_ready(['vsa_recorder'], READY['vsa_recorder_plant'])
            elif self.record:
                self._spawn('vsa_recorder')
                self._wait_ready(['vsa_recorder'])
            if self.markers:
                self._spawn('vsa_visualizer')
                self._wait_ready(['vsa_visualizer'])
            self._spawn('vsa_controller')
            self._wait_active('vsa_controller')
            if self.plant:
                self.start_plant()
        except BaseException:
            self.stop()
            raise

    def start_plant(self) -> None:
        """Start the plant (done by start() unless ``plant=False``: then the caller picks the moment)."""
        if 'vsa_plant_sim' not in self.procs:
            self._spawn('vsa_plant_sim')

    def failed(self) -> list[str]:
        """Nodes that have already exited, other than a plant that ended with 0."""
        return [n for n, p in self.procs.items()
                if p.poll() is not None and not (n == 'vsa_plant_sim' and p.returncode == 0)]

    def signal_all(self, signum: int = signal.SIGINT) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signum)

    def stop(self) -> dict[str, int | None]:
        """SIGINT every running node, wait up to stop_timeout, SIGKILL the rest; exit codes
        (None = had to be killed). The loop's nodes first, the recorder once they have exited
        (it reads and acknowledges their last samples while they shut down)."""
        end = time.monotonic() + self.stop_timeout
        codes: dict[str, int | None] = {}
        loop = [n for n in self.procs if n in ('vsa_plant_sim', 'vsa_controller')]
        for group in (loop, [n for n in self.procs if n not in loop]):
            codes.update(self._stop_nodes(group, end))
        for log in self._logs.values():
            log.close()
        return {n: codes[n] for n in self.procs}

    def _stop_nodes(self, nodes: list[str], end: float) -> dict[str, int | None]:
        for node in nodes:
            if self.procs[node].poll() is None:
                self.procs[node].send_signal(signal.SIGINT)
        codes: dict[str, int | None] = {}
        for node in nodes:
            p = self.procs[node]
            try:
                codes[node] = p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                codes[node] = None
        return codes

    def __enter__(self) -> Launch:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def run(params: str | os.PathLike = 'paper_case1', mode: str | None = None, duration: float | None = None,
        record: str | os.PathLike | None = None, gui: bool = False, domain_id: int | None = None,
        output_dir: str | os.PathLike | None = None, timeout: float | None = None,
        markers: bool = False, namespace: str | None = None, ros_args: list[str] | tuple = (),
        plant: bool = True) -> LaunchResult:
    """Run one scenario through the nodes until the plant ends (``duration`` sim s), a node
    fails, ``timeout`` wall seconds pass or Ctrl-C; returns what happened (never raises for
    a failed node). ``mode``/``duration``/``gui`` override the plant's params-file values."""
    t0 = time.monotonic()
    launch = Launch(params, mode, duration, record, gui, domain_id, output_dir, markers=markers,
                    namespace=namespace, ros_args=ros_args, plant=plant)
    interrupted: list[int] = []
    # Ctrl-C and SIGTERM (a supervisor, `timeout`) both stop the nodes: they run in their own
    # sessions and would otherwise outlive the launcher
    previous = {s: signal.signal(s, lambda signum, _: interrupted.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            launch.start()
        except RuntimeError as err:
            return LaunchResult(1, {}, launch.log_dir, None, time.monotonic() - t0, str(err))
        plant = launch.procs.get('vsa_plant_sim')     # (None: the controller runs against an external plant)
        why = ''
        while not why:
            if interrupted:
                why = f'interrupted ({signal.Signals(interrupted[0]).name}): nodes stopped'
            elif plant is not None and plant.poll() is not None:
                why = f'plant ended with {plant.returncode}'
            elif launch.failed():
                why = f'{launch.failed()} exited early'
            elif timeout is not None and time.monotonic() - t0 > timeout:
                why = f'timeout: {timeout} s wall passed'
            else:
                time.sleep(0.05)
        codes = launch.stop()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    bad = {n: c for n, c in codes.items() if c != 0}
    timed_out = why.startswith('timeout') and plant is not None      # (without a plant the timeout is the end)
    rc = 128 + interrupted[0] if interrupted else (1 if bad or timed_out else 0)
    trips = SAFE_MODE_LINE.findall(launch.log('vsa_controller'))
    if trips:
        why += f'; the supervisor tripped {len(trips)} time(s), first at {trips[0]}'
    if codes.get('vsa_plant_sim') == EXIT_DIVERGED:
        why += '; the loop DIVERGED: the plant stopped when the arm left its URDF limits'
    if not interrupted and codes.get('vsa_controller') == EXIT_SAFE_MODE:
        rc = EXIT_SAFE_MODE
        why += '; the controller ENDED IN SAFE MODE'
    if bad:
        why += '; failed: ' + ', '.join(f'{n} ({"killed" if c is None else c})' for n, c in bad.items())
    recording = launch.record if launch.record and launch.record.exists() else None
    bag = launch.bag if launch.bag and (launch.bag / 'metadata.yaml').exists() else None
    return LaunchResult(rc, codes, launch.log_dir, recording, time.monotonic() - t0, why, bag)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='vsa_launch', description=__doc__.split('\n\n')[0])
    ap.add_argument('--params', default='paper_case1',
                    help=f'params file, or a shipped name: {" | ".join(shipped_params())} (default paper_case1)')
    ap.add_argument('--mode', choices=MODES, help="plant loop (default: the params file's)")
    ap.add_argument('--duration', type=float, help='simulated seconds, then stop (default: run until Ctrl-C)')
    ap.add_argument('--gui', action='store_true', help='show the PyBullet GUI')
    ap.add_argument('--record', type=Path, metavar='PATH', help='record the run: the bag PATH_bag/ (rosbag2, MCAP) '
                    'and the per-step table PATH (.npz and .csv) derived from it')
    ap.add_argument('--markers', action='store_true', help='also start vsa_visualizer: robot_description and '
                    'RViz markers on vsa_visualizer/markers (frame world)')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID for the nodes (default: inherited)')
    ap.add_argument('--output-dir', type=Path, help='where the node logs go (default: beside the recording, '
                    'else ./vsa_runs/<params>_<time>)')
    ap.add_argument('--timeout', type=float, help='give up after this many wall seconds')
    ap.add_argument('--namespace', help='run the whole loop under this namespace (e.g. arm1: /arm1/joint_states, '
                    '/arm1/clock, ...), so several loops share one ROS graph')
    ap.add_argument('--no-plant', action='store_true', help='start only the controller (and recorder/visualizer) '
                    'against an external plant or robot driver; the run ends with Ctrl-C or --timeout')
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    ap.epilog = 'Anything after --ros-args goes to every node unchanged (e.g. --ros-args -p K_s:=[50,50]).'
    a = ap.parse_args(argv[:len(argv) - len(ros_args)])
    try:
        res = run(a.params, a.mode, a.duration, a.record, a.gui, a.domain_id, a.output_dir, a.timeout, a.markers,
                  a.namespace, ros_args[1:], not a.no_plant)
    except ValueError as err:  # a bad argument value: one line, no traceback
        print(f'vsa_launch: error: {err}', file=sys.stderr)
        return 2
    print(f'vsa_launch: {res.message} after {res.wall_time:.1f} s wall; exit codes {res.exit_codes}')
    print(f'vsa_launch: logs in {res.log_dir}')
    if a.record:
        print(f'vsa_launch: recording {res.recording or "NOT written (see the vsa_recorder log)"}')
        print(f'vsa_launch: bag {res.bag or "NOT written (see the vsa_recorder log)"}')
    return res.returncode if res.recording or not a.record or res.returncode else 1


if __name__ == '__main__':
    sys.exit(main())
