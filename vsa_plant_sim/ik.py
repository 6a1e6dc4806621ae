"""Numerical position inverse kinematics, for any arm given its forward kinematics.

Damped least squares (Levenberg-Marquardt) on the tool position: with e = x* - x(q),

    dq = J^T (J J^T + lambda^2 I)^-1 e,      q <- q + dq,

J (3, n) = dx/dq. Which solution it finds (e.g. which elbow) is set by the seed q_0.
Pure numpy: the caller passes x(q) and J(q) as functions.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

TOL_POSITION = 1e-12
"""[m] convergence threshold on |x* - x(q)|: far below any force-relevant length
(1e-12 m is 5e-9 N at k_e = 5000 N/m), and above the double-precision round-off of a
forward kinematics of links ~0.5 m long (~1e-16 m)."""


def solve_position_ik(fk: Callable[[np.ndarray], np.ndarray],
                      jacobian: Callable[[np.ndarray], np.ndarray],
                      x_target: np.ndarray, q_0: np.ndarray, *,
                      tol: float = TOL_POSITION, damping: float = 1e-4,
                      max_iterations: int = 200) -> np.ndarray:
    """q (n,) [rad] with fk(q) = x_target (3,) [m], found from the seed q_0 (n,).

    ``fk(q)`` -> (3,) tool position; ``jacobian(q)`` -> (3, n) its derivative. Raises
    ValueError naming the target, seed and residual when it does not converge (target out
    of reach, or a seed too far away).
    """
    q = np.array(q_0, dtype=float)
    x_target = np.asarray(x_target, dtype=float)
    err = x_target - fk(q)
    for _ in range(max_iterations):
        if np.linalg.norm(err) < tol:
            return q
        J = jacobian(q)
        step = J.T @ np.linalg.solve(J @ J.T + damping ** 2 * np.eye(3), err)
        q = q + step
        err = x_target - fk(q)
    if np.linalg.norm(err) < tol:
        return q
    raise ValueError(f'inverse kinematics to {x_target.tolist()} from initial.q_guess '
                     f'{np.asarray(q_0).tolist()} did not converge: residual '
                     f'{float(np.linalg.norm(err)):.3g} m after {max_iterations} iterations')
