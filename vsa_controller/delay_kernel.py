"""The arithmetic of one prediction sub-step (vsa_controller.delay), compiled with numba.

Yao, Chan and Wang, Automatica 30(9), 1994, with the delay compensation of delay.py.
Between Pinocchio's forward dynamics calls a sub-step of ``DelayCompensator.predict`` is a
dozen operations on vectors of n or m entries; as numpy calls they cost more than the
dynamics. Here each side of the ABA call is one compiled loop (``force_input`` before it,
``advance`` after it), operation for operation the reference's (``delay.integrate_reference``):
the tests hold the two equal to 1e-12. Compiled on first use, cached on disk (the node
warms it up before its first state).

This is the split path (``observe`` then ``predict`` with ``fast``). The one-pass path of
``DelayCompensator.observe_and_predict`` (``fused``) is one call of
``chain_kernel.observe_predict``, the model calls included. ``errors`` is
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
