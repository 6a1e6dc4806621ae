"""What the plant accepts as an effort command, and when its state has left the arm's limits.

- :func:`gate_command`: a command must have one finite effort per joint; a rejected one is
  never applied (with a reason); an accepted one is clamped to the URDF effort limits and
  the clamped joints are reported (a 1e300 N m command acts as the limit, and says so).
- :class:`Counters`: exact, thread-safe event counters (rejected, clamped, ...), so counts
  stay exact when the command callback runs in its own thread.
- :func:`state_within_limits`: the true joint state against the URDF position and velocity
  limits; the plant stops integrating once it is outside (a diverged simulation is not a
  plant to control).

The limits come from the URDF text (:func:`urdf_limits`, the standard library's XML
parser). No rclpy, no PyBullet.
"""
from __future__ import annotations

import math
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsa_shared.param_check import ParamSpec


@dataclass(frozen=True)
class CommandVerdict:
    """tau (n,) [N m]: the effort to apply (clamped), None when rejected; reason: why it
    was rejected (None: accepted); clamped (n,) bool: joints whose command exceeded its
    limit (all False when rejected)."""

    tau: np.ndarray | None
    reason: str | None
    clamped: np.ndarray

    @property
    def accepted(self) -> bool:
        return self.reason is None


def gate_command(data: Any, effort_limits: np.ndarray) -> CommandVerdict:
    """Check one command ``data`` (n efforts [N m], joint order of ``effort_limits`` (n,) [N m]).

    Rejected (tau None) when it is not n numbers or any is non-finite; else clamped to
    [-limit, limit] per joint, the clamped joints flagged.
    """
    lim = np.asarray(effort_limits, dtype=float)
    n = lim.size
    none = np.zeros(n, dtype=bool)
    try:
        u = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        return CommandVerdict(None, f'command {data!r:.80}: not numbers', none)
    if u.shape != (n,):
        return CommandVerdict(None, f'command has {u.size} values (shape {u.shape}); need {n} efforts', none)
    bad = np.flatnonzero(~np.isfinite(u))
    if bad.size:
        return CommandVerdict(None, f'command[{bad[0]}] = {u[bad[0]]!r} is not finite', none)
    clamped = np.abs(u) > lim
    return CommandVerdict(np.clip(u, -lim, lim), None, clamped)


def gate_efforts(u: Sequence[float], limits: Sequence[float]) -> tuple[list[float] | None, str | None, bool]:
    """:func:`gate_command` on plain numbers, for the hot path (no arrays built): ``u`` and
    ``limits`` (n,) [N m] sequences of floats. Returns (tau clamped or None when rejected,
    the reason or None, whether any joint was clamped); the same verdict as gate_command."""
    n = len(limits)
    if len(u) != n:
        return None, f'command has {len(u)} values (shape ({len(u)},)); need {n} efforts', False
    tau, clamped = [], False
    for i, (v, lim) in enumerate(zip(u, limits)):
        if not math.isfinite(v):
            return None, f'command[{i}] = {v!r} is not finite', False
        if v > lim or v < -lim:
            clamped = True
            v = lim if v > 0 else -lim
        tau.append(v)
    return tau, None, clamped


class Counters:
    """Named event counters, exact under concurrent increments (one lock).

    ``c = Counters(['rejected_commands', ...]); c.add('rejected_commands')``; ``c['name']``
    reads one, :meth:`snapshot` all at one instant (for diagnostics).
    """

    def __init__(self, names: Iterable[str]) -> None:
        self._counts: dict[str, int] = {name: 0 for name in names}
        self._lock = threading.Lock()

    def add(self, name: str, k: int = 1) -> int:
        """Add k (>= 0) to ``name``; returns the new count. KeyError for an unknown name."""
        if k < 0:
            raise ValueError(f'k: {k!r} must be >= 0')
        with self._lock:
            self._counts[name] += k
            return self._counts[name]

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._counts[name]

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def reset(self) -> None:
        with self._lock:
            for name in self._counts:
                self._counts[name] = 0


@dataclass(frozen=True)
class StateLimits:
    """Limits of the true joint state (frozen, validated).

    joints (n names); q_min, q_max (n,) [rad]; qd_max (n,) [rad/s] (inf: none given);
    position_margin [rad] >= 0 and velocity_factor >= 1 widen them (defaults: the URDF's
    limits exactly).
    """

    joints: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    position_margin: float = 0.0
    velocity_factor: float = 1.0
    effort: np.ndarray = field(default=None)  # type: ignore[assignment]
    bounds: tuple[list[float], list[float], list[float]] = field(init=False, repr=False, compare=False)
    """(q_min - margin, q_max + margin, velocity_factor qd_max) as lists (derived), for the per-period check."""

    def __post_init__(self) -> None:
        n = len(self.joints)
        for label in ('q_min', 'q_max', 'qd_max') + (('effort',) if self.effort is not None else ()):
            a = np.asarray(getattr(self, label), dtype=float)
            if a.shape != (n,) or np.any(np.isnan(a)):
                raise ValueError(f'{label}: {a!r} must be {n} numbers, one per joint of {list(self.joints)}')
            object.__setattr__(self, label, a)
        if np.any(self.q_min > self.q_max):
            raise ValueError(f'q_min: {self.q_min.tolist()!r} must not exceed q_max {self.q_max.tolist()!r}')
        if np.any(self.qd_max <= 0):
            raise ValueError(f'qd_max: {self.qd_max.tolist()!r} must be > 0')
        for label, low in (('position_margin', 0.0), ('velocity_factor', 1.0)):
            v = getattr(self, label)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= low):
                raise ValueError(f'{label}: {v!r} must be a finite number >= {low:g}')
            object.__setattr__(self, label, float(v))
        lo, hi = self.q_min - self.position_margin, self.q_max + self.position_margin
        object.__setattr__(self, 'bounds', (lo.tolist(), hi.tolist(), (self.velocity_factor * self.qd_max).tolist()))


def stale_effort(qd: Sequence[float], b_s: float, limits: Sequence[float]) -> list[float]:
    """The realtime plant's stale action: tau = -b_s q' (n numbers) [N m] for the joint
    velocities q' (n numbers) [rad/s] and the damping b_s >= 0 [N m s/rad], each entry
    clipped to +- its effort limit (n numbers [N m], inf for none). Passive for any b_s:
    it only takes energy out of the arm (tau . q' = -b_s |q'|^2 before the clip)."""
    return [min(max(-b_s * v, -lim), lim) for v, lim in zip(qd, limits)]


def stale_action(qd: Sequence[float], b_s: float, limits: Sequence[float], zero: Any) -> Any:
    """What the realtime plant applies over a period with no fresh command: ``stale_effort``
    for b_s > 0, else ``zero`` (the caller's zero effort, returned as it is). The plant node
    and the ROS-free runner decide it here alike."""
    return stale_effort(qd, b_s, limits) if b_s > 0.0 else zero


def urdf_limits(urdf_path: str | Path, joints: Sequence[str], position_margin: float = 0.0,
                velocity_factor: float = 1.0) -> StateLimits:
    """StateLimits (with the effort limits) of ``joints`` from the URDF's ``<limit>`` tags.

    A joint without a limit tag, or a continuous joint, gets inf position limits; a missing
    or zero velocity or effort becomes inf (no limit), as PyBullet reads it.
    """
    root = ET.parse(str(urdf_path)).getroot()
    found = {j.get('name'): j for j in root.iter('joint')}
    unknown = [j for j in joints if j not in found]
    if unknown:
        raise ValueError(f'joints: {unknown!r} are not joints of {urdf_path}')
    rows = []
    for name in joints:
        j = found[name]
        lim = j.find('limit')
        get = (lambda key, default: float(lim.get(key, default))) if lim is not None else (lambda key, d: d)
        lo, hi = get('lower', 0.0), get('upper', 0.0)
        if j.get('type') == 'continuous' or lim is None or lo >= hi:
            lo, hi = -math.inf, math.inf
        v, e = get('velocity', 0.0), get('effort', 0.0)
        rows.append((lo, hi, v if v > 0 else math.inf, e if e > 0 else math.inf))
    a = np.array(rows, dtype=float).reshape(len(joints), 4)
    return StateLimits(tuple(joints), a[:, 0], a[:, 1], a[:, 2], position_margin, velocity_factor, a[:, 3])


def state_within_limits(q: Any, qd: Any, limits: StateLimits) -> str | None:
    """None while the state q (n,) [rad], q' (n,) [rad/s] is finite and inside the limits
    (q_min - margin <= q <= q_max + margin, |q'| <= velocity_factor qd_max); else the first
    violation in words, naming the joint and the value."""
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    n = len(limits.joints)
    if q.shape != (n,) or qd.shape != (n,):
        return f'state has shapes {q.shape}, {qd.shape}; need ({n},)'
    for name, qi, vi, lo, hi, v in zip(limits.joints, q.tolist(), qd.tolist(), *limits.bounds):
        if not lo <= qi <= hi:      # also catches NaN
            return f'q[{name}] = {qi:.6g} rad left [{lo:.6g}, {hi:.6g}]'
        if not abs(vi) <= v:
            return f'qd[{name}] = {vi:.6g} rad/s beyond +-{v:.6g}'
    return None


STATE_LIMIT_TABLE: tuple[ParamSpec, ...] = (
    ParamSpec('state_limit.position_margin', 'double', 0.0, 'the plant stops integrating once a joint is this far '
              'beyond its URDF position limits', 'rad', low=0.0, high=10.0),
    ParamSpec('state_limit.velocity_factor', 'double', 1.0, 'the plant stops integrating once |q\'| exceeds this '
              'multiple of the URDF velocity limit', '-', low=1.0, high=100.0),
)
"""Plant parameters of the state-limit stop (read-only; ``StateLimits`` takes their values)."""
