"""Recorder node: one :class:`~vsa_tools.recording.Recording` row per control step of a ROS run.

Rows are keyed by stamp. The controller's ``/vsa_controller/state`` (the stamp of the joint
state it answered) gives what the controller measured, used and commanded (q, q', f_n,
tau, e_p, e_f, s, delta_r, beta_hat as used in the step, flags; docs/topics.md), and
``/vsa_plant_sim/ground_truth`` (same stamp) the truth_* series, so a row holds the same
values as the fast runner's row k. ``/joint_states``, ``/effort_controller/commands`` and
``/vsa_controller/errors`` are counted (``meta``): joint states the controller never
answered, commands received, commands that differ from the state's tau. Reliable QoS,
deep queues; SIGINT/SIGTERM, or the parent process going away (a launcher killed with
SIGKILL: the launcher also asks the kernel for a SIGTERM then), stop spinning; the queues are
drained, then the recording is written (``output`` parameter, .npz + .csv).
"""
from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vsa_shared.cli import print_help_and_exit_if_asked
from vsa_shared.signals import StopFlag

from .recording import Recording, RecordingBuilder

NODE_NAME = 'vsa_recorder'
READY = 'vsa_recorder ready'
HEARS_PLANT = 'vsa_recorder hears the plant'
"""Logged once the plant's joint_states and ground_truth writers are matched (the launcher
starts the controller, and with it the loop, only then: DDS discovery packets lost in the
burst of a running loop can delay a match by seconds)."""
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
TRUTH = ('r_f', 'r_p', 'f_n', 'f_t', 'phi')
OPTIONAL_TRUTH = ('cmd_delay',)
"""Ground-truth names recorded when the plant publishes them (NaN otherwise)."""
#: Recording series taken from the controller's state topic: (series, state-name prefix).
FROM_STATE = ('q', 'qd', 'f_n', 'tau', 'e_p', 'e_f', 's', 'delta_r', 'beta_hat')
FLAGS = ('saturated', 'contact_lost', 'wrench_stale')
OPTIONAL_STATE = ('hold', 'fault', 'compute_time', 'dropped_states', 'delay_estimate', 'safe_mode')
"""Scalar state names recorded when the controller publishes them (NaN otherwise)."""
DRAIN_IDLE = 0.3
"""Seconds without a message after which the queues count as drained at shutdown."""
DRAIN_MAX = 5.0


def _key(msg: Any) -> tuple[int, int]:
    return int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)


def _columns(names: list[str], prefix: str) -> list[int]:
    """Indices of 'prefix0', 'prefix1', ... (in index order) in ``names``."""
    pat = re.compile(re.escape(prefix) + r'(\d+)$')
    found = sorted((int(m.group(1)), i) for i, n in enumerate(names) if (m := pat.match(n)))
    return [i for _, i in found]


class RecorderNode(Node):
    """Collects the topics of a run; :meth:`recording` builds the Recording."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.output = self.declare_parameter('output', '').value
        self.scenario = self.declare_parameter('scenario', '').value
        self.params_file = self.declare_parameter('params_file', '').value
        self._state: dict[tuple[int, int], np.ndarray] = {}
        self._truth: dict[tuple[int, int], np.ndarray] = {}
        self._joint_stamps: set[tuple[int, int]] = set()
        self._state_names: list[str] | None = None
        self._truth_idx: list[int] | None = None
        self._commands: list[np.ndarray] = []
        self.errors_received = 0
        self.last_message = time.monotonic()
        topics = (('/joint_states', JointState, self._on_joint_state),
                  ('/effort_controller/commands', Float64MultiArray, self._on_command),
                  ('/vsa_controller/errors', JointState, self._on_errors),
                  ('/vsa_controller/state', JointState, self._on_state),
                  ('/vsa_plant_sim/ground_truth', JointState, self._on_truth))
        self._subs = {topic: self.create_subscription(kind, topic, cb, QOS) for topic, kind, cb in topics}
        self._plant_timer = self.create_timer(0.02, self._check_plant)
        self.get_logger().info(f'{READY}: recording to {self.output or "(memory)"}')

    def _check_plant(self) -> None:
        # matched on OUR readers' side (a graph query only says the writer is known; samples
        # reach a reader only once it has matched the writer itself)
        if all(self._subs[t].get_publisher_count() for t in ('/joint_states', '/vsa_plant_sim/ground_truth')):
            self._plant_timer.cancel()
            self.get_logger().info(HEARS_PLANT)

    def _touch(self) -> None:
        self.last_message = time.monotonic()

    def _on_joint_state(self, msg: JointState) -> None:
        self._touch()
        self._joint_stamps.add(_key(msg))

    def _on_command(self, msg: Float64MultiArray) -> None:
        self._touch()
        self._commands.append(np.asarray(msg.data, dtype=float))

    def _on_errors(self, _msg: JointState) -> None:
        self._touch()
        self.errors_received += 1

    def _on_state(self, msg: JointState) -> None:
        self._touch()
        if self._state_names is None:
            self._state_names = list(msg.name)
        elif list(msg.name) != self._state_names:
            self.get_logger().error(f'state layout changed to {list(msg.name)}; message dropped')
            return
        self._state[_key(msg)] = np.asarray(msg.position, dtype=float)

    def _on_truth(self, msg: JointState) -> None:
        self._touch()
        names = list(msg.name)
        if self._truth_idx is None:
            missing = [n for n in TRUTH if n not in names]
            if missing:
                self.get_logger().error(f'ground truth lacks {missing} (has {names}); message dropped')
                return
            self._truth_idx = [names.index(n) if n in names else -1 for n in TRUTH + OPTIONAL_TRUTH]
        values = np.append(np.asarray(msg.position, dtype=float), np.nan)   # index -1: NaN
        self._truth[_key(msg)] = values[self._truth_idx]

    @property
    def rows(self) -> int:
        """Rows so far (controller states)."""
        return len(self._state)

    def recording(self) -> Recording:
        """One row per controller state, in stamp order; truth_* are NaN where the plant's ground
        truth for that stamp never came (counted in meta 'rows_without_truth'). ValueError if no row."""
        names = self._state_names or []
        stamps = sorted(self._state)
        if not stamps:
            raise ValueError(f'recording: no step (state messages 0, ground truth messages {len(self._truth)})')
        no_truth = np.full(len(TRUTH + OPTIONAL_TRUTH), np.nan)
        cols = {s: _columns(names, s) for s in FROM_STATE}
        flags = {f: names.index(f) for f in FLAGS}
        extra = {f: names.index(f) for f in OPTIONAL_STATE if f in names}
        taus = np.array([self._state[k][cols['tau']] for k in sorted(self._state)])
        cmds = self._commands
        same = min(len(cmds), len(taus))
        mismatched = int(sum(not np.array_equal(c, t) for c, t in zip(cmds[:same], taus[:same])))
        b = RecordingBuilder({
            'scenario': self.scenario, 'mode': 'ros', 'params_file': self.params_file,
            'state_messages': len(self._state), 'truth_messages': len(self._truth),
            'joint_states': len(self._joint_stamps), 'commands': len(cmds), 'errors_messages': self.errors_received,
            'unanswered_joint_states': len(self._joint_stamps - self._state.keys()),
            'commands_differing_from_state_tau': mismatched,
            'rows_without_truth': len(self._state.keys() - self._truth.keys())})
        for k in stamps:
            v, tr = self._state[k], self._truth.get(k, no_truth)
            b.append(t=k[0] + 1e-9 * k[1], **{s: v[c] for s, c in cols.items()},
                     **{f: v[i] for f, i in flags.items()}, **{f: v[i] for f, i in extra.items()},
                     **{f'truth_{n}': tr[i] for i, n in enumerate(TRUTH + OPTIONAL_TRUTH)})
        rec = b.build()
        rec.check()
        return rec

    def save(self, path: str | Path | None = None) -> Path:
        """Write the recording to ``path`` (default: the ``output`` parameter)."""
        target = path or self.output
        if not target:
            raise ValueError('output: no path to write the recording to')
        return self.recording().save(target)


def drain(executor: SingleThreadedExecutor, node: RecorderNode, idle: float = DRAIN_IDLE,
          limit: float = DRAIN_MAX) -> None:
    """Spin until no message came for ``idle`` seconds (at most ``limit`` seconds)."""
    end = time.monotonic() + limit
    node.last_message = time.monotonic()
    while time.monotonic() < end and time.monotonic() - node.last_message < idle:
        executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> int:
    """Entry point (``python -m vsa_tools.recorder --ros-args -p output:=run.npz``)."""
    print_help_and_exit_if_asked(sys.argv[1:] if args is None else args, NODE_NAME, __doc__,
                                 'output (recording path), scenario, params_file')
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node, code = None, 0
    executor = SingleThreadedExecutor()
    try:
        with StopFlag() as stop:   # SIGINT / SIGTERM end the loop, then the queues are drained
            parent = os.getppid()
            node = RecorderNode()
            executor.add_node(node)
            while not stop and rclpy.ok() and os.getppid() == parent:   # an orphan writes and ends
                executor.spin_once(timeout_sec=0.1)
            drain(executor, node)
        if node.output:
            path = node.save()
            node.get_logger().info(f'{node.rows} steps recorded to {path} (and {path.with_suffix(".csv").name})')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as err:
        print(f'[{NODE_NAME}] {err}', file=sys.stderr)
        code = 1
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
