"""A lean spin loop for a node's hot path (both nodes' ``main`` use it).

rclpy's executors rebuild a wait set of *every* entity of a node at each wake: with the
parameter services (six per node), the sim-time clock and a few timers that costs a few
hundred microseconds of Python per wake on this project's machines, which at 400 Hz is a
large part of a core by itself. ``LeanLoop`` waits on a private wait set that holds only
the hot subscriptions and timers (the joint states and wrench of the controller, the
commands and the period timer of the plant), takes their messages directly and calls
their callbacks, and serves everything else (parameter services, slow timers, the
sim-time clock) with a non-blocking ``spin_once`` of the ordinary executor every
``service_period``, in the quiet part of a period: never just before a hot timer is due,
and, while hot messages come, right after one was handled (the next is a period away).
The node's callbacks are the same either way: a node spun by a plain
executor (as the tests do) behaves identically, only more slowly. Once the loop serves a
subscription, the executor no longer waits on it (``LoopOnly``).

Every wake costs far more than the work it does on a shared machine (the caches are cold
after a sleep: a publish that takes 7 us in a tight loop takes 60 us after 2.5 ms of
sleep), so a subscription whose messages can wait for the next wake is *passive*
(``passive``, asked at every turn): it is not in the wait set, and its queued messages are
taken, before anything else, whenever the loop wakes for another reason. The realtime
plant's commands are passive once its clock runs, while this loop spins its period timer
(it latches them at its period ticks anyway; its ``main`` ticks the periods itself then,
vsa_plant_sim.node_periods, and this loop only until the clock runs), the controller's
/clock always and, in lockstep, its wrench unless a joint state waits for it (the plant
sends the wrench before the joint state, so the joint state's wake finds it).

The wait set is rclpy's own ``_rclpy.WaitSet`` (the one ``rclpy.wait_for_message`` uses);
where it is missing the loop falls back to the executor alone.
"""
from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable, Collection, Sequence
from typing import Any

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
except ImportError:  # pragma: no cover - an rclpy without the wait set binding
    _rclpy = None
try:
    from rclpy.callback_groups import CallbackGroup
except ImportError:  # pragma: no cover
    CallbackGroup = object


class LoopOnly(CallbackGroup):
    """The callback group of the subscriptions a LeanLoop serves: the ordinary executor never
    waits on them or takes from them (its filter asks ``can_execute``). Measured: while the
    executor also waited on the controller's hot subscriptions, its ``/clock`` readers at
    times received nothing for 40 ms to seconds during parameter calls (the joint states kept
    coming), and the stamp gate refused fresh states as ahead of that stale clock."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


LOOP_ONLY = LoopOnly() if CallbackGroup is not object else None


WRITER_DEPTH = 2000
"""History depth of the loop's reliable per-period writers (the plant's state topics, the
controller's commands and diagnostics): a reliable reader that stalls (a recorder busy for
a moment, a printer on a loaded machine) still gets every sample of this many periods
(5 s at 400 Hz, 2 s at 1 kHz). A writer keeps only what an acknowledging reader has not
taken yet, so a reader that keeps up costs nothing; with a depth of 100 a recorder that
fell 41 periods plus the depth behind lost those rows (test/test_recorder_stall.py)."""
PUBLICATION_MODE = 'RMW_FASTRTPS_PUBLICATION_MODE'
"""The environment variable that sets Fast DDS's publication mode for a process (rmw_fastrtps;
other middlewares do not read it)."""


def prefer_synchronous_publishing(environ: Any = None) -> str:
    """Set Fast DDS's publication mode of this process to SYNCHRONOUS unless the environment
    already chose one (call before rclpy.init); returns the mode in effect.

    With the middleware's asynchronous mode every sample goes through one background thread
    that sends it to all matched readers. A reader that stops taking its messages (a hung
    viewer, a paused echo) while keeping a deep reliable history held that thread up: in
    realtime runs with such a reader (benchmarks/bench_realtime.py --fault stuck_reader,
    3 + 5 runs) the controller got no joint state and no wrench for 0.2-0.25 s in 5 of 8 runs,
    and the supervisor tripped in 4 of them. Sent in the publishing thread (SYNCHRONOUS), the
    same fault held 5 of 5 runs with no stale period, and both nodes used less CPU. The
    variable is read when a context starts, so a node's ``main`` calls this first."""
    env = os.environ if environ is None else environ
    return env.setdefault(PUBLICATION_MODE, 'SYNCHRONOUS')


def take_one(sub: Any) -> bool:
    """One queued message of the subscription ``sub`` to its callback, without waiting;
    whether there was one (what the loop does for each ready subscription, and what a
    callback may do to take a message queued behind it in the same wake)."""
    info = sub.handle.take_message(sub.msg_type, sub.raw)
    if info is None:
        return False
    if sub._callback_type is sub.CallbackType.MessageOnly:
        sub.callback(info[0])
    else:   # the callback takes the message info too, as with the executor
        sub.callback(*info)
    return True


GC_FULL_EVERY = 50
"""Executor turns between collections of the older generations (about 1 s)."""
QUIET_BEFORE_TIMER = 0.0015
"""[s] The executor's turn (which can take a millisecond or more on a loaded machine) is
only given when the next hot timer is at least this far away, so it never delays a period."""


class LeanLoop:
    """Spin ``node``'s hot ``subscriptions`` and ``timers`` directly, the rest via ``executor``.

    subscriptions, timers: sequences the loop reads at every turn (a node may append to
    them later); subscriptions are served in the order given (e.g. the wrench before the
    joint state, so a pair that arrived together is matched at once), one message of each
    per pass, until every queued message is taken (a backlog comes out interleaved, as
    it was written).
    service_period [s]: how often the executor gets a non-blocking turn.
    quiet_gc: Python's cyclic garbage collector runs when an allocation count says so,
    which can be in the middle of a control step and take milliseconds; with quiet_gc the
    automatic collector is off, what exists at start is frozen out of it, and the loop
    collects the young generation at every executor turn and the older ones every
    GC_FULL_EVERY turns, in the quiet part of a period.
    passive: returns the subscriptions (of ``subscriptions``) that must not wake the loop
    now; their queued messages are taken first at every wake (None: every one wakes it).
    """

    def __init__(self, executor: Any, subscriptions: Sequence[Any], timers: Sequence[Any] = (),
                 service_period: float = 0.02, quiet_gc: bool = True,
                 passive: Callable[[], Collection[Any]] | None = None) -> None:
        self.executor = executor
        self.subscriptions = subscriptions
        self.passive = passive
        self.timers = timers
        self.service_period = float(service_period)
        self._next_service = 0.0
        self._context = executor.context
        self._wait_set: Any = None
        self._sizes = (-1, -1)
        self._just_worked = False        # the last turn handled hot messages: the next are a period away
        self._last_work = 0.0
        self.quiet_gc = quiet_gc
        self._turns = 0
        if quiet_gc:
            gc.collect()
            gc.freeze()
            gc.disable()

    def _prepare(self) -> Any:
        """The wait set, rebuilt when the node added hot entities (e.g. the plant's period timer);
        the hot subscriptions are this loop's alone from then on (LoopOnly)."""
        sizes = (len(self.subscriptions), len(self.timers))
        if _rclpy is not None and sizes != self._sizes:
            self._sizes = sizes
            if LOOP_ONLY is not None:
                for sub in self.subscriptions:
                    sub.callback_group = LOOP_ONLY
            self._wait_set = _rclpy.WaitSet(sizes[0], 0, sizes[1], 0, 0, 0, self._context.handle) if any(sizes) \
                else None
        return self._wait_set

    def _room(self) -> float:
        """Seconds until the next hot timer is due (inf without one)."""
        room = float('inf')
        for tmr in self.timers:
            if not tmr.is_canceled():
                room = min(room, 1e-9 * tmr.time_until_next_call())
        return room

    def spin_once(self, timeout_sec: float) -> None:
        """Wait at most ``timeout_sec`` for hot work, do it, and give the executor its turn when due."""
        now = time.monotonic()
        if self._prepare() is None:
            self.executor.spin_once(timeout_sec=timeout_sec)
            return
        due = now >= self._next_service
        room = self._room()
        if due and room >= QUIET_BEFORE_TIMER and (self._just_worked or now - self._last_work > self.service_period):
            self._next_service = now + self.service_period
            self.executor.spin_once(timeout_sec=0.0)
            if self.quiet_gc:
                self._turns += 1
                gc.collect(2 if self._turns % GC_FULL_EVERY == 0 else 0)
            due = False
        ws = self._prepare()      # (a callback may have added a hot entity)
        now = time.monotonic()
        if not due:
            wait = self._next_service - now
        elif room < QUIET_BEFORE_TIMER:
            wait = timeout_sec                  # the hot timer is about to wake us: its turn first
        else:                                   # after the next hot message, or once idle long enough
            wait = self._last_work + self.service_period - now
        wait = max(0.0, min(timeout_sec, wait))
        passive = self.passive() if self.passive is not None else ()
        ws.clear_entities()
        for sub in self.subscriptions:
            if sub not in passive:
                ws.add_subscription(sub.handle)
        for tmr in self.timers:
            ws.add_timer(tmr.handle)
        ws.wait(int(wait * 1e9))
        took_passive = False        # (in the given order, before the timers and the wakers)
        for sub in passive:
            while self._take(sub):
                took_passive = True
        if self.timers:
            ready = ws.get_ready_entities('timer')
            for tmr in self.timers:
                if tmr.handle.pointer in ready and tmr.handle.is_timer_ready():
                    tmr.handle.call_timer()
                    tmr.callback()
        ready = ws.get_ready_entities('subscription')
        self._just_worked = bool(ready) or took_passive
        if self._just_worked:
            self._last_work = time.monotonic()
        # round robin over every hot subscription (not only those ready at the wait: a message
        # may arrive while others are served), one message each per pass, until a pass finds
        # every queue empty: a backlog is served in the order it was written (clock, wrench,
        # joint state, clock, ...), not one topic drained while the others wait (the
        # controller's stamp gate judged a whole backlog of joint states against the clock
        # read before it, and refused plausible ones as ahead of the clock)
        # (passive ones too: what came meanwhile is taken in its turn)
        took = bool(ready)
        while took:                 # (no allocation per pass: the hot path runs at 400 Hz - 1 kHz)
            took = False
            for sub in self.subscriptions:
                if self._take(sub):
                    took = True

    _take = staticmethod(take_one)   # (a class attribute, so a profiler can wrap the loop's takes)
