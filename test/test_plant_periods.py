"""The realtime plant's period loop (vsa_plant_sim.node_periods) with a stand-in node: ticks
at the boundaries t_0 + k T, never early, one per period, missed ones skipped in phase (not
caught up: an rcl timer's rule), every queued command taken before the tick, and the executor's turns away
from the boundaries. No ROS: the loop only needs the node's and the executor's surface."""
from __future__ import annotations

import math
import time
from types import SimpleNamespace

from vsa_plant_sim.node_periods import run_periods
from vsa_shared.ros_loop import QUIET_BEFORE_TIMER

T = 0.0025


class FakeSub:
    """A subscription whose queue the test fills; take_message pops (message, info)."""

    def __init__(self, log: list) -> None:
        self.queue: list = []
        self.msg_type, self.raw = object, True
        self.handle = SimpleNamespace(take_message=lambda msg_type, raw: (self.queue.pop(0), None) if self.queue
                                      else None)
        self.callback = log.append


class FakeNode:
    def __init__(self, periods: int, stall_at: int, stall: float) -> None:
        self.period_ns, self.done = round(T * 1e9), False
        self.taken: list = []
        self.hot_subscriptions = [FakeSub(self.taken), FakeSub(self.taken)]
        self.ticks: list[float] = []
        self.seen_before_tick: list[int] = []
        self.periods, self.stall_at, self.stall = periods, stall_at, stall
        self.clock_origin = time.monotonic()

    def realtime_tick(self) -> None:
        self.ticks.append(time.monotonic())
        self.seen_before_tick.append(len(self.taken))
        k = len(self.ticks)
        for sub in self.hot_subscriptions:        # commands that arrive during the period
            sub.queue += [f'{id(sub)}-{k}-a', f'{id(sub)}-{k}-b']
        if k == self.stall_at:
            time.sleep(self.stall)
        self.done = k >= self.periods


class FakeExecutor:
    def __init__(self, node: FakeNode) -> None:
        self.node, self.turns = node, []
        self.context = SimpleNamespace(ok=lambda: True)

    def spin_once(self, timeout_sec: float) -> None:
        assert timeout_sec == 0.0
        self.turns.append(time.monotonic())


def test_ticks_at_the_boundaries_one_per_period_skipping_missed_ones_in_phase():
    node = FakeNode(periods=120, stall_at=40, stall=3.2 * T)
    executor = FakeExecutor(node)
    run_periods(node, executor, lambda: node.done, service_period=0.05)
    k = [math.floor((t - node.clock_origin) / T + 1e-6) for t in node.ticks]   # the boundary each tick followed
    assert k[0] >= 1 and all(b > a for a, b in zip(k, k[1:]))                 # never early, one per period
    # the stall of 3.2 T: the boundary due during it is ticked late, at its end (as an rcl
    # timer does), the two after it are lost (skipped, not caught up), then in phase again
    assert k[40] - k[39] >= 3 and k[-1] - k[0] >= 119 + 2
    assert len(node.ticks) == 120
    # every command queued before a tick was taken before it (all of both subscriptions)
    assert node.seen_before_tick[1:] == [4 * j for j in range(1, 120)]
    assert node.taken[:4] == [f'{id(node.hot_subscriptions[0])}-1-a', f'{id(node.hot_subscriptions[0])}-1-b',
                              f'{id(node.hot_subscriptions[1])}-1-a', f'{id(node.hot_subscriptions[1])}-1-b']
    # the executor got its turns (about every service_period) in the quiet part of a period
    span = node.ticks[-1] - node.ticks[0]
    assert span / 0.05 - 2 <= len(executor.turns) <= span / 0.05 + 2
    for t in executor.turns:
        to_next = T - ((t - node.clock_origin) % T)
        assert to_next >= QUIET_BEFORE_TIMER - 2e-4, to_next


def test_stops_when_asked_and_when_the_context_ends():
    node = FakeNode(periods=10**6, stall_at=-1, stall=0.0)
    executor = FakeExecutor(node)
    end = time.monotonic() + 0.05
    run_periods(node, executor, lambda: time.monotonic() > end, service_period=0.01)
    assert 10 <= len(node.ticks) <= 21
    executor.context = SimpleNamespace(ok=lambda: False)
    n = len(node.ticks)
    started = time.monotonic()
    run_periods(node, executor, lambda: False, service_period=0.01)   # returns at its first executor turn
    assert time.monotonic() - started < 1.0 and len(node.ticks) - n <= 6
