"""The controller node's whole law call in one compiled call (vsa_controller.lean_step).

Yao, Chan and Wang, Automatica 30(9), 1994. ``LeanStep.measure`` then the adaptation's
veto then ``LeanStep.step`` / ``predicted_step`` are six compiled calls with Python between
them: checks, records, buffers. In the node, with the caches cold after the wait for the
next state, that Python cost as much as the kernels (about 40 us of the law's 100 us on
the paper arm). Here the same kernels run in the same order on the same arrays inside one
compiled function, so the numbers are bit for bit those of the separate calls
(test/test_lean_step.py holds them equal on random states):

``answer``: the tool's placement (``chain_kernel.tool_placement``), f_n of (9) from the
wrench (``fast_kernel.normal_force``), the veto of (17)'s adaptation (``freeze``), then
the step (4)-(7), (10)-(25), (17) at the measurement (``chain_kernel.step_terms``,
``fast_kernel.vsa_step``).

``predicted_answer``: the same measurement with the errors e_p of (34) and e_f = f_n -
f_nd at it (``delay_kernel.errors``), the disturbance estimate and the prediction d
periods ahead (``chain_kernel.observe_predict``, vsa_controller.delay), and the step at
the prediction.

Each returns a status: negative when a kernel did not answer (a non-finite input, a fault
of the step), and the node then takes the public path, which answers or reports it.

numba's on-disk cache checks the source of this file only: after a change to a kernel
these call, clear ``__pycache__`` (the equality tests fail on a stale cache).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from . import chain_kernel as CK
from . import delay_kernel as DK
from . import fast_kernel as K

jit = nb.njit(cache=True, error_model='numpy', nogil=True, no_rewrites=True)

#: status: the prediction did not answer (observe_predict's 0: a non-finite input)
NO_PREDICTION = -1
#: status: the step did not answer (vsa_step's fault or bad input: the reference step reports it)
NO_STEP = -2


@jit
def freeze(stale, age_ok, f_n, contact_threshold):
    """Whether (17) must not adapt this step: plausibility.adaptation_allowed's verdict on a
    trusted wrench (stale: the wrench is not this state's; age_ok: its age is within
    gate.wrench_max_age) negated. Adapts only while every f_n_i (m,) [N] is finite and
    <= -contact_threshold (in contact); never with m = 0."""
    if stale or not age_ok or f_n.shape[0] == 0:
        return True
    for j in range(f_n.shape[0]):
        v = f_n[j]
        if not np.isfinite(v) or not v <= -contact_threshold:
            return True
    return False


@jit
def answer(m_ints, m_floats, m_J6, m_H, ints, floats, terms, q, qd, force, t, rows, surface_kind, surface_par,
           stale, age_ok, contact_threshold, M_raw, C_raw, G_raw, s_coef, rho_coef, J6, dJ6, x3, perm, step_rows,
           step_kind, step_par, geo, traj_p, traj_f, basis, K_f0, g, T, effort_limits, beta_hat, f_n, flags, out):
    """The step at the measurement (module docstring): f_n (m,) [N] of (9) into ``f_n``,
    whether adaptation froze into flags[0] (1.0 / 0.0), the step's output vector into
    ``out``. m_ints, m_floats, m_J6, m_H: the arm and buffers of the measurement's pass.
    Returns 0, or NO_STEP."""
    CK.tool_placement(m_ints, m_floats, q, m_J6, m_H)
    K.normal_force(m_H, force, rows, surface_kind, surface_par, f_n.shape[0], t, f_n)
    frozen = freeze(stale, age_ok, f_n, contact_threshold)
    flags[0] = 1.0 if frozen else 0.0
    CK.step_terms(ints, floats, q, qd, terms)
    status = K.vsa_step(M_raw, C_raw, G_raw, s_coef, rho_coef, J6, dJ6, x3, perm, step_rows, step_kind, step_par,
                        geo, traj_p, traj_f, basis, K_f0, g, T, effort_limits, q, qd, f_n, t, beta_hat, frozen, out)
    return 0 if status == K.STATUS_OK else NO_STEP


@jit
def predicted_answer(m_ints, m_floats, m_J6, m_H, ints, floats, terms, q, qd, force, t, f_nd, rows, surface_kind,
                     surface_par, e_kind, e_par, A_p, origin, rows_c, traj, stale, age_ok, contact_threshold,
                     f_prev, f_rate, w_hat, has_w, qd_prev, tau_prev, observe, gain, sent, substeps, n_kind, n_par,
                     N_given, M_raw, C_raw, G_raw, s_coef, rho_coef, J6, dJ6, x3, perm, step_rows, step_kind,
                     step_par, geo, traj_p, traj_f, basis, K_f0, g, T, effort_limits, beta_hat, f_n, e, q1, qd1,
                     f_pred, w_out, x, flags, out):
    """The step at the measurement predicted d = len(sent) periods ahead (module
    docstring): f_n into ``f_n``, e_p, e_f at the measurement into ``e`` (n,), the freeze
    into flags[0], the prediction into q1, qd1, f_pred, the estimate into w_out, the step's
    output into ``out``. Returns observe_predict's status (1 + 2 when w_out holds a new
    estimate + 4), NO_PREDICTION or NO_STEP."""
    CK.tool_placement(m_ints, m_floats, q, m_J6, m_H)
    K.normal_force(m_H, force, rows, surface_kind, surface_par, f_n.shape[0], t, f_n)
    DK.errors(e_kind, e_par, A_p, origin, m_H, rows_c, traj, t, f_n, f_nd, e)
    frozen = freeze(stale, age_ok, f_n, contact_threshold)
    flags[0] = 1.0 if frozen else 0.0
    status = CK.observe_predict(m_ints, m_floats, q, qd, f_n, f_prev, True, f_rate, w_hat, has_w, qd_prev, tau_prev,
                                observe, gain, t, T, sent, substeps, n_kind, n_par, N_given, rows_c, q1, qd1, f_pred,
                                w_out, x)
    if not status & 4:
        return NO_PREDICTION
    CK.step_terms(ints, floats, q1, qd1, terms)
    t1 = t + sent.shape[0] * T
    done = K.vsa_step(M_raw, C_raw, G_raw, s_coef, rho_coef, J6, dJ6, x3, perm, step_rows, step_kind, step_par,
                      geo, traj_p, traj_f, basis, K_f0, g, T, effort_limits, q1, qd1, f_pred, t1, beta_hat, frozen,
                      out)
    return status if done == K.STATUS_OK else NO_STEP


@jit
def _max_abs_above(v, limit):
    """smallvec.max_abs(v) > limit: the largest |v_i| that is not NaN (0.0 when none)."""
    best = 0.0
    for i in range(v.shape[0]):
        if abs(v[i]) > best:
            best = abs(v[i])
    return best > limit


@jit
def quiet(e_p, e_f, f_n, f_nd, out, s_at, flags_at, n, Delta, by_Delta, stale, delay, lim):
    """Whether no condition of the supervisor holds on a step that did not fault
    (supervisor.supervise's common step, its verdict unchanged by any timer): e_p (n-m,),
    e_f, f_n, f_nd (m,) as the supervisor judges them, the step's s (n,) at out[s_at:] and
    its saturated, contact_lost flags at out[flags_at], out[flags_at + 1]; Delta (n,) the
    layer the sliding condition is judged by (by_Delta; else lim[3] = max_s for every
    entry); lim = max_e_p, max_f_n, max_e_f, max_s, max_delay. The same comparisons, in the
    same precision, as supervise (NaN: never above a limit, never outside)."""
    if _max_abs_above(e_p, lim[0]) or _max_abs_above(f_n, lim[1]) or _max_abs_above(e_f, lim[2]):
        return False
    for i in range(n):
        bound = Delta[i] if by_Delta else lim[3]
        if abs(out[s_at + i]) > bound:
            return False
    if out[flags_at] != 0.0 or out[flags_at + 1] != 0.0:
        return False
    wants_contact = False
    for j in range(f_nd.shape[0]):
        if f_nd[j] < 0.0:
            wants_contact = True
    return not (wants_contact and (stale or delay > lim[4]))
