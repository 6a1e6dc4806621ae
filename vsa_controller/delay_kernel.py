"""The arithmetic of one prediction sub-step (vsa_controller.delay), compiled with numba.

Yao, Chan and Wang, Automatica 30(9), 1994, with the delay compensation of delay.py.
Between Pinocchio's forward dynamics calls a sub-step of ``DelayCompensator.predict`` is a
dozen operations on vectors of n or m entries; as numpy calls they cost more than the
dynamics. Here each side of the ABA call is one compiled loop (``force_input`` before it,
``advance`` after it), operation for operation the reference's (``delay.integrate_reference``):
the tests hold the two equal to 1e-12. Compiled on first use, cached on disk (the node
warms it up before its first state).

The one-pass path of ``DelayCompensator.observe_and_predict`` (``fused``) goes further:
the checks, q''_bar and the force over the horizon are ``prepare``, the rest of the arithmetic between its Pinocchio
calls ``observe_update`` (after RNEA), ``predict_setup`` (before the first sub-step),
``sub_step_input`` (before each ABA) and ``advance`` (after it); the matrix products
B = J^T N of (9) stay numpy's (BLAS's sums differ from a plain loop in the last bit, and
the path is to give the reference fast path's numbers bit for bit). ``errors`` is
``delay.errors_at`` for the shipped surfaces.
"""
from __future__ import annotations

import numba as nb
import numpy as np

jit = nb.njit(cache=True, error_model='numpy', nogil=True)


@jit
def pushed(B: np.ndarray, f_n: np.ndarray, f_rate: np.ndarray, s: float, i: int) -> float:
    """(B f)_i, f = min(f_n + s f_n', 0) (the contact only pushes, (8)); NaN propagates as
    in numpy's minimum."""
    acc = 0.0
    for j in range(B.shape[1]):
        x = f_n[j] + s * f_rate[j]
        f = x if (x < 0.0 or x != x) else 0.0
        acc += B[i, j] * f
    return acc


@jit
def force_input(tau_p: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_rate: np.ndarray, s: float,
                u: np.ndarray) -> None:
    """u = tau_p - B f,  f = min(f_n + s f_n', 0) (the contact only pushes, (8)), into u (n,).

    tau_p (n,) [N m] the command less the lumped torque; B = J^T N (n, m); f_n, f_n' (m,)
    [N], [N/s]; s [s] the time from the horizon's start to the sub-step's middle. NaN
    propagates as in numpy's minimum.
    """
    for i in range(B.shape[0]):
        u[i] = tau_p[i] - pushed(B, f_n, f_rate, s, i)


@jit
def advance(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, h: float) -> None:
    """One constant-acceleration sub-step in place: q+ = q + h q' + h^2/2 q'', q'+ = q' + h q''
    (n,) [rad], [rad/s], q'' [rad/s^2], h [s]."""
    c = 0.5 * h * h
    for i in range(q.shape[0]):
        q[i] = q[i] + h * qd[i] + c * qdd[i]
        qd[i] = qd[i] + h * qdd[i]



@jit
def observe_update(tau_prev: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_prev: np.ndarray, has_prev: bool,
                   Bf: np.ndarray, rnea: np.ndarray, w_hat: np.ndarray, has_w: bool, g: float,
                   w_out: np.ndarray) -> bool:
    """The end of ``DelayCompensator.observe`` after the RNEA call, into w_out (n,) [N m]:

        w = tau_prev - B f_bar - rnea,  f_bar = (f_n + f_prev) / 2 (f_n without has_prev),
        w_hat+ = w_hat + g (w - w_hat)  (w itself without has_w),

    B = J^T N (n, m) of (9) at the period's middle; rnea (n,) [N m] the model's
    M q''_bar + C q' + G. B f_bar is computed here for m = 1 (one product, as numpy's);
    for m > 1 it is given as Bf (n,) (numpy's own sum, bit for bit the reference's). False
    (w_out incomplete) when w is not finite: the estimate is then kept."""
    n, m = B.shape
    for i in range(n):
        if m == 1:
            f_bar = 0.5 * (f_n[0] + f_prev[0]) if has_prev else f_n[0]
            acc = B[i, 0] * f_bar
        else:
            acc = Bf[i]
        w = tau_prev[i] - acc - rnea[i]
        if not np.isfinite(w):
            return False
        w_out[i] = w
    if has_w:
        for i in range(n):
            w_out[i] = w_hat[i] + g * (w_out[i] - w_hat[i])
    return True


@jit
def predict_setup(f_n: np.ndarray, f_prev: np.ndarray, has_prev: bool, T: float, dT: float, f_rate: np.ndarray,
                  f_pred: np.ndarray) -> None:
    """The start of ``DelayCompensator.predict``: with has_prev the force trend
    f_n' = (f_n - f_prev) / T into f_rate (m,) [N/s] (else f_rate is given); the predicted
    force min(f_n + dT f_n', 0) (the contact only pushes, (8)) into f_pred (m,) [N]."""
    for j in range(f_n.shape[0]):
        if has_prev:
            f_rate[j] = (f_n[j] - f_prev[j]) / T
        x = f_n[j] + dT * f_rate[j]
        f_pred[j] = x if (x < 0.0 or x != x) else 0.0


@jit
def sub_step_input(tau: np.ndarray, w: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_rate: np.ndarray, s: float,
                   u: np.ndarray) -> None:
    """u = (tau - w) - B f into u (n,): ``force_input`` with the command tau (n,) [N m] and
    the lumped torque w (n,) [N m] apart (tau - w is the reference's tau_p)."""
    for i in range(B.shape[0]):
        u[i] = (tau[i] - w[i]) - pushed(B, f_n, f_rate, s, i)

@jit
def prepare(q: np.ndarray, qd: np.ndarray, f_n: np.ndarray, f_prev: np.ndarray, has_prev: bool, w_hat: np.ndarray,
            has_w: bool, qd_prev: np.ndarray, observe: bool, T: float, dT: float, qdd: np.ndarray,
            f_rate: np.ndarray, f_pred: np.ndarray) -> bool:
    """Whether q, q' (n,), f_n (m,) and, where given, f_prev (m,) and w_hat (n,) are all
    finite (the one-pass path takes only those); with observe, q''_bar = (q' - q'_prev) / T
    [rad/s^2] (the mean acceleration of the last period, ``observe``) into qdd (n,); with
    has_prev, ``predict_setup`` over the horizon dT [s] into f_rate, f_pred (m,)."""
    for i in range(q.shape[0]):
        if not (np.isfinite(q[i]) and np.isfinite(qd[i])):
            return False
        if has_w and not np.isfinite(w_hat[i]):
            return False
    for j in range(f_n.shape[0]):
        if not np.isfinite(f_n[j]) or (has_prev and not np.isfinite(f_prev[j])):
            return False
    if observe:
        for i in range(q.shape[0]):
            qdd[i] = (qd[i] - qd_prev[i]) / T
    if has_prev:
        predict_setup(f_n, f_prev, True, T, dT, f_rate, f_pred)
    return True

ERRORS_ROTATING_PLANE = 1
"""``errors`` kind: the rotating plane (33), par = (phi_mean, phi_amplitude, phi_omega, center x, y)."""
ERRORS_STATIC_PLANES = 2
"""``errors`` kind: static planes, r_p = A_p (x - origin) with the tangents A_p (p, d)."""


@jit
def errors(kind: int, par: np.ndarray, A_p: np.ndarray, origin: np.ndarray, H: np.ndarray, rows: np.ndarray,
           traj: np.ndarray, t: float, f_n: np.ndarray, f_nd: np.ndarray, out: np.ndarray) -> None:
    """e_p = r_p(x, t) - r_pd(t) (34) (p,) [m] and e_f = f_n - f_nd (m,) [N] into out (p + m,)
    (``delay.errors_at``): x (d,) [m] the tool position, the rows ``rows`` of the last
    column of its homogeneous placement H (4, 4); r_pd(t) = offset + amplitude
    cos(omega t + phase) with traj (4, p) those rows; f_nd (m,) [N] = f_nd(t)."""
    p = traj.shape[1]
    if kind == ERRORS_ROTATING_PLANE:
        phi = par[0] + par[1] * np.cos(par[2] * t)
        r_p0 = np.cos(phi) * (H[rows[0], 3] - par[3]) + np.sin(phi) * (H[rows[1], 3] - par[4])
        out[0] = r_p0 - (traj[0, 0] + traj[1, 0] * np.cos(traj[2, 0] * t + traj[3, 0]))
    else:
        for i in range(p):
            acc = 0.0
            for k in range(rows.shape[0]):
                acc += A_p[i, k] * (H[rows[k], 3] - origin[k])
            out[i] = acc - (traj[0, i] + traj[1, i] * np.cos(traj[2, i] * t + traj[3, i]))
    for j in range(f_n.shape[0]):
        out[p + j] = f_n[j] - f_nd[j]
