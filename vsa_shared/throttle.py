"""A log throttle owned by the node, not by rclpy's per-call-site logging filters.

rclpy's ``throttle_duration_sec`` is stored per call site on its first use, and a later call
with another duration raises ("Logging filter parameters cannot be changed between
calls"): a live change of a node's throttle parameter crashed the node at its next log.
This throttle keeps its own clock per key and a period that may change at any time.

    throttle = Throttle(1.0)
    if throttle.ready('wrench_rejected', now):
        logger.error(f'wrench rejected ... ({throttle.suppressed("wrench_rejected")} similar suppressed)')

The standard library only.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Hashable


def _check_period(period: float) -> float:
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        raise ValueError(f'throttle period: {period!r} must be a number of seconds')
    p = float(period)
    if not (math.isfinite(p) and p >= 0.0):
        raise ValueError(f'throttle period: {period!r} must be finite and >= 0 [s]')
    return p


class Throttle:
    """At most one emission per key per ``period`` seconds of the caller's clock.

    period [s] >= 0 (0: every call is ready); settable between calls, effective at once
    (a key that emitted at t_0 is next ready at t_0 + the current period). ``now`` is any
    monotonic clock in seconds (steady time for logs). Thread-safe.
    """

    def __init__(self, period: float) -> None:
        self._period = _check_period(period)
        self._last: dict[Hashable, float] = {}
        self._suppressed: dict[Hashable, int] = {}
        self._lock = threading.Lock()

    @property
    def period(self) -> float:
        return self._period

    @period.setter
    def period(self, value: float) -> None:
        self._period = _check_period(value)

    def ready(self, key: Hashable, now: float) -> bool:
        """True when ``key`` may emit at ``now`` [s] (and then counts it as emitted); False
        counts one suppressed call. A clock that went back (``now`` before the last
        emission) makes the key ready again rather than silent for the gap."""
        with self._lock:
            last = self._last.get(key)
            if last is None or now - last >= self._period or now < last:
                self._last[key] = now
                return True
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False

    def suppressed(self, key: Hashable) -> int:
        """Calls of ``key`` suppressed since its last emission; resets the count to 0."""
        with self._lock:
            return self._suppressed.pop(key, 0)

    def reset(self) -> None:
        """Forget every key (the next call of each is ready)."""
        with self._lock:
            self._last.clear()
            self._suppressed.clear()


def log_throttled(logger: object, throttle: Throttle, level: str, key: Hashable, text: str, now: float) -> bool:
    """Log ``text`` at ``level`` ('error' or 'warning') through an rclpy-style ``logger`` when
    ``throttle`` lets ``key`` through at ``now``, with the count suppressed since; True if
    logged. One call site per severity: rclpy refuses a site whose severity changes."""
    if not throttle.ready(key, now):
        return False
    n = throttle.suppressed(key)
    text += f' (and {n} more since the last)' if n else ''
    if level == 'error':
        logger.error(text)
    else:
        logger.warning(text)
    return True

