"""The arithmetic of one prediction sub-step (vsa_controller.delay), compiled with numba.

Yao, Chan and Wang, Automatica 30(9), 1994, with the delay compensation of delay.py.
Between Pinocchio's forward dynamics calls a sub-step of ``DelayCompensator.predict`` is a
dozen operations on vectors of n or m entries; as numpy calls they cost more than the
dynamics. Here each side of the ABA call is one compiled loop (``force_input`` before it,
``advance`` after it), operation for operation the reference's (``delay.integrate_reference``):
the tests hold the two equal to 1e-12. Compiled on first use, cached on disk (the node
warms it up before its first state).

The one-pass path of ``DelayCompensator.observe_and_predict`` (``fused``) goes further:
everything between its Pinocchio calls is one of ``observe_update`` (after RNEA),
``predict_setup`` (before the first sub-step), ``sub_step_input`` (before each ABA) and
``advance`` (after it), with the normals N of the paper's rotating plane (33)-(34) and
B = J^T N of (9) computed inside.
"""
from __future__ import annotations

import numba as nb
import numpy as np

jit = nb.njit(cache=True, error_model='numpy', nogil=True)


@jit
def force_input(tau_p: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_rate: np.ndarray, s: float,
                u: np.ndarray) -> None:
    """u = tau_p - B f,  f = min(f_n + s f_n', 0) (the contact only pushes, (8)), into u (n,).

    tau_p (n,) [N m] the command less the lumped torque; B = J^T N (n, m); f_n, f_n' (m,)
    [N], [N/s]; s [s] the time from the horizon's start to the sub-step's middle. NaN
    propagates as in numpy's minimum.
    """
    n, m = B.shape
    for i in range(n):
        acc = 0.0
        for j in range(m):
            x = f_n[j] + s * f_rate[j]
            f = x if (x < 0.0 or x != x) else 0.0
            acc += B[i, j] * f
        u[i] = tau_p[i] - acc


@jit
def advance(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, h: float) -> None:
    """One constant-acceleration sub-step in place: q+ = q + h q' + h^2/2 q'', q'+ = q' + h q''
    (n,) [rad], [rad/s], q'' [rad/s^2], h [s]."""
    c = 0.5 * h * h
    for i in range(q.shape[0]):
        q[i] = q[i] + h * qd[i] + c * qdd[i]
        qd[i] = qd[i] + h * qdd[i]


NORMALS_GIVEN = 0
"""``normals`` kind: N is given (static planes, or a surface evaluated in Python)."""
NORMALS_ROTATING_PLANE = 1
"""``normals`` kind: the rotating plane of (33), par = (phi_mean, phi_amplitude, phi_omega)."""


@jit
def normals(kind: int, par: np.ndarray, t: float, N_given: np.ndarray, N: np.ndarray) -> None:
    """N (d, m) the unit normals at t [s] into N: the rotating plane's row r_f of J_r (34)
    with phi(t) = phi_mean + phi_amplitude cos(phi_omega t) (33) (kind NORMALS_ROTATING_PLANE),
    else a copy of N_given (d, m)."""
    if kind == NORMALS_ROTATING_PLANE:
        phi = par[0] + par[1] * np.cos(par[2] * t)
        N[0, 0] = -np.sin(phi)
        N[1, 0] = np.cos(phi)
    else:
        for k in range(N.shape[0]):
            for j in range(N.shape[1]):
                N[k, j] = N_given[k, j]


@jit
def force_map(J6: np.ndarray, rows: np.ndarray, N: np.ndarray, B: np.ndarray) -> None:
    """B = J^T N (n, m) into B: J the rows ``rows`` (d,) of the tool Jacobian J6 (6, n)
    (LOCAL_WORLD_ALIGNED), N (d, m) the normals; the joint torque of F = N f_n is B f_n (9)."""
    d, m = N.shape
    for i in range(J6.shape[1]):
        for j in range(m):
            acc = 0.0
            for k in range(d):
                acc += J6[rows[k], i] * N[k, j]
            B[i, j] = acc


@jit
def observe_update(tau_prev: np.ndarray, J6: np.ndarray, rows: np.ndarray, kind: int, par: np.ndarray, t: float,
                   N_given: np.ndarray, N: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_prev: np.ndarray,
                   has_prev: bool, rnea: np.ndarray, w_hat: np.ndarray, has_w: bool, g: float,
                   w_out: np.ndarray) -> bool:
    """The end of ``DelayCompensator.observe`` after the RNEA call, into w_out (n,) [N m]:

        w = tau_prev - J^T N f_bar - rnea,  f_bar = (f_n + f_prev) / 2 (f_n without has_prev),
        w_hat+ = w_hat + g (w - w_hat)  (w itself without has_w),

    N at t [s] (``normals``), B = J^T N (``force_map``, into B); rnea (n,) [N m] the
    model's M q''_bar + C q' + G. False (w_out incomplete) when w is not finite: the
    estimate is then kept."""
    normals(kind, par, t, N_given, N)
    force_map(J6, rows, N, B)
    n, m = B.shape
    for i in range(n):
        acc = 0.0
        for j in range(m):
            f_bar = 0.5 * (f_n[j] + f_prev[j]) if has_prev else f_n[j]
            acc += B[i, j] * f_bar
        w = tau_prev[i] - acc - rnea[i]
        if not np.isfinite(w):
            return False
        w_out[i] = w
    if has_w:
        for i in range(n):
            w_out[i] = w_hat[i] + g * (w_out[i] - w_hat[i])
    return True


@jit
def predict_setup(J6: np.ndarray, rows: np.ndarray, kind: int, par: np.ndarray, t: float, N_given: np.ndarray,
                  N: np.ndarray, B: np.ndarray, f_n: np.ndarray, f_prev: np.ndarray, has_prev: bool, T: float,
                  dT: float, f_rate: np.ndarray, f_pred: np.ndarray) -> None:
    """The start of ``DelayCompensator.predict``: N at t [s] (mid-horizon; ``normals``) and
    B = J^T N at the measurement (``force_map``) into N, B; with has_prev the force trend
    f_n' = (f_n - f_prev) / T into f_rate (m,) [N/s] (else f_rate is given); the predicted
    force min(f_n + dT f_n', 0) (the contact only pushes, (8)) into f_pred (m,) [N]."""
    normals(kind, par, t, N_given, N)
    force_map(J6, rows, N, B)
    for j in range(f_n.shape[0]):
        if has_prev:
            f_rate[j] = (f_n[j] - f_prev[j]) / T
        x = f_n[j] + dT * f_rate[j]
        f_pred[j] = x if (x < 0.0 or x != x) else 0.0


@jit
def sub_step_input(tau: np.ndarray, w: np.ndarray, J6: np.ndarray, rows: np.ndarray, N: np.ndarray,
                   B: np.ndarray, remap: bool, f_n: np.ndarray, f_rate: np.ndarray, s: float,
                   u: np.ndarray) -> None:
    """u = (tau - w) - B f into u (n,), ``force_input`` with the command tau (n,) [N m] and
    the lumped torque w (n,) [N m] apart; with remap B = J^T N is first recomputed from J6
    (6, n) at the sub-step's q (``force_map``, into B)."""
    if remap:
        force_map(J6, rows, N, B)
    n, m = B.shape
    for i in range(n):
        acc = 0.0
        for j in range(m):
            x = f_n[j] + s * f_rate[j]
            f = x if (x < 0.0 or x != x) else 0.0
            acc += B[i, j] * f
        u[i] = (tau[i] - w[i]) - acc
