"""The safety supervisor's verdict on a recorded run, exactly as the controller node gives it.

Yao, Chan and Wang, Automatica 30(9), 1994 guarantee tracking only inside the bounds (10),
(25); ``vsa_controller.supervisor`` trips a latched safe hold when a step leaves that
envelope. A ROS-free run (vsa_tools.fast_run.run_scenario without ``supervise``) records
what the law did with the supervisor off; this module says whether, when and why the node
would have tripped on that run: the node's supervisor input for each step
(``supervisor.input_from_step``, the function the node itself calls, with the node's
configured layer ``Delta`` if ``switching`` is 'sat', else None, the task's f_nd(t), no
stale wrench: the runner has none) fed through ``supervise`` with the limits of the run's
``supervisor.*`` controller parameters (defaults where unset).

A law whose diagnostics report their own layer or tracked force (the robust VSA law's
``Delta`` of (M3) and its contact phase's ``f_d``; ``supervisor.reported``) is judged by
them, and the recording does not hold them, so such a law is stepped again on the recorded
measurements (t, q, q', f_n): a law is a pure function of its state and measurements, so
the replay is the run itself, checked by its torques (equal to the recorded ones, else
ValueError). A law without them (the paper's law, the baselines) is judged from the recorded
e_p, e_f, s and flags, which are its diagnostics'. Only for runs with ``loop_delay`` 0 (the
study's): a delay-compensated step is computed on a predicted measurement.
"""
from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.controller import Measurement
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.laws import DEFAULT_LAW, build_law
from vsa_controller.supervisor import (
    TIMED,
    SupervisorState,
    initial_supervisor_state,
    input_from_step,
    make_limits,
    reported,
    supervise,
)

from .params_file import CONTROLLER
from .recording import Recording

#: The limit a trip reason names (SUPERVISOR_TABLE's names), in the order the supervisor checks them.
LIMITS = ('max_e_p', 'max_f_n', 'max_e_f') + tuple(f'{name}_time' for name in TIMED)
_LIMIT = re.compile(r'\b(' + '|'.join(LIMITS) + r') = ')


def trip_limit(reason: str) -> str:
    """The limit a supervisor trip reason names ('max_e_f', 'sliding_time', ...); '' for none."""
    m = _LIMIT.search(reason or '')
    return m.group(1) if m else ''


def verdict(rec: Recording) -> SupervisorState:
    """The node's supervisor state after the recorded run ``rec`` (module docstring); the
    run's parameters come from ``rec.meta['params']`` (as fast_run records them)."""
    params = rec.meta.get('params')
    if not params or CONTROLLER not in params:
        raise ValueError("recording: meta['params'] with the controller's parameters is needed")
    cp = params[CONTROLLER]
    if cp.get('loop_delay', 0):
        raise ValueError(f"loop_delay: {cp['loop_delay']!r}: the replay needs 0 (no predicted measurement)")
    ctrl, gains = build({k: v for k, v in cp.items() if k in STRUCTURAL_DEFAULTS or k in GAIN_NAMES})
    law = build_law(str(cp.get('law', DEFAULT_LAW)), cp)
    limits = make_limits({k: v for k, v in cp.items() if k.startswith('supervisor.')})
    Delta_0 = gains.Delta if gains.switching == 'sat' else None       # as the node configures it
    n, m = ctrl.dims.n, ctrl.dims.m
    t, q, qd, f_n, tau = (np.asarray(rec[k], dtype=float) for k in ('t', 'q', 'qd', 'f_n', 'tau'))
    state, sup = law.initial_state(), initial_supervisor_state()
    replay = None
    for k in range(len(rec)):
        meas = Measurement(float(t[k]), q[k], qd[k], f_n[k])
        if replay is None:                      # the first step says whether the law reports its own
            d0 = law.step(state, meas).diagnostics
            replay = reported(d0, 'Delta', n) is not None or reported(d0, 'f_d', m) is not None
        if replay:
            res = law.step(state, meas)
            if not np.array_equal(res.tau, tau[k]):
                raise ValueError(f'replay: step {k} (t = {t[k]:.4f} s) gives tau {res.tau!r}, the run '
                                 f'{tau[k]!r}: the recording is not this law on these measurements')
            diag, state = res.diagnostics, res.state
        else:
            e_p, e_f = np.asarray(rec['e_p'][k], dtype=float), np.asarray(rec['e_f'][k], dtype=float)
            diag = SimpleNamespace(e_p=e_p, e_f=e_f, s=np.asarray(rec['s'][k], dtype=float),
                                   saturated=bool(rec['saturated'][k]), contact_lost=bool(rec['contact_lost'][k]),
                                   fault=not (np.all(np.isfinite(e_p)) and np.all(np.isfinite(e_f))))
        sup = supervise(limits, sup, input_from_step(meas.t, diag, meas.f_n, ctrl.f_nd(meas.t)[0], Delta_0))
        if sup.tripped:
            break
    return sup


def trip_row(sup: SupervisorState, t0: float) -> dict[str, object]:
    """CSV fields of a verdict: supervisor_tripped, trip_limit, trip_time [s] (nan: none),
    trip_at_start (tripped on the first sample, before any command acted), trip_reason."""
    tripped = bool(sup.tripped)
    return {'supervisor_tripped': tripped, 'trip_limit': trip_limit(sup.reason) if tripped else '',
            'trip_time': float(sup.trip_time) if tripped else math.nan,
            'trip_at_start': tripped and abs(float(sup.trip_time) - t0) < 1e-9, 'trip_reason': sup.reason}
