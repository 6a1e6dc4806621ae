"""The realtime plant's period loop: what ``main`` runs once the plant's clock runs.

Once the realtime clock runs, the plant has one hot event, its period boundary, and its
commands can wait for it (a command acts from the boundary after it came; see the node's
"Timing"). So instead of a wait set with a period timer (:class:`vsa_shared.ros_loop.LeanLoop`,
which serves the start), this loop sleeps to each boundary on the monotonic clock
(``time.sleep`` to an absolute deadline: clock_nanosleep, no busy wait), takes every
queued command, and ticks; the executor (parameters, ~/reset, the 1 Hz diagnostics) gets
a non-blocking turn every ``service_period`` right after a tick, and the cyclic garbage
collector runs then too (LeanLoop's quiet_gc turned it off). Measured on this project's
machines: some 30 us of a core less per period than the wait set and the timer.

Boundaries are t_0 + k T on the monotonic clock from the clock's start t_0; a tick that
comes more than a period late skips the boundaries it missed and keeps the phase, as an
rcl timer does (the node counts the lost periods).
"""
from __future__ import annotations

import gc
import time
from collections.abc import Callable
from typing import Any

from vsa_shared.ros_loop import GC_FULL_EVERY, QUIET_BEFORE_TIMER


def take_queued(subscriptions: list[Any]) -> None:
    """Every queued message of each subscription (in order) to its callback (message only)."""
    for sub in subscriptions:
        while True:
            info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                break
            sub.callback(info[0])


def run_periods(node: Any, executor: Any, stopped: Callable[[], bool], service_period: float) -> None:
    """Tick ``node`` (a realtime PlantNode whose clock started at ``node.clock_origin``) at
    every period boundary until ``stopped()`` (asked every turn) or rclpy shuts down."""
    T_ns = node.period_ns
    quiet_ns, service_ns = round(QUIET_BEFORE_TIMER * 1e9), round(service_period * 1e9)
    deadline = round(node.clock_origin * 1e9) + T_ns
    next_service = time.monotonic_ns() + service_ns
    turns = 0
    while not stopped():
        now = time.monotonic_ns()
        if deadline > now:
            if now >= next_service and deadline - now >= quiet_ns:
                next_service = now + service_ns
                if not executor.context.ok():
                    return
                executor.spin_once(timeout_sec=0.0)
                turns += 1
                gc.collect(2 if turns % GC_FULL_EVERY == 0 else 0)
            else:
                time.sleep((deadline - now) * 1e-9)
            continue
        take_queued(node.hot_subscriptions)
        node.realtime_tick()
        deadline += T_ns
        if deadline < now:      # boundaries missed: the first one after now, in phase
            deadline += (1 + (now - deadline - 1) // T_ns) * T_ns
