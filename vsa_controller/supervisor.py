"""Safety supervisor: limits on a step's errors and flags that trip a latched safe hold.

Yao, Chan and Wang, Automatica 30(9), 1994 guarantee tracking only while the model
errors stay inside the bounds (10), (25) and the loop runs as designed. When that fails
(a loop delay the layer cannot absorb, a stiffness jump, a stalled input) the law keeps
commanding saturated torques. The supervisor watches each step's result and trips once
a limit of ``SUPERVISOR_TABLE`` is exceeded:

    magnitudes, at the first sample beyond:  |e_p| > max_e_p, |f_n| > max_f_n, |e_f| > max_e_f
    durations, held continuously for at least the time (sim time, the inputs' t):
        |s_i| > Delta_i (outside the boundary layer of Remark 2; |s_i| > max_s with sgn)
                                                                         sliding_time
        contact lost (the step's flag)                                   contact_lost_time
        any torque saturated                                             saturation_time
        stale wrench while the task wants contact (f_nd < 0)             wrench_stale_time
        fault (non-finite input or intermediate, singular J_q)           fault_time
        loop delay d > max_delay periods while the task wants contact    delay_time

The loop delay is the measured one of the answered state (realtime: the periods from the
state's publication to the period its command acts in; 0 in lockstep and wherever the
caller does not know it). A controller that cannot keep up answers every state many
periods late: its prediction runs over horizons it was not designed for and its commands
meet states they were not computed for. Seen on a slow, shared host: steps that took 8-10
ms instead of 0.6 (the host taking the controller's CPU), d of 6-19 for 0.1 s, and the
arm diverged before |e_p| tripped. In 60 runs that held on that host d never stayed above
5 for more than 5 ms, hence the defaults (5 periods for 20 ms).

Each law is judged by its own design (``input_from_step``): its own boundary layer and
the force it tracks when it reports them (the robust VSA law), else the configured Delta
and the task's f_nd.

Latched: once tripped the state keeps its first reason and trip time whatever follows,
until the caller takes a fresh ``initial_supervisor_state()`` (in the node: an explicit
service call). While tripped the caller commands ``safe_torque``: the estimated gravity
^G(q) of (1) and joint damping, which is passive (it can only brake the arm), plus an
optional back-off force along the surface normals, on the free side only, so the hold can
never push the arm into the surface. Pure numpy, no ROS.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

from .controller import VSAController
from .smallvec import floats, max_abs

PREFIX = 'supervisor.'
"""ROS parameter names are ``supervisor.<name>``."""


@dataclass(frozen=True)
class SupervisorSpec:
    """One limit: name, meaning, unit, default, valid range [lo, hi] (bool: lo = hi = None)."""

    name: str
    meaning: str
    unit: str
    default: Any
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False

    def valid_range(self) -> str:
        if isinstance(self.default, bool):
            return 'true or false'
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"


SUPERVISOR_TABLE: tuple[SupervisorSpec, ...] = (
    SupervisorSpec('enabled', 'supervise the loop and trip into the safe hold', '-', True),
    SupervisorSpec('max_e_p', 'largest |e_p| (motion tracking error along the surface) before a trip', 'm',
                   0.005, 0.0, 10.0, True),
    SupervisorSpec('max_f_n', 'largest |f_n| (normal force, i.e. penetration k_e |r_f - r_fe|) before a trip', 'N',
                   60.0, 0.0, 1e6, True),
    SupervisorSpec('max_e_f', 'largest |e_f| (normal force error) before a trip', 'N', 20.0, 0.0, 1e6, True),
    SupervisorSpec('sliding_time', 'longest time some |s_i| stays outside the boundary layer Delta_i (or above max_s '
                   "with switching 'sgn')", 's', 0.1, 0.0, 60.0),
    SupervisorSpec('max_s', "bound on |s_i| for sliding_time when there is no boundary layer (switching 'sgn')",
                   'm/s', 0.05, 0.0, 100.0, True),
    SupervisorSpec('contact_lost_time', 'longest time contact may stay lost (|f_n| < contact_threshold while '
                   'f_nd < 0)', 's', 0.05, 0.0, 60.0),
    SupervisorSpec('saturation_time', 'longest time any torque may stay saturated at its effort limit', 's',
                   0.05, 0.0, 60.0),
    SupervisorSpec('wrench_stale_time', 'longest time the wrench may stay stale (missing or old) while the task '
                   'wants contact', 's', 0.1, 0.0, 60.0),
    SupervisorSpec('fault_time', 'longest time the step may stay faulted (non-finite input, singular J_q)', 's',
                   0.05, 0.0, 60.0),
    SupervisorSpec('max_delay', 'largest loop delay d of the answered state (the measured one; realtime) for '
                   'delay_time', 'periods', 5.0, 0.0, 1e6),
    SupervisorSpec('delay_time', 'longest time the loop delay may stay above max_delay while the task wants contact',
                   's', 0.02, 0.0, 60.0),
    SupervisorSpec('hold_damping', 'joint damping of the safe hold', 'N m s/rad', 2.0, 0.0, 1e4),
    SupervisorSpec('backoff_force', 'force of the safe hold along each surface normal, to the free side; 0 = off',
                   'N', 2.0, 0.0, 1e3),
    SupervisorSpec('backoff_distance', 'the back-off fades linearly to zero as r_f goes from 0 to this distance '
                   'to the free side (then damping alone brings the arm to rest)', 'm', 0.01, 0.0, 1.0, True),
)
SUPERVISOR_NAMES = tuple(spec.name for spec in SUPERVISOR_TABLE)
_SPECS = {spec.name: spec for spec in SUPERVISOR_TABLE}


@dataclass(frozen=True)
class SupervisorLimits:
    """Validated limits (see SUPERVISOR_TABLE for meaning, unit and range of each)."""

    enabled: bool
    max_e_p: float
    max_f_n: float
    max_e_f: float
    sliding_time: float
    max_s: float
    contact_lost_time: float
    saturation_time: float
    wrench_stale_time: float
    fault_time: float
    max_delay: float
    delay_time: float
    hold_damping: float
    backoff_force: float
    backoff_distance: float


def make_limits(values: Mapping[str, Any] | None = None) -> SupervisorLimits:
    """Limits from ``{name: value}`` (names with or without the ``supervisor.`` prefix;
    missing names: defaults). ValueError naming the field for an unknown name or a value
    out of its range."""
    out = {spec.name: spec.default for spec in SUPERVISOR_TABLE}
    for key, value in (values or {}).items():
        name = key.removeprefix(PREFIX)
        spec = _SPECS.get(name)
        if spec is None:
            raise ValueError(f'{PREFIX}{name}: not a supervisor parameter (known: {", ".join(SUPERVISOR_NAMES)})')
        if isinstance(spec.default, bool):
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f'{PREFIX}{name}: {value!r} must be true or false')
            out[name] = bool(value)
            continue
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f'{PREFIX}{name}: {value!r} must be a number [{spec.unit}]')
        v = float(value)
        low_ok = v > spec.lo if spec.lo_open else v >= spec.lo
        if not (math.isfinite(v) and low_ok and v <= spec.hi):
            raise ValueError(f'{PREFIX}{name}: {value!r} must be in {spec.valid_range()} {spec.unit}')
        out[name] = v
    return SupervisorLimits(**out)


class SupervisorInput(NamedTuple):
    """What one control step reports at t [s] (the answered state's time, sim time).

    e_p (n-m,) [m], e_f (m,) [N], f_n, f_nd (m,) [N], s (n,) [m/s], Delta (n,) [m/s] or
    None (switching 'sgn'); saturated, contact_lost, wrench_stale, fault: the step's flags;
    delay: the loop delay d of the answered state [periods] (0: none, or not known).
    (An immutable record built once per control step: a NamedTuple, the cheapest to build.)
    """

    t: float
    e_p: np.ndarray
    e_f: np.ndarray
    f_n: np.ndarray
    f_nd: np.ndarray
    s: np.ndarray
    Delta: np.ndarray | None
    saturated: bool
    contact_lost: bool
    wrench_stale: bool
    fault: bool
    delay: float = 0.0


#: The timed conditions, in the order of SupervisorState._since.
TIMED = ('sliding', 'contact_lost', 'saturation', 'wrench_stale', 'fault', 'delay')
_NAN = float('nan')
_NAN_SINCE = (_NAN,) * len(TIMED)
"""No timed condition holding."""


@dataclass(frozen=True)
class SupervisorState:
    """tripped, the first trip's reason and its time trip_time [s] (nan while not
    tripped); _since: when each timed condition (TIMED) started to hold (nan: not now);
    _t_last: the last input's t (a step back in time restarts the timers)."""

    tripped: bool = False
    reason: str = ''
    trip_time: float = float('nan')
    _since: tuple[float, ...] = field(default=(float('nan'),) * len(TIMED), repr=False)
    _t_last: float = field(default=float('-inf'), repr=False)


def quiet_state(t: float) -> SupervisorState:
    """The state after a step at t [s] on which no condition held (every timer stopped)."""
    return SupervisorState(False, '', _NAN, _NAN_SINCE, float(t))


def initial_supervisor_state() -> SupervisorState:
    """Not tripped, no condition holding."""
    return SupervisorState()


def supervise(limits: SupervisorLimits, state: SupervisorState, inp: SupervisorInput) -> SupervisorState:
    """The supervisor state after one step's input (module docstring). Latched: a tripped
    state is returned unchanged."""
    if state.tripped or not limits.enabled:
        return state
    t = float(inp.t)
    since = list(state._since)
    if not t >= state._t_last:                       # time went back (plant reset): restart the timers
        since = [float('nan')] * len(TIMED)

    def trip(reason: str) -> SupervisorState:
        return SupervisorState(True, reason, t, tuple(since), t)

    e_p, f_n, e_f = max_abs(inp.e_p), max_abs(inp.f_n), max_abs(inp.e_f)
    if e_p > limits.max_e_p:
        return trip(f'tracking error |e_p| = {e_p:.4g} m > max_e_p = {limits.max_e_p:g} m')
    if f_n > limits.max_f_n:
        return trip(f'normal force |f_n| = {f_n:.4g} N > max_f_n = {limits.max_f_n:g} N')
    if e_f > limits.max_e_f:
        return trip(f'force error |e_f| = {e_f:.4g} N > max_e_f = {limits.max_e_f:g} N')

    s = floats(inp.s)
    Delta = inp.Delta
    if Delta is None:
        bound = [limits.max_s] * len(s)
    elif type(Delta) is np.ndarray and Delta.shape == (len(s),) and Delta.dtype == np.float64:
        bound = Delta.tolist()
    else:
        bound = np.broadcast_to(np.asarray(Delta, dtype=float), (len(s),)).tolist()
    outside = any(abs(si) > bi for si, bi in zip(s, bound))      # (NaN: not outside, as np.any(|s| > b))
    wants_contact = any(f < 0 for f in floats(inp.f_nd))
    holding = (outside, bool(inp.contact_lost), bool(inp.saturated), bool(inp.wrench_stale) and wants_contact,
               bool(inp.fault), inp.delay > limits.max_delay and wants_contact)
    if not any(holding):                  # (the common step: nothing holds, every timer stops)
        return quiet_state(t)
    times = (limits.sliding_time, limits.contact_lost_time, limits.saturation_time, limits.wrench_stale_time,
             limits.fault_time, limits.delay_time)
    what = ('sliding variable outside the boundary layer' if inp.Delta is not None
            else 'sliding variable above max_s', 'contact lost', 'torque saturated',
            'wrench stale while in contact', 'fault', 'loop delay above max_delay while in contact')
    for i, (now, limit) in enumerate(zip(holding, times)):
        if not now:
            since[i] = float('nan')
            continue
        if math.isnan(since[i]):
            since[i] = t
        if t - since[i] >= limit:
            detail = f' (now {inp.delay:g} periods, max_delay = {limits.max_delay:g})' if TIMED[i] == 'delay' else ''
            return trip(f'{what[i]}{detail} for {t - since[i]:.4g} s >= {TIMED[i]}_time = {limit:g} s')
    return SupervisorState(False, '', float('nan'), tuple(since), t)


def safe_torque(ctrl: VSAController, q: np.ndarray, qd: np.ndarray, t: float,
                limits: SupervisorLimits) -> np.ndarray:
    """The safe hold tau (n,) [N m], always finite and within the effort limits:

        tau = clip(^G(q) - hold_damping q') + alpha J(q)^T F_b,   F_b = N (N^T N)^-1 b,

    b_i = backoff_force clip(1 - r_f,i / backoff_distance, 0, 1) per surface (r_f of (34)
    from the known geometry: full force on and in the surface, none once the tool is
    backoff_distance clear of it), N (d, m) the unit normals at (x(q), t) pointing to the
    free side, so N^T F_b = b >= 0: the back-off pulls the tool away from every surface,
    never into one. alpha in [0, 1] is the largest that keeps tau within the limits (the
    back-off is scaled, not clipped, so its direction is kept). Gravity compensation and
    damping are passive. Non-finite q gives the damping alone; garbage gives zeros.
    """
    with np.errstate(all='ignore'):              # overflow on garbage ends in nan_to_num / the fallback
        return _safe_torque(ctrl, q, qd, t, limits)


def _safe_torque(ctrl: VSAController, q: np.ndarray, qd: np.ndarray, t: float,
                 limits: SupervisorLimits) -> np.ndarray:
    n = ctrl.dims.n
    lim = np.asarray(ctrl.effort_limits, dtype=float)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    qd = qd if qd.shape == (n,) else np.zeros(n)
    qd = np.where(np.isfinite(qd), qd, 0.0)
    damping = -limits.hold_damping * qd
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        return np.clip(np.nan_to_num(damping), -lim, lim)
    try:
        G = ctrl.model.dynamics(q, np.zeros(n))[2]
        tau_h = np.clip(np.nan_to_num(G + damping), -lim, lim)
        if limits.backoff_force <= 0:
            return tau_h
        x, J = ctrl.model.kinematics(q, np.zeros(n))[:2]
        geo = ctrl.surface.evaluate(x, np.zeros(ctrl.model.d), float(t))
        N = geo.N
        b = limits.backoff_force * np.clip(1.0 - geo.r[:N.shape[1]] / limits.backoff_distance, 0.0, 1.0)
        F_b = N @ np.linalg.solve(N.T @ N, b)
        tau_b = J.T @ F_b
        if not np.all(np.isfinite(tau_b)):
            return tau_h
        room = np.where(tau_b > 0, lim - tau_h, -lim - tau_h)
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = np.where(tau_b != 0, room / tau_b, np.inf)
        alpha = float(np.clip(np.min(ratio, initial=1.0), 0.0, 1.0))
        return np.clip(tau_h + alpha * tau_b, -lim, lim)
    except (ValueError, np.linalg.LinAlgError, RuntimeError):
        return np.clip(np.nan_to_num(damping), -lim, lim)


def reported(diagnostics: Any, name: str, size: int) -> np.ndarray | None:
    """The step's own ``name`` (size,) when the law's diagnostics report one, else None
    (a core or baseline Diagnostics has no such field; a faulted step reports an empty one)."""
    v = getattr(diagnostics, name, None)
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    return a if a.shape == (size,) else None


def input_from_step(t: float, diagnostics: Any, f_n: np.ndarray, f_nd: np.ndarray, Delta: np.ndarray | None,
                    wrench_stale: bool = False, e_p: np.ndarray | None = None,
                    e_f: np.ndarray | None = None, delay: float = 0.0) -> SupervisorInput:
    """A SupervisorInput from a step's Diagnostics (controller.Diagnostics): f_n, f_nd (m,)
    [N] as measured and desired at t; Delta (n,) or None ('sgn'); e_p, e_f override the
    diagnostics' (e.g. the errors at the measurement for a delay-compensated step); delay
    the loop delay of the answered state [periods] (0: not known).

    Every law is judged by its own design; the controller node, the ROS-free runner and the
    Monte Carlo study all build the supervisor's input here, so they judge a law alike:

    - a law whose diagnostics report their own boundary layer ``Delta`` (n,) [m/s] (the
      robust VSA law's layer chosen from the margin (M3), never thinner than the configured
      one) is judged by that layer, not by the configured ``Delta``: |s_i| beyond the layer
      the law actually used is what means the sliding condition is lost;
    - a law whose diagnostics report the force it tracks, ``f_d`` (m,) [N] (the robust VSA
      law's contact phase: the ramp to f_nd; NaN in the approach, where the normal loop
      tracks a speed and no force), is judged by e_f = f_n - f_d (NaN entries are not
      judged; from TRACK on f_d = f_nd) instead of the task's error;
    - f_nd stays the task's: it says whether the task wants contact (the stale-wrench timer).

    A law without those fields (the paper's law, the baselines) is judged by the configured
    Delta and its diagnostics' e_f, as before; a baseline whose s is NaN (no sliding
    variable) never meets the sliding condition's timer.
    """
    d = diagnostics
    own_Delta = reported(d, 'Delta', np.size(d.s)) if getattr(d, 'Delta', None) is not None else None
    f_d = reported(d, 'f_d', np.size(f_n)) if getattr(d, 'f_d', None) is not None else None
    if f_d is not None:
        e_f = np.asarray(f_n, dtype=float) - f_d
    return SupervisorInput(t=float(t), e_p=d.e_p if e_p is None else e_p, e_f=d.e_f if e_f is None else e_f,
                           f_n=np.asarray(f_n, dtype=float), f_nd=np.asarray(f_nd, dtype=float), s=d.s,
                           Delta=Delta if own_Delta is None else own_Delta, saturated=bool(d.saturated),
                           contact_lost=bool(d.contact_lost), wrench_stale=bool(wrench_stale), fault=bool(d.fault),
                           delay=float(delay))


def limits_as_params(limits: SupervisorLimits) -> dict[str, Any]:
    """``{'supervisor.<name>': value}``, the ROS parameter form of the limits."""
    return {f'{PREFIX}{f.name}': getattr(limits, f.name) for f in fields(limits)}
