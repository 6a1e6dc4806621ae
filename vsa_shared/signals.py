"""Stop a node's spin loop on SIGINT or SIGTERM without raising inside a middleware call.

rclpy's default handling raises KeyboardInterrupt wherever the signal lands; inside a
pybind11 call (taking a message) that surfaces as a RuntimeError and the node exits 1 on a
plain Ctrl-C. Nodes here init rclpy with ``SignalHandlerOptions.NO`` and spin while
``not stop``, where ``stop`` is a StopFlag: its handlers only record the signal.
ROS-free (the standard library's ``signal``).
"""
from __future__ import annotations

import signal
from types import FrameType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopFlag:
    """``with StopFlag() as stop: while not stop: ...``; ``stop.signum`` is the signal seen
    (None before). The previous handlers come back on exit, or, with ``final=True`` (a
    process's main: it ends right after), the signals stay ignored, so a late one cannot
    turn a clean end into death by signal."""

    def __init__(self, final: bool = False) -> None:
        self.signum: int | None = None
        self.final = final
        self._previous: dict[int, Any] = {}

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None

    def __enter__(self) -> 'StopFlag':
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, signal.SIG_IGN if self.final else handler)
