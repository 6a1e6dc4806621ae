"""vsa_shared.ros_loop.LeanLoop through a real rclpy context: hot subscriptions wake the
loop, passive ones do not and are taken first at the next wake, nothing queued is lost,
and a backlog is served in the order it was written: one message of each hot subscription
per pass, not one topic drained first (the controller's stamp gate would otherwise judge a
whole backlog of joint states against the clock read before it, and refuse plausible ones
as 'ahead of the clock'). (The time bounds are one-sided: a loaded machine only makes a
wait longer.)"""
from __future__ import annotations

import gc
import time

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def loop_parts(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Int32

    from vsa_shared.ros_loop import LeanLoop

    node = rclpy.create_node('lean_loop_probe', context=ros_context)
    got: list[tuple[str, int]] = []
    passive: list = []
    subs = [node.create_subscription(Int32, f'lean_{name}', lambda m, name=name: got.append((name, m.data)), 100)
            for name in ('quiet', 'waker')]
    pubs = {name: node.create_publisher(Int32, f'lean_{name}', 100) for name in ('quiet', 'waker')}
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    loop = LeanLoop(executor, subs, [], service_period=60.0, quiet_gc=False, passive=lambda: passive)
    end = time.monotonic() + 10.0
    while not all(p.get_subscription_count() for p in pubs.values()) and time.monotonic() < end:
        loop.spin_once(0.05)       # (the first turn also gives the executor its one turn of the test)
    for name, pub in pubs.items():  # (a sample sent at the instant of matching may not wake a wait
        pub.publish(Int32(data=-1))  # set; one probe each, until both came, makes the path warm)
    while len(got) < 2 and time.monotonic() < end:
        loop.spin_once(0.05)
    assert sorted(got) == [('quiet', -1), ('waker', -1)]
    got.clear()
    yield loop, subs, pubs, got, passive, Int32
    executor.shutdown()
    node.destroy_node()
    gc.enable()


def _send(pub, cls, value: int) -> None:
    pub.publish(cls(data=value))


def test_a_hot_subscription_wakes_the_loop(loop_parts):
    loop, _, pubs, got, _, Int32 = loop_parts
    _send(pubs['quiet'], Int32, 1)
    t0 = time.monotonic()
    loop.spin_once(30.0)
    assert time.monotonic() - t0 < 20.0 and got == [('quiet', 1)]


def test_a_passive_subscription_waits_for_the_next_wake_and_goes_first(loop_parts):
    loop, subs, pubs, got, passive, Int32 = loop_parts
    passive.append(subs[0])
    for i in range(3):
        _send(pubs['quiet'], Int32, i)
    t0 = time.monotonic()
    loop.spin_once(0.3)                          # nothing wakes it: it sleeps the whole timeout
    assert time.monotonic() - t0 >= 0.25
    assert got == [('quiet', 0), ('quiet', 1), ('quiet', 2)], 'taken at the wake, every one, in order'
    got.clear()
    _send(pubs['quiet'], Int32, 7)
    _send(pubs['waker'], Int32, 8)
    t0 = time.monotonic()
    while len(got) < 2 and time.monotonic() - t0 < 20.0:
        loop.spin_once(30.0)
    assert got == [('quiet', 7), ('waker', 8)], 'the passive queue is taken before the waker'
    assert time.monotonic() - t0 < 20.0


def test_passive_is_asked_at_every_turn(loop_parts):
    loop, subs, pubs, got, passive, Int32 = loop_parts
    passive.append(subs[0])
    loop.spin_once(0.0)
    passive.clear()                               # (a node changes its mind: wake on it again)
    _send(pubs['quiet'], Int32, 5)
    t0 = time.monotonic()
    loop.spin_once(30.0)
    assert time.monotonic() - t0 < 20.0 and got == [('quiet', 5)]


def test_a_backlog_comes_out_interleaved_and_complete(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    from vsa_shared.ros_loop import LeanLoop
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy.create_node('lean_loop_test', context=ros_context)
    seen: list[tuple[str, int]] = []
    subs = [node.create_subscription(Int32, f'/loop_test_{name}', (lambda n: lambda m: seen.append((n, m.data)))(name),
                                     qos) for name in ('a', 'b', 'c')]
    pubs = [node.create_publisher(Int32, f'/loop_test_{name}', qos) for name in ('a', 'b', 'c')]
    ex = SingleThreadedExecutor(context=ros_context)   # (empty: its turns take nothing of ours)
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not all(p.get_subscription_count() for p in pubs):
            time.sleep(0.01)
        counts = {'a': 5, 'b': 5, 'c': 3}                    # c runs dry first
        for i in range(5):
            for name, pub in zip('abc', pubs):
                if i < counts[name]:
                    pub.publish(Int32(data=i))
        time.sleep(0.3)                                      # all 13 queued before the loop looks
        loop = LeanLoop(ex, subs, quiet_gc=False)
        end = time.monotonic() + 5.0
        while len(seen) < 13 and time.monotonic() < end:
            loop.spin_once(0.05)
        expected = [(n, i) for i in range(5) for n in 'abc' if i < counts[n]]
        assert seen == expected, seen
    finally:
        ex.shutdown()
        node.destroy_node()


def test_a_topic_that_was_empty_at_the_wait_is_served_as_soon_as_it_has_a_message(ros_context):
    """While a backlog of 'a' is served (each callback slow, 20 ms), a message on 'c' that
    comes meanwhile is taken before the next 'a' (as /clock between joint states)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    from vsa_shared.ros_loop import LeanLoop
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy.create_node('lean_loop_test_late', context=ros_context)
    seen: list[tuple[str, int]] = []
    pub_c = node.create_publisher(Int32, '/loop_late_c', qos)

    def on_a(m) -> None:
        seen.append(('a', m.data))
        pub_c.publish(Int32(data=m.data))      # arrives while this callback still runs
        time.sleep(0.02)
    subs = [node.create_subscription(Int32, '/loop_late_a', on_a, qos),
            node.create_subscription(Int32, '/loop_late_c', lambda m: seen.append(('c', m.data)), qos)]
    pub_a = node.create_publisher(Int32, '/loop_late_a', qos)
    ex = SingleThreadedExecutor(context=ros_context)
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not (pub_a.get_subscription_count() and pub_c.get_subscription_count()):
            time.sleep(0.01)
        for i in range(4):
            pub_a.publish(Int32(data=i))
        time.sleep(0.3)
        loop = LeanLoop(ex, subs, quiet_gc=False)
        end = time.monotonic() + 5.0
        while len(seen) < 8 and time.monotonic() < end:
            loop.spin_once(0.05)
        assert seen == [(n, i) for i in range(4) for n in 'ac'], seen
    finally:
        ex.shutdown()
        node.destroy_node()


def test_the_executor_leaves_the_loops_subscriptions_alone(ros_context):
    """Once a LeanLoop serves a subscription, the node's ordinary executor neither waits on
    it nor takes from it (LoopOnly): while it did, the controller's /clock readers went
    without messages for tens of ms during parameter calls."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    from vsa_shared.ros_loop import LOOP_ONLY, LeanLoop
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy.create_node('lean_loop_test_own', context=ros_context)
    seen: list[int] = []
    sub = node.create_subscription(Int32, '/loop_own', lambda m: seen.append(m.data), qos)
    pub = node.create_publisher(Int32, '/loop_own', qos)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        loop = LeanLoop(ex, [sub], quiet_gc=False)
        loop.spin_once(0.01)                       # adopts the subscription
        assert sub.callback_group is LOOP_ONLY
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not pub.get_subscription_count():
            time.sleep(0.01)
        pub.publish(Int32(data=7))
        time.sleep(0.2)
        for _ in range(5):
            ex.spin_once(timeout_sec=0.02)
        assert seen == []                          # the executor did not take it
        end = time.monotonic() + 5.0
        while not seen and time.monotonic() < end:
            loop.spin_once(0.05)
        assert seen == [7]
    finally:
        ex.shutdown()
        node.destroy_node()


def test_synchronous_publishing_is_the_default_and_a_users_choice_is_kept():
    from vsa_shared.ros_loop import PUBLICATION_MODE, prefer_synchronous_publishing
    env: dict[str, str] = {}
    assert prefer_synchronous_publishing(env) == 'SYNCHRONOUS' and env == {PUBLICATION_MODE: 'SYNCHRONOUS'}
    env = {PUBLICATION_MODE: 'ASYNCHRONOUS'}
    assert prefer_synchronous_publishing(env) == 'ASYNCHRONOUS' and env[PUBLICATION_MODE] == 'ASYNCHRONOUS'


@pytest.mark.parametrize('module', ['vsa_controller.node', 'vsa_plant_sim.node'])
def test_a_node_sets_the_publication_mode_before_its_context_starts(module, monkeypatch):
    import importlib
    import os

    from vsa_shared.ros_loop import PUBLICATION_MODE
    mod = importlib.import_module(module)
    monkeypatch.delenv(PUBLICATION_MODE, raising=False)
    seen = {}

    class Started(Exception):
        pass

    def init(**_kwargs):
        seen['mode'] = os.environ.get(PUBLICATION_MODE)
        raise Started

    monkeypatch.setattr(mod.rclpy, 'init', init)
    with pytest.raises(Started):
        mod._run([], None)
    assert seen['mode'] == 'SYNCHRONOUS'
