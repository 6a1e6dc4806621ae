"""The arithmetic of one prediction sub-step (vsa_controller.delay), compiled with numba.

Yao, Chan and Wang, Automatica 30(9), 1994, with the delay compensation of delay.py.
Between Pinocchio's forward dynamics calls a sub-step of ``DelayCompensator.predict`` is a
dozen operations on vectors of n or m entries; as numpy calls they cost more than the
dynamics. Here each side of the ABA call is one compiled loop (``force_input`` before it,
``advance`` after it), operation for operation the reference's (``delay.integrate_reference``):
the tests hold the two equal to 1e-12. Compiled on first use, cached on disk (the node
warms it up before its first state).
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
