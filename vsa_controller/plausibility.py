"""Plausibility gates on the controller's inputs: a sample the law must never believe.

The VSA law (Yao, Chan and Wang, Automatica 30(9), 1994) takes q, q' and f_n at face value:
one wrench sample of 1e20 N saturates tau and throws the compliance estimate of (17) to a
projection bound in a single step; q = 1e20 rad commands full torque. These gates decide,
before a step, whether a sample is physically possible:

- joint state: q within the URDF position limits plus ``gate.position_margin``, |q'| within
  ``gate.velocity_factor`` times the URDF velocity limits;
- wrench: each force component within ``gate.force_range`` (the sensor's range), each
  moment component within ``gate.torque_range``;
- stamp: finite, >= 0, strictly after the last accepted stamp (unless the node's clock went
  back too: a plant reset), and within [t_now - ``gate.stamp_past``, t_now +
  ``gate.stamp_future``] of the node's clock;
- adaptation (17) only on a trusted wrench of the answered state's stamp (at most
  ``gate.wrench_max_age`` older) while in contact (every f_n_i <= -contact_threshold).

Each check returns None for a plausible sample, else a reason naming the field and value.
A rejected sample is answered like a missing one (never by a command computed from it).
No rclpy; the limits come from the URDF through Pinocchio.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from vsa_shared.param_check import ParamSpec, check_value
from vsa_shared.paths import resolve

PREFIX = 'gate.'

GATE_TABLE: tuple[ParamSpec, ...] = (
    ParamSpec('gate.position_margin', 'double', 0.1, 'accepted distance of q beyond the URDF position limits',
              'rad', low=0.0, high=10.0),
    ParamSpec('gate.velocity_factor', 'double', 1.5, "accepted |q'| as a multiple of the URDF velocity limits",
              '-', low=1.0, high=100.0),
    ParamSpec('gate.force_range', 'double', 200.0, 'force sensor range: largest accepted |F_x|, |F_y|, |F_z|',
              'N', low=0.0, low_open=True, high=1.0e6),
    ParamSpec('gate.torque_range', 'double', 20.0, 'largest accepted |M_x|, |M_y|, |M_z| of the wrench',
              'N m', low=0.0, low_open=True, high=1.0e6),
    ParamSpec('gate.stamp_check_clock', 'bool', True,
              "check stamps against the node's clock (needs the plant's /clock with use_sim_time)"),
    ParamSpec('gate.stamp_past', 'double', 0.5, "oldest accepted stamp before the node's clock", 's',
              low=0.0, timer=True),
    ParamSpec('gate.stamp_future', 'double', 0.05, "latest accepted stamp after the node's clock "
              '(a /clock message taken after the state it belongs to)', 's', low=0.0, timer=True),
    ParamSpec('gate.wrench_max_age', 'double', 0.0, 'adaptation only on a wrench at most this much older '
              'than the answered joint state (0: the same stamp)', 's', low=0.0, timer=True),
    ParamSpec('gate.max_consecutive_rejects', 'int', 20, 'consecutive rejected samples after which the '
              'input counts as failed (reported once; for the supervisor)', '-', low=1, high=1_000_000),
)
GATE_SPECS: dict[str, ParamSpec] = {s.name: s for s in GATE_TABLE}
STAMP_TOL = 1e-9
"""[s] stamps are integer nanoseconds: two stamps closer than this are the same."""


@dataclass(frozen=True)
class GateLimits:
    """Validated limits of the gates (frozen).

    joints: the n joint names (order of every array); q_min, q_max (n,) [rad] and
    qd_max (n,) [rad/s] the URDF's limits (inf where the URDF gives none); the gate.*
    parameters of GATE_TABLE without the prefix.
    """

    joints: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    position_margin: float = 0.1
    velocity_factor: float = 1.5
    force_range: float = 200.0
    torque_range: float = 20.0
    stamp_check_clock: bool = True
    stamp_past: float = 0.5
    stamp_future: float = 0.05
    wrench_max_age: float = 0.0
    max_consecutive_rejects: int = 20

    def __post_init__(self) -> None:
        n = len(self.joints)
        for label in ('q_min', 'q_max', 'qd_max'):
            a = np.asarray(getattr(self, label), dtype=float)
            if a.shape != (n,) or np.any(np.isnan(a)):
                raise ValueError(f'{label}: {a!r} must be {n} numbers (one per joint of {list(self.joints)})')
            object.__setattr__(self, label, a)
        if np.any(self.q_min > self.q_max):
            raise ValueError(f'q_min: {self.q_min.tolist()!r} must not exceed q_max {self.q_max.tolist()!r}')
        if np.any(self.qd_max <= 0):
            raise ValueError(f'qd_max: {self.qd_max.tolist()!r} must be > 0 (inf: no limit)')
        for spec in GATE_TABLE:
            field = spec.name[len(PREFIX):]
            object.__setattr__(self, field, check_value(spec, getattr(self, field)))
        # the bounds of check_joint_state as Python floats, for its fast accept path
        object.__setattr__(self, '_q_lo', (self.q_min - self.position_margin).tolist())
        object.__setattr__(self, '_q_hi', (self.q_max + self.position_margin).tolist())
        object.__setattr__(self, '_qd_max', (self.velocity_factor * self.qd_max).tolist())
        object.__setattr__(self, '_force_bounds', (self.force_range,) * 3)       # (and check_wrench's)
        object.__setattr__(self, '_torque_bounds', (self.torque_range,) * 3)


def urdf_joint_limits(urdf_path: str, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_min, q_max (n,) [rad] and qd_max (n,) [rad/s] of ``joints`` from the URDF (Pinocchio).

    A missing velocity limit (Pinocchio reads 0) or position limit (a huge or infinite
    value) becomes inf: that joint is then only checked for finiteness.
    """
    model = pin.buildModelFromUrdf(str(resolve(urdf_path)))
    names = [model.names[i] for i in range(1, model.njoints)]
    unknown = [j for j in joints if j not in names]
    if unknown:
        raise ValueError(f'joints: {unknown!r} are not joints of {urdf_path} ({names})')
    idx = [model.joints[model.getJointId(j)].idx_q for j in joints]
    lo = np.array(model.lowerPositionLimit[idx], dtype=float)
    hi = np.array(model.upperPositionLimit[idx], dtype=float)
    unlimited = (lo >= hi) | (np.abs(lo) > 1e100) | (np.abs(hi) > 1e100)
    lo[unlimited], hi[unlimited] = -np.inf, np.inf
    v_idx = [model.joints[model.getJointId(j)].idx_v for j in joints]
    vmax = np.array(model.velocityLimit[v_idx], dtype=float)
    vmax[~(vmax > 0) | (vmax > 1e100)] = np.inf
    return lo, hi, vmax


def make_gate_limits(values: Mapping[str, Any], urdf_path: str, joints: Sequence[str]) -> GateLimits:
    """GateLimits from ``gate.*`` parameter values (missing: GATE_TABLE defaults) and the URDF.

    ValueError naming the field and value for an unknown name or a bad value.
    """
    unknown = [k for k in values if k not in GATE_SPECS]
    if unknown:
        raise ValueError(f'{unknown[0]}: not a gate parameter (known: {", ".join(GATE_SPECS)})')
    merged = {s.name: check_value(s, values.get(s.name, s.default)) for s in GATE_TABLE}
    q_min, q_max, qd_max = urdf_joint_limits(urdf_path, joints)
    return GateLimits(tuple(joints), q_min, q_max, qd_max,
                      **{k[len(PREFIX):]: v for k, v in merged.items()})


def _vector(label: str, v: Any, size: int) -> tuple[np.ndarray | None, str | None]:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return None, f'{label}: {v!r} is not numeric'
    if a.shape != (size,):
        return None, f'{label}: shape {a.shape} (need {size} values)'
    if not np.isfinite(a).all():          # (the common case costs one call; the reason only on failure)
        bad = np.flatnonzero(~np.isfinite(a))
        return None, f'{label}[{bad[0]}] = {a[bad[0]]!r} is not finite'
    return a, None


def _floats(v: Any, size: int) -> list[float] | None:
    """The entries of a float64 ndarray of shape (size,) as Python floats (None: any other v)."""
    if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (size,):
        return v.tolist()
    if type(v) is list and len(v) == size and all(type(x) is float for x in v):
        return v
    return None


def _within(values: list[float], lo: Sequence[float], hi: Sequence[float]) -> bool:
    """lo_i <= v_i <= hi_i for every i (False at a NaN): the gates' common case, a plain loop."""
    for v, a, b in zip(values, lo, hi):
        if not a <= v <= b:
            return False
    return True


def _below(values: list[float], bound: Sequence[float]) -> bool:
    """|v_i| <= bound_i for every i (False at a NaN)."""
    for v, b in zip(values, bound):
        if not abs(v) <= b:
            return False
    return True


def check_joint_state(limits: GateLimits, q: Any, qd: Any) -> str | None:
    """None if the joint state is plausible, else why not.

    q (n,) [rad] within [q_min - position_margin, q_max + position_margin]; q' (n,) [rad/s]
    with |q'_i| <= velocity_factor qd_max_i; both finite.
    """
    n = len(limits.joints)
    ql, qdl = _floats(q, n), _floats(qd, n)
    if ql is not None and qdl is not None and all(map(math.isfinite, ql)) and all(map(math.isfinite, qdl)) \
            and _within(ql, limits._q_lo, limits._q_hi) and _below(qdl, limits._qd_max):
        return None                 # (the common case in Python floats; a reason from the checks below)
    q, why = _vector('q', q, n)
    if why:
        return why
    qd, why = _vector('qd', qd, n)
    if why:
        return why
    lo, hi = limits.q_min - limits.position_margin, limits.q_max + limits.position_margin
    for i in range(n):
        if not lo[i] <= q[i] <= hi[i]:
            return (f'q[{limits.joints[i]}] = {q[i]:.6g} rad outside [{lo[i]:.6g}, {hi[i]:.6g}] '
                    '(URDF limits + gate.position_margin)')
    v = limits.velocity_factor * limits.qd_max
    for i in range(n):
        if abs(qd[i]) > v[i]:
            return (f'qd[{limits.joints[i]}] = {qd[i]:.6g} rad/s beyond +-{v[i]:.6g} '
                    '(URDF velocity limit x gate.velocity_factor)')
    return None


def check_wrench(limits: GateLimits, force: Any, torque: Any) -> str | None:
    """None if the wrench is plausible: force (3,) [N] with every |F_i| <= force_range and
    torque (3,) [N m] with every |M_i| <= torque_range, all finite; else why not."""
    fl, tl = _floats(force, 3), _floats(torque, 3)
    if fl is not None and tl is not None and all(map(math.isfinite, fl)) and all(map(math.isfinite, tl)) \
            and _below(fl, limits._force_bounds) and _below(tl, limits._torque_bounds):
        return None                 # (the common case in Python floats; a reason from the checks below)
    for label, v, bound, unit, name in (('force', force, limits.force_range, 'N', 'gate.force_range'),
                                        ('torque', torque, limits.torque_range, 'N m', 'gate.torque_range')):
        a, why = _vector(label, v, 3)
        if why:
            return why
        i = int(np.argmax(np.abs(a)))
        if abs(a[i]) > bound:
            return f'{label}[{"xyz"[i]}] = {a[i]:.6g} {unit} beyond +-{bound:.6g} ({name})'
    return None


def check_stamp(limits: GateLimits, t: float, t_last: float | None, t_now: float | None) -> str | None:
    """None if a sample stamped t [s] may be used, else why not.

    t_last: the stamp of the last accepted sample of the same stream (None: none yet);
    t_now: the node's clock [s] (None, or gate.stamp_check_clock false: not checked against
    the clock). t must be finite and >= 0; after t_last (by more than STAMP_TOL), except
    when the clock itself is behind t_last (a plant reset took sim time back); and in
    [t_now - stamp_past, t_now + stamp_future].
    """
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t):
        return f'stamp {t!r} is not a finite time'
    if t < 0:
        return f'stamp {t:.9g} s is negative'
    clock = limits.stamp_check_clock and t_now is not None and math.isfinite(t_now)
    if clock:
        if t > t_now + limits.stamp_future + STAMP_TOL:
            return (f'stamp {t:.9g} s is {t - t_now:.6g} s ahead of the clock {t_now:.9g} s '
                    '(gate.stamp_future)')
        if t < t_now - limits.stamp_past - STAMP_TOL:
            return f'stamp {t:.9g} s is {t_now - t:.6g} s behind the clock {t_now:.9g} s (gate.stamp_past)'
    if t_last is not None and t <= t_last + STAMP_TOL:
        clock_went_back = clock and t_now < t_last - limits.stamp_future - STAMP_TOL
        if not clock_went_back:
            return (f'stamp {t:.9g} s repeats the last one' if abs(t - t_last) <= STAMP_TOL
                    else f'stamp {t:.9g} s is before the last accepted {t_last:.9g} s')
    return None


def wrench_fresh(limits: GateLimits, t_wrench: float, t_state: float) -> bool:
    """Whether a wrench stamped t_wrench [s] is fresh enough for the joint state stamped
    t_state [s] to adapt on: its age t_state - t_wrench finite and in [0, wrench_max_age]
    (each end within STAMP_TOL)."""
    age = t_state - t_wrench
    return math.isfinite(age) and -STAMP_TOL <= age <= limits.wrench_max_age + STAMP_TOL


def adaptation_veto(limits: GateLimits, wrench_reason: str | None, t_wrench: float | None, t_state: float,
                    f_n: Any, contact_threshold: float) -> str | None:
    """None if (17) may adapt on this step, else why not.

    wrench_reason: check_wrench's verdict on the wrench used (None = trusted); t_wrench
    [s]: its stamp (None: no wrench); t_state [s]: the answered joint state's stamp; f_n
    (m,) [N]: the normal force from it (f_n < 0 pressing); contact_threshold [N]: the
    gain of that name. Adapts only on a trusted wrench no older than wrench_max_age
    while every |f_n_i| >= contact_threshold with f_n_i < 0 (in contact).
    """
    if wrench_reason is not None:
        return f'wrench not trusted: {wrench_reason}'
    if t_wrench is None:
        return 'no wrench'
    fresh = wrench_fresh(limits, t_wrench, t_state)
    fl = _floats(f_n, np.size(f_n)) if type(f_n) is np.ndarray and f_n.ndim == 1 else None
    if fl and fresh and all(map(math.isfinite, fl)) and all(x <= -contact_threshold for x in fl):
        return None                 # (the common case in Python floats; a reason from the checks below)
    if not fresh:
        return f'wrench of {t_wrench:.9g} s is not fresh for the state of {t_state:.9g} s (gate.wrench_max_age)'
    f = np.atleast_1d(np.asarray(f_n, dtype=float))
    if f.size == 0 or not np.all(np.isfinite(f)):
        return f'f_n {f.tolist()!r} is not finite'
    if np.any(f > -contact_threshold):
        return f'not in contact: f_n = {f.tolist()} N (needs <= -{contact_threshold:g} N)'
    return None


def adaptation_allowed(limits: GateLimits, wrench_reason: str | None, t_wrench: float | None, t_state: float,
                       f_n: Any, contact_threshold: float) -> bool:
    """Whether (17) may adapt this step (see :func:`adaptation_veto`); pass
    ``freeze_adaptation = not adaptation_allowed(...)`` to VSAController.step."""
    return adaptation_veto(limits, wrench_reason, t_wrench, t_state, f_n, contact_threshold) is None
