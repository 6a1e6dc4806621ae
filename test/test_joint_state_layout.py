"""The controller node reads its serialized joint states and wrenches by their learned
layouts (vsa_shared.cdr_read.JointStateLayout, WrenchLayout) once one state of exactly its
joints (one wrench) came, and answers them exactly as field by field: the same commands, the
same rejections (a non-finite state, one out of the URDF limits, a wrench in another frame),
and a writer that changes its layout (other names, an order of its own) is read field by
field again. The node's callbacks are called with the bytes the
middleware would hand over (its raw subscription); the wall clock is held still."""
from __future__ import annotations

import numpy as np
import pytest
from test_delay_measured import NOW_NS, make_node, still_clock  # noqa: F401  (a fixture)

pytestmark = pytest.mark.ros

T_NS = 2_500_000


def serialized(names, q, qd, k, frame):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    js = JointState(name=list(names), position=list(q), velocity=list(qd))
    js.header.stamp.sec, js.header.stamp.nanosec = divmod(k * T_NS, 10**9)
    w = WrenchStamped()
    w.header.stamp, w.header.frame_id = js.header.stamp, frame
    w.wrench.force.z = -5.0
    return serialize_message(js), serialize_message(w)


def feed(node, states, frames=None) -> list:
    """Each (names, q, qd) as state k = 0, 1, ... with its wrench (in frames[k] where
    given); the commands answered (None: not answered at once)."""
    out = []
    for k, (names, q, qd) in enumerate(states):
        js, w = serialized(names, q, qd, k, (frames or {}).get(k, node.wrench_frame))
        node._on_wrench_bytes(w)
        node._on_joint_state_bytes(js, {'source_timestamp': NOW_NS - 100_000, 'received_timestamp': NOW_NS})
        out.append(node._history[-1][2].copy() if node._history and node._history[-1][0] == k else None)
    return out


def test_the_layout_answers_as_the_field_reader(ros_context, still_clock, monkeypatch):  # noqa: F811
    import vsa_controller.node as node_module
    rng = np.random.default_rng(4)
    node = make_node(ros_context)
    try:
        joints = list(node.joints)
        states = [(joints, [0.6 + 0.01 * rng.standard_normal(), 1.2 + 0.01 * rng.standard_normal()],
                   list(0.1 * rng.standard_normal(2))) for _ in range(12)]
        states[5] = (joints, [float('nan'), 1.2], [0.0, 0.0])         # rejected: not finite
        states[7] = (joints, [0.6, 40.0], [0.0, 0.0])                 # rejected: beyond the URDF limits
        states[9] = (joints[::-1], states[9][1][::-1], states[9][2][::-1])   # another order: field by field
        frames = {3: 'world'}                                         # a wrench rejected: its frame
        got = feed(node, states, frames)
        layout, rejected = node._js_layout, node.counters['rejected_joint_states']
        w_layout, w_rejected = node._w_layout, node.counters['rejected_wrenches']
        monkeypatch.setattr(node_module, 'LAYOUT_RELEARN', 0)       # a node that never learns one
        plain = make_node(ros_context)
        try:
            want = feed(plain, states, frames)
            assert plain._js_layout is None and plain._w_layout is None
            assert plain.counters['rejected_joint_states'] == rejected == 2
            assert plain.counters['rejected_wrenches'] == w_rejected == 1
        finally:
            plain.destroy_node()
        assert layout is not None and layout.names == joints
        assert w_layout is not None and w_layout.frame_id == node.wrench_frame
        assert [g is None for g in got] == [w is None for w in want]
        assert got[5] is None and got[7] is None and got[3] is None and sum(g is None for g in got) == 3
        for g, w in zip(got, want):
            assert (g is None and w is None) or np.array_equal(g, w)
        assert node._js_misses == 0, 'the states after the reordered one were read by the layout again'
        assert node._w_misses == 0
    finally:
        node.destroy_node()
