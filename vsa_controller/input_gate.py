"""The controller's input gate: the plausibility checks with their memory and counters.

Wraps :mod:`vsa_controller.plausibility` for a node: the last accepted stamp per stream
(joint states, wrenches), a count of rejected samples per stream and reason class, and the
run of consecutive rejections, which fails the input once it reaches
``gate.max_consecutive_rejects`` (reported once, cleared by the next accepted sample). The
node calls :meth:`InputGate.joint_state` / :meth:`InputGate.wrench` once per message and
answers a rejected sample like a missing one. No rclpy.
"""
from __future__ import annotations

import threading
from collections import Counter
from typing import Any

from .plausibility import GateLimits, check_joint_state, check_stamp, check_wrench

STREAMS = ('joint_state', 'wrench')


def reason_class(reason: str) -> str:
    """A short class of a rejection reason for counting ('stamp', 'q', 'qd', 'force', 'torque',
    'frame', 'shape')."""
    head = reason.split('[', 1)[0].split(' ', 1)[0].rstrip(':')
    return head if head in ('stamp', 'q', 'qd', 'force', 'torque', 'frame') else 'shape'


class InputGate:
    """Plausibility of each input sample, with counts (thread-safe).

    limits: the GateLimits (replace with :meth:`set_limits` on a live gate.* change).
    ``rejected`` counts per stream, ``by_reason`` per (stream, reason class);
    ``failed[stream]`` is True while that stream has had max_consecutive_rejects rejections
    in a row; :meth:`take_failure_news` returns a stream's failure once, for the log.
    """

    def __init__(self, limits: GateLimits) -> None:
        self.limits = limits
        self._lock = threading.Lock()
        self.reset()

    def set_limits(self, limits: GateLimits) -> None:
        with self._lock:
            self.limits = limits

    def reset(self) -> None:
        """Forget the stamps and the counts (a fresh start)."""
        with self._lock:
            self.t_last: dict[str, float | None] = {s: None for s in STREAMS}
            self.rejected: Counter = Counter({s: 0 for s in STREAMS})
            self.by_reason: Counter = Counter()
            self.consecutive: Counter = Counter({s: 0 for s in STREAMS})
            self.failed: dict[str, bool] = {s: False for s in STREAMS}
            self._news: list[str] = []

    def _verdict(self, stream: str, t: float, reason: str | None, t_now: float | None) -> str | None:
        with self._lock:
            if reason is None:
                reason = check_stamp(self.limits, t, self.t_last[stream], t_now)
                if reason is not None:
                    reason = 'stamp: ' + reason
            if reason is None:
                self.t_last[stream] = float(t)
                self.consecutive[stream] = 0
                self.failed[stream] = False
                return None
            self.rejected[stream] += 1
            self.by_reason[(stream, reason_class(reason))] += 1
            self.consecutive[stream] += 1
            if self.consecutive[stream] >= self.limits.max_consecutive_rejects and not self.failed[stream]:
                self.failed[stream] = True
                self._news.append(stream)
            return reason

    def joint_state(self, t: float, q: Any, qd: Any, t_now: float | None) -> str | None:
        """None if the joint state stamped t [s] (q (n,) [rad], q' (n,) [rad/s]) may be answered,
        else the reason (counted). t_now: the node's clock [s], None when it has no time yet."""
        return self._verdict('joint_state', t, check_joint_state(self.limits, q, qd), t_now)

    def wrench(self, t: float, force: Any, torque: Any, t_now: float | None, frame_ok: bool = True) -> str | None:
        """None if the wrench stamped t [s] (force (3,) [N], torque (3,) [N m], in the tool
        frame when ``frame_ok``) may be used, else the reason (counted)."""
        reason = None if frame_ok else 'frame: not the tool frame'
        return self._verdict('wrench', t, reason or check_wrench(self.limits, force, torque), t_now)

    def reject(self, stream: str, reason: str) -> str:
        """Count a sample the node refused before the gates (a JointState whose names and
        arrays do not match); returns the reason."""
        if stream not in STREAMS:
            raise ValueError(f'stream: {stream!r} must be one of {", ".join(STREAMS)}')
        return self._verdict(stream, 0.0, reason, None)

    def take_failure_news(self) -> list[str]:
        """Streams that failed since the last call (each failure reported once)."""
        with self._lock:
            news, self._news = self._news, []
            return news

    def counts(self) -> dict[str, int]:
        """Flat counts for ~/state and /diagnostics: rejected_joint_states, rejected_wrenches,
        and rejected_<stream>_<class> per reason class seen."""
        with self._lock:
            out = {'rejected_joint_states': self.rejected['joint_state'], 'rejected_wrenches': self.rejected['wrench']}
            out.update({f'rejected_{s}_{c}': v for (s, c), v in sorted(self.by_reason.items())})
            return out
