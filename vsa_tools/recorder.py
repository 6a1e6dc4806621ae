"""Recorder node: every topic of the loop into a rosbag2 bag (MCAP), then the per-step table.

Subscribes, before their publishers exist, the loop's topics (:data:`vsa_tools.bag.LOOP_TOPICS`,
names relative to the recorder's namespace, like the loop's; ``topics`` parameter adds more,
their types taken from the graph once a publisher appears) and, as they appear in the graph,
every other topic the loop's nodes publish in that namespace. Messages are taken raw (the CDR
bytes as they came over DDS) and written unchanged with their receive time: nothing is
deserialized while the loop runs. Reliable, keep-all readers: a reader never drops a sample
it got. SIGINT/SIGTERM stop spinning only after the queues are drained; then the bag is
closed and :func:`vsa_tools.bag.recording_from_bag` derives the per-step table from it
(``output`` parameter, .npz + .csv). The parent process going away (a launcher killed with
SIGKILL: the launcher also asks the kernel for a SIGTERM then) stops it the same way.

Parameters: ``output`` (the table, '' for none), ``bag`` (the bag directory; default
``<output stem>_bag`` beside it, a temporary directory without either; an existing bag there
is replaced), ``scenario`` and ``params_file`` (stored in the bag's metadata), ``topics``
(more topic names to record, separated by spaces or commas; their types come from the graph).
"""
from __future__ import annotations

import importlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node, NodeNameNonExistentError
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from vsa_shared.cli import print_help_and_exit_if_asked
from vsa_shared.ros_loop import LeanLoop
from vsa_shared.signals import StopFlag

from .bag import LOOP_NODES, LOOP_TOPICS, BagWriter, bag_path, qos_of, recording_from_bag
from .recording import Recording

NODE_NAME = 'vsa_recorder'
READY = 'vsa_recorder ready'
HEARS_PLANT = 'vsa_recorder hears the plant'
"""Logged once the plant's joint_states and ground_truth writers are matched (the launcher
starts the controller, and with it the loop, only then: DDS discovery packets lost in the
burst of a running loop can delay a match by seconds)."""
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
"""Every reader: reliable, and keep-all on the reader's side, so what reached the recorder
stays queued until it is written, however long the process was descheduled."""
DEFAULT_OFFERED = qos_of('keep_last', 100, 'reliable', 'volatile')
"""Offered QoS stored for a topic whose publisher was not known when it was subscribed (the
loop's writers: reliable, depth 100)."""
DISCOVERY_PERIOD = 0.25
"""[s] between graph scans for the loop's topics."""
DRAIN_IDLE = 0.3
"""Seconds without a message after which the queues count as drained at shutdown."""
DRAIN_MAX = 5.0
IGNORED = ('/rosout', '/parameter_events')


def message_class(msgtype: str) -> type:
    """The Python class of a ROS 2 type name ('pkg/msg/Name' or 'pkg/Name'); ValueError if absent."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ValueError(f'msgtype: {msgtype!r} is not pkg/msg/Name')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'msgtype: {msgtype!r} is not importable here') from None


def _stamp(data: bytes) -> tuple[int, int]:
    """header.stamp (sec, nanosec) of a CDR message that starts with a std_msgs/Header (after the
    4-byte encapsulation header; little-endian)."""
    return int.from_bytes(data[4:8], 'little', signed=True), int.from_bytes(data[8:12], 'little')


class RecorderNode(Node):
    """Records the loop's topics into a bag; :meth:`recording` closes it and builds the table."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.output = self.declare_parameter('output', '').value
        self.scenario = self.declare_parameter('scenario', '').value
        self.params_file = self.declare_parameter('params_file', '').value
        bag = self.declare_parameter('bag', '').value
        extra = str(self.declare_parameter('topics', '').value).replace(',', ' ').split()
        if bag:
            self.bag_path = Path(bag)
        elif self.output:
            self.bag_path = bag_path(self.output)
        else:
            self.bag_path = Path(tempfile.mkdtemp(prefix='vsa_bag_')) / 'bag'
        if (self.bag_path / 'metadata.yaml').exists() or any(self.bag_path.glob('*.mcap')):
            shutil.rmtree(self.bag_path)   # a previous run's bag at the same place
        self.namespace = self.get_namespace()
        self.bag = BagWriter(self.bag_path, {'scenario': self.scenario, 'params_file': self.params_file,
                                             'namespace': self.namespace, 'recorder': NODE_NAME})
        self.last_message = time.monotonic()
        self.state_stamps: set[tuple[int, int]] = set()
        """Stamps of the controller states received so far (a live progress view)."""
        self._subs: dict[str, Any] = {}
        self.hot_subscriptions: list[Any] = []      # (the loop's: every recorded topic)
        self._wanted = {self.resolve_topic_name(n): t for n, t in LOOP_TOPICS}
        self._wanted.update({self.resolve_topic_name(n): '' for n in extra
                             if self.resolve_topic_name(n) not in self._wanted})
        self._state_topic = self.resolve_topic_name('vsa_controller/state')
        self._plant_topics = [self.resolve_topic_name(n) for n in ('joint_states', 'vsa_plant_sim/ground_truth')]
        self._discover()
        self._discovery = self.create_timer(DISCOVERY_PERIOD, self._discover)
        self._plant_timer = self.create_timer(0.02, self._check_plant)
        self.get_logger().info(f'{READY}: recording {len(self._subs)} topics to {self.bag_path}'
                               + (f' and {self.output}' if self.output else ''))

    # --- topics ---------------------------------------------------------------------
    def _graph_types(self) -> dict[str, str]:
        types = {name: kinds[0] for name, kinds in self.get_topic_names_and_types() if len(kinds) == 1}
        for node in LOOP_NODES:
            try:
                published = self.get_publisher_names_and_types_by_node(node, self.namespace)
            except NodeNameNonExistentError:   # not (yet) in the graph
                continue
            for name, kinds in published:
                if len(kinds) == 1 and name not in IGNORED and not name.endswith('/_action/status'):
                    self._wanted.setdefault(name, kinds[0])
        return types

    def _discover(self) -> None:
        types = self._graph_types()
        for topic, msgtype in self._wanted.items():
            if topic in self._subs:
                continue
            graph_type = types.get(topic, '')
            if msgtype and graph_type and graph_type != msgtype:
                self.get_logger().error(f'{topic} has type {graph_type} in the graph, expected {msgtype}: '
                                        'not recorded', throttle_duration_sec=5.0)
                continue
            if msgtype or graph_type:
                self._subscribe(topic, msgtype or graph_type)

    def _offered(self, topic: str) -> list:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return [DEFAULT_OFFERED]
        out = []
        for info in infos:
            q = info.qos_profile
            history = 'keep_all' if q.history == HistoryPolicy.KEEP_ALL else 'keep_last'
            reliability = 'best_effort' if q.reliability == ReliabilityPolicy.BEST_EFFORT else 'reliable'
            durability = 'transient_local' if q.durability == DurabilityPolicy.TRANSIENT_LOCAL else 'volatile'
            out.append(qos_of(history, max(1, int(q.depth)), reliability, durability))
        return out

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            cls = message_class(msgtype)
            self.bag.add(topic, msgtype, self._offered(topic))
        except ValueError as err:
            self.get_logger().error(f'{topic} not recorded: {err}')
            self._subs[topic] = None
            return
        on_state = topic == self._state_topic

        def callback(data: bytes) -> None:
            self.last_message = time.monotonic()
            self.bag.write(topic, time.time_ns(), data)
            if on_state:
                self.state_stamps.add(_stamp(data))
        self._subs[topic] = self.create_subscription(cls, topic, callback, QOS, raw=True)
        self.hot_subscriptions.append(self._subs[topic])

    def _check_plant(self) -> None:
        # matched on OUR readers' side (a graph query only says the writer is known; samples
        # reach a reader only once it has matched the writer itself)
        subs = [self._subs.get(t) for t in self._plant_topics]
        if all(s is not None and s.get_publisher_count() for s in subs):
            self._plant_timer.cancel()
            self.get_logger().info(HEARS_PLANT)

    @property
    def rows(self) -> int:
        """Controller states so far (rows of the table)."""
        return len(self.state_stamps)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self.bag.counts)

    def close_bag(self) -> Path:
        """Stop recording and close the bag (idempotent); its path."""
        if self.bag is not None:
            self.hot_subscriptions.clear()
            for sub in self._subs.values():
                if sub is not None:
                    self.destroy_subscription(sub)
            self._subs = {t: None for t in self._subs}
            self._discovery.cancel()
            self.bag.close()
            self.bag = None
        return self.bag_path

    def recording(self) -> Recording:
        """Close the bag and derive the per-step table from it (ValueError if no step)."""
        return recording_from_bag(self.close_bag(), self.namespace)

    def save(self, path: str | Path | None = None) -> Path:
        """Write the table to ``path`` (default: the ``output`` parameter)."""
        target = path or self.output
        if not target:
            raise ValueError('output: no path to write the recording to')
        rec = self.recording()
        rec.meta.update(scenario=self.scenario, params_file=self.params_file)
        return rec.save(target)

    def destroy_node(self) -> None:
        if self.bag is not None:
            self.close_bag()
        super().destroy_node()


def drain(loop: LeanLoop | SingleThreadedExecutor, node: RecorderNode, idle: float = DRAIN_IDLE,
          limit: float = DRAIN_MAX) -> None:
    """Spin until no message came for ``idle`` seconds (at most ``limit`` seconds)."""
    end = time.monotonic() + limit
    node.last_message = time.monotonic()
    while time.monotonic() < end and time.monotonic() - node.last_message < idle:
        loop.spin_once(0.05)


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
            # the recorded topics are taken straight from their own wait set (rclpy's executor
            # rebuilds one of every entity per message: at 1 kHz it fell behind and lost rows)
            loop = LeanLoop(executor, node.hot_subscriptions, quiet_gc=False)
            while not stop and rclpy.ok() and os.getppid() == parent:   # an orphan writes and ends
                loop.spin_once(0.1)
            drain(loop, node)
        counts = node.counts
        bag = node.close_bag()
        node.get_logger().info(f'bag {bag}: ' + ', '.join(f'{t} {c}' for t, c in counts.items()))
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
