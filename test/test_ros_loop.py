"""vsa_shared.ros_loop.LeanLoop through a real rclpy context: hot subscriptions wake the
loop, passive ones do not and are taken first at the next wake, nothing queued is lost.
(The bounds are one-sided: a loaded machine only makes a wait longer.)"""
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
