"""A run as a rosbag2 bag (MCAP storage), and the per-step table derived from it.

The recorder (:mod:`vsa_tools.recorder`) writes every topic of the loop as serialized CDR,
unchanged, into a rosbag2 bag with MCAP storage through ``rosbags``, so ``ros2 bag play``,
PlotJuggler and Foxglove open a run, and :func:`recording_from_bag` is the ONE function that
turns a bag into the :class:`~vsa_tools.recording.Recording` table (.npz/.csv) the report
reads. No rclpy here: a bag can be read on a machine without ROS.

Topics of the loop (names relative to the loop's namespace, as the nodes use them;
docs/topics.md):

    /clock                              rosgraph_msgs/Clock          the plant's simulated time
    joint_states                        sensor_msgs/JointState       q, q', applied effort
    ft_sensor/wrench                    geometry_msgs/WrenchStamped  force on the surface
    vsa_plant_sim/ground_truth          sensor_msgs/JointState       plant truth, by name
    effort_controller/commands          std_msgs/Float64MultiArray   tau (ros2_control)
    effort_controller/commands_stamped  sensor_msgs/JointState       tau, stamp of the state answered
    vsa_controller/errors               sensor_msgs/JointState       e_p, e_f
    vsa_controller/state                sensor_msgs/JointState       one step's values, by name
    /diagnostics                        diagnostic_msgs/DiagnosticArray
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from .recording import Recording, RecordingBuilder

LOOP_TOPICS: tuple[tuple[str, str], ...] = (
    ('/clock', 'rosgraph_msgs/msg/Clock'),
    ('joint_states', 'sensor_msgs/msg/JointState'),
    ('ft_sensor/wrench', 'geometry_msgs/msg/WrenchStamped'),
    ('vsa_plant_sim/ground_truth', 'sensor_msgs/msg/JointState'),
    ('effort_controller/commands', 'std_msgs/msg/Float64MultiArray'),
    ('effort_controller/commands_stamped', 'sensor_msgs/msg/JointState'),
    ('vsa_controller/errors', 'sensor_msgs/msg/JointState'),
    ('vsa_controller/state', 'sensor_msgs/msg/JointState'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
)
"""(name, ROS 2 type) of every loop topic the recorder subscribes from the start, before
their publishers exist (the controller starts after the recorder)."""
LOOP_NODES = ('vsa_plant_sim', 'vsa_controller')
"""Nodes whose other published topics (found in the graph) are recorded too."""
TRUTH = ('r_f', 'r_p', 'f_n', 'f_t', 'phi')
"""Ground-truth names that become the truth_* series (r_f, r_p [m], f_n, f_t [N], phi [rad])."""
OPTIONAL_TRUTH = ('cmd_delay',)
"""Ground-truth names taken when the plant publishes them (NaN otherwise): the delay of the applied command."""
FROM_STATE = ('q', 'qd', 'f_n', 'tau', 'e_p', 'e_f', 's', 'delta_r', 'beta_hat')
"""Recording series taken from the controller's state topic ('q0', 'q1', ... in its names)."""
FLAGS = ('saturated', 'contact_lost', 'wrench_stale')
OPTIONAL_STATE = ('hold', 'fault', 'compute_time', 'dropped_states', 'delay_estimate', 'safe_mode')
"""Scalar state names taken when the controller publishes them."""
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""ROS 2 Jazzy message definitions: the bag's schemas, and the reader's deserializer."""


def bag_path(output: str | Path) -> Path:
    """The bag directory beside a recording: ``runs/case1.npz`` -> ``runs/case1_bag``."""
    p = Path(output)
    return p.with_name(p.with_suffix('').name + '_bag')


def qos_of(history: str, depth: int, reliability: str, durability: str) -> Qos:
    """A rosbags QoS record (the bag's offered_qos_profiles, which ``ros2 bag play`` reuses).
    history 'keep_last' | 'keep_all', reliability 'reliable' | 'best_effort',
    durability 'volatile' | 'transient_local'."""
    try:
        return Qos(QosHistory[history.upper()], int(depth), QosReliability[reliability.upper()],
                   QosDurability[durability.upper()], QosTime(0, 0), QosTime(0, 0),
                   QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    except KeyError as err:
        raise ValueError(f'qos: unknown policy value {err} in {(history, reliability, durability)!r}') from None


class BagWriter:
    """A rosbag2 bag (MCAP) open for serialized messages; topics may be added while writing.

    ``add(topic, msgtype, qos)`` once per topic, ``write(topic, t_ns, data)`` with the CDR bytes
    as received (t_ns: receive time [ns], as ``ros2 bag record`` stores), ``close()`` writes
    metadata.yaml (custom_data: ``meta``, text values, which ``ros2 bag info`` shows)."""

    def __init__(self, path: str | Path, meta: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        for key, value in (meta or {}).items():
            self._writer.set_custom_data(key, str(value))
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def add(self, topic: str, msgtype: str, qos: Iterable[Qos] = ()) -> None:
        """Register ``topic`` of type ``msgtype`` ('pkg/msg/Name', a Jazzy type); ValueError for a
        type without a definition here, or a second type on one topic."""
        if topic in self._conns:
            if self._conns[topic].msgtype != msgtype:
                raise ValueError(f'topic: {topic!r} is already recorded as {self._conns[topic].msgtype}, not {msgtype}')
            return
        if msgtype not in TYPESTORE.types:
            raise ValueError(f'msgtype: {msgtype!r} of {topic!r} has no ROS 2 Jazzy definition in rosbags')
        self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE,
                                                         offered_qos_profiles=list(qos))
        self.counts[topic] = 0

    def __contains__(self, topic: str) -> bool:
        return topic in self._conns

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(self._conns[topic], int(t_ns), data)
        self.counts[topic] += 1

    def close(self) -> Path:
        self._writer.close()
        return self.path


def _key(msg: Any) -> tuple[int, int]:
    return int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)


def _columns(names: list[str], prefix: str) -> list[int]:
    """Indices of 'prefix0', 'prefix1', ... (in index order) in ``names``."""
    pat = re.compile(re.escape(prefix) + r'(\d+)$')
    found = sorted((int(m.group(1)), i) for i, n in enumerate(names) if (m := pat.match(n)))
    return [i for _, i in found]


def _resolve(namespace: str, name: str) -> str:
    if name.startswith('/'):
        return name
    return f'{namespace.rstrip("/")}/{name}'


def read_topics(path: str | Path, topics: Iterable[str]) -> dict[str, list[Any]]:
    """Deserialized messages of ``topics`` (full names) in the bag at ``path``, in bag order."""
    wanted = set(topics)
    out: dict[str, list[Any]] = {t: [] for t in wanted}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _t, raw in reader.messages(connections=conns):
            out[conn.topic].append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
    return out


def bag_meta(path: str | Path) -> dict[str, str]:
    """The recorder's meta: the bag's metadata.yaml ``custom_data`` (rosbag2 >= Iron)."""
    doc = yaml.safe_load((Path(path) / 'metadata.yaml').read_text())
    return dict(doc['rosbag2_bagfile_information'].get('custom_data') or {})


def recording_from_bag(path: str | Path, namespace: str | None = None) -> Recording:
    """The per-step table of a recorded run: one row per controller state (``vsa_controller/state``,
    keyed by the stamp of the joint state it answered), in stamp order, with the plant's ground
    truth of the same stamp as truth_* (NaN where it is missing, counted in meta
    'rows_without_truth'). ``namespace``: the loop's (default: the one the recorder stored).

    meta counts what else the bag holds: joint states the controller never answered, commands,
    commands differing from the state's tau (the stamped command of the same stamp where it was
    recorded, else the n-th command against the n-th state), errors messages.
    ValueError if the bag has no controller state."""
    meta = bag_meta(path)
    ns = namespace if namespace is not None else meta.get('namespace', '/')
    name = {short: _resolve(ns, short) for short, _ in LOOP_TOPICS}
    msgs = read_topics(path, name.values())
    states, truths = msgs[name['vsa_controller/state']], msgs[name['vsa_plant_sim/ground_truth']]
    if not states:
        raise ValueError(f'recording: no step in {path} (state messages 0, ground truth messages {len(truths)})')
    names = list(states[0].name)
    state: dict[tuple[int, int], np.ndarray] = {}
    for m in states:
        if list(m.name) != names:
            raise ValueError(f'recording: state layout changed from {names} to {list(m.name)} in {path}')
        state[_key(m)] = np.asarray(m.position, dtype=float)
    truth: dict[tuple[int, int], np.ndarray] = {}
    for m in truths:
        tnames = list(m.name)
        missing = [n for n in TRUTH if n not in tnames]
        if missing:
            raise ValueError(f'recording: ground truth lacks {missing} (has {tnames}) in {path}')
        idx = [tnames.index(n) if n in tnames else -1 for n in TRUTH + OPTIONAL_TRUTH]   # -1: NaN
        truth[_key(m)] = np.append(np.asarray(m.position, dtype=float), np.nan)[idx]
    cols = {s: _columns(names, s) for s in FROM_STATE}
    flags = {f: names.index(f) for f in FLAGS + OPTIONAL_STATE if f in names}
    stamps = sorted(state)
    taus = {k: state[k][cols['tau']] for k in stamps}
    stamped = msgs[name['effort_controller/commands_stamped']]
    commands = msgs[name['effort_controller/commands']]
    if stamped:
        mismatched = sum(not np.array_equal(np.asarray(m.effort, dtype=float), taus[_key(m)])
                         for m in stamped if _key(m) in taus) + sum(_key(m) not in taus for m in stamped)
    else:
        mismatched = sum(not np.array_equal(np.asarray(c.data, dtype=float), taus[k])
                         for c, k in zip(commands, stamps))
    joint_stamps = {_key(m) for m in msgs[name['joint_states']]}
    b = RecordingBuilder({
        'scenario': meta.get('scenario', ''), 'mode': 'ros', 'params_file': meta.get('params_file', ''),
        'bag': str(Path(path)), 'namespace': ns,
        'state_messages': len(states), 'truth_messages': len(truths), 'joint_states': len(joint_stamps),
        'commands': len(commands), 'stamped_commands': len(stamped),
        'errors_messages': len(msgs[name['vsa_controller/errors']]),
        'unanswered_joint_states': len(joint_stamps - state.keys()),
        'commands_differing_from_state_tau': int(mismatched),
        'rows_without_truth': len(state.keys() - truth.keys())})
    no_truth = np.full(len(TRUTH + OPTIONAL_TRUTH), np.nan)
    for k in stamps:
        v, tr = state[k], truth.get(k, no_truth)
        b.append(t=k[0] + 1e-9 * k[1], **{s: v[c] for s, c in cols.items()},
                 **{f: v[i] for f, i in flags.items()},
                 **{f'truth_{n}': tr[i] for i, n in enumerate(TRUTH + OPTIONAL_TRUTH)})
    rec = b.build()
    rec.check()
    return rec


def main(argv: list[str] | None = None) -> int:
    """``python -m vsa_tools.bag BAG [--out run.npz] [--namespace /arm1]``: the table of a bag
    (the recorder's, or one made with ``ros2 bag record -s mcap`` of the loop's topics)."""
    import argparse
    ap = argparse.ArgumentParser(prog='python -m vsa_tools.bag', description=main.__doc__.split('\n')[0])
    ap.add_argument('bag', type=Path, help='rosbag2 directory')
    ap.add_argument('--out', type=Path, help='write the table here (.npz and .csv)')
    ap.add_argument('--namespace', help="the loop's namespace (default: the recorder's, else /)")
    a = ap.parse_args(argv)
    try:
        rec = recording_from_bag(a.bag, a.namespace)
    except (ValueError, FileNotFoundError) as err:
        ap.exit(1, f'{ap.prog}: {err}\n')
    counts = ', '.join(f'{k} {v}' for k, v in rec.meta.items() if isinstance(v, int))
    print(f'{a.bag}: {len(rec)} steps, t = {rec["t"][0]:.4f} .. {rec["t"][-1]:.4f} s; {counts}')
    if a.out:
        print(f'table: {rec.save(a.out)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
