"""Task-space dynamics (6)-(7) and the error bounds (10) in task space.

Yao, Chan and Wang, Automatica 30(9), 1994. Multiplying (1) by J_q^-T with
r' = J_q q' + v_t (4) gives

    H r'' + C_r r' + G_r + F_t + F~ = T_r - F_r                                    (6)
    H   = J_q^-T M J_q^-1
    C_r = J_q^-T C J_q^-1 - J_q^-T M J_q^-1 J_q' J_q^-1                             (7)
    G_r = J_q^-T G,  F_t = -H v_t' - C_r v_t,  F~ = J_q^-T f~,  F_r = J_r^-T F,  T_r = J_q^-T tau

with J_q = J_r J and its total time derivative J_q' = J_r' J + J_r J'.

Bounds. With A^+ = |A| elementwise and ^* the estimates, (10) follows from the joint-space
bounds by the triangle inequality:

    delta_H  = |J_q^-T| delta_M |J_q^-1|
    delta_C  = |J_q^-T| delta_Cq |J_q^-1| + |J_q^-T| delta_M |J_q^-1 J_q' J_q^-1|
    delta_G  = |J_q^-T| delta_Gq
    delta_Ft = delta_H |v_t'| + delta_C |v_t|
    delta_F~ = |J_q^-T| delta_f~,   delta_f~ = b_v |q'| + b_c + b_d   (joint friction, disturbance)

Interaction force (9): F = N f_n + a_t f_t with N the unit normals, so the modelled part
is ^L_r = J_r^-T N and the friction part, of magnitude at most mu_max |f_n| along some unit
tangent a of surface i, is bounded by (delta_Lr)_ji = mu_max_i ||P_i (J_r^-1)_:j||, P_i the
projector onto the tangent plane of surface i. For the paper's plane this gives
^L_r = [1, 0]^T and delta_Lr = [0, mu_max]^T, the values of Section 4.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot_model import JointSpaceTerms
from .surfaces import SurfaceGeometry

#: J_q with a smallest singular value below this [m] is treated as singular.
SIGMA_MIN_SINGULAR = 1e-4


@dataclass(frozen=True)
class ModelErrorBounds:
    """Joint-level bounds that are not inertial: |f~_i| <= b_v |q'_i| + b_c + b_d.

    viscous: (n,) [N m s/rad]; coulomb: (n,) [N m]; disturbance: (n,) [N m];
    mu_max: (m,) friction coefficient bound of each surface [-].
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    disturbance: np.ndarray
    mu_max: np.ndarray


@dataclass(frozen=True)
class TaskSpaceTerms:
    """The estimated task-space model (6)-(7) at one state, with the bounds (10).

    n task coordinates, m normal ones. r, r_dot: (n,); J_q, J_q_dot, J_q_inv: (n, n);
    H, C_r: (n, n); G_r, F_t: (n,); L_r: (n, m) = ^L_r; deltas of the same shapes as their
    terms; sigma_min: smallest singular value of J_q.
    """

    r: np.ndarray
    r_dot: np.ndarray
    J_q: np.ndarray
    J_q_dot: np.ndarray
    J_q_inv: np.ndarray
    H: np.ndarray
    C_r: np.ndarray
    G_r: np.ndarray
    F_t: np.ndarray
    L_r: np.ndarray
    delta_H: np.ndarray
    delta_C: np.ndarray
    delta_G: np.ndarray
    delta_Ft: np.ndarray
    delta_Ftilde: np.ndarray
    delta_Lr: np.ndarray
    sigma_min: float


def jacobians(js: JointSpaceTerms, geo: SurfaceGeometry) -> tuple[np.ndarray, np.ndarray]:
    """J_q = J_r J (5) and its total time derivative J_q' = J_r' J + J_r J'."""
    return geo.J_r @ js.J, geo.J_r_dot @ js.J + geo.J_r @ js.J_dot


def transform(M: np.ndarray, C: np.ndarray, G: np.ndarray, J_q: np.ndarray, J_q_dot: np.ndarray,
              J_q_inv: np.ndarray, v_t: np.ndarray, v_t_dot: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """H, C_r, G_r, F_t of (7) from joint-space M, C, G (any of truth or estimate)."""
    Jit = J_q_inv.T
    H = Jit @ M @ J_q_inv
    C_r = Jit @ C @ J_q_inv - H @ J_q_dot @ J_q_inv
    G_r = Jit @ G
    F_t = -H @ v_t_dot - C_r @ v_t
    return H, C_r, G_r, F_t


def task_space(js: JointSpaceTerms, geo: SurfaceGeometry, qd: np.ndarray,
               bounds: ModelErrorBounds) -> TaskSpaceTerms:
    """The estimated task-space terms and their bounds at one state (see module docstring).

    Raises ValueError when J_q is singular (smallest singular value below
    SIGMA_MIN_SINGULAR): the task coordinates are not defined there.
    """
    J_q, J_q_dot = jacobians(js, geo)
    sv = np.linalg.svd(J_q, compute_uv=False)
    if not np.all(np.isfinite(sv)) or sv[-1] < SIGMA_MIN_SINGULAR:
        raise ValueError(f'J_q: singular configuration (smallest singular value {sv[-1]!r})')
    J_q_inv = np.linalg.inv(J_q)
    H, C_r, G_r, F_t = transform(js.M, js.C, js.G, J_q, J_q_dot, J_q_inv, geo.v_t, geo.v_t_dot)
    r_dot = J_q @ qd + geo.v_t

    aJit, aJi = np.abs(J_q_inv.T), np.abs(J_q_inv)
    delta_H = aJit @ js.delta_M @ aJi
    delta_C = aJit @ js.delta_C @ aJi + aJit @ js.delta_M @ np.abs(J_q_inv @ J_q_dot @ J_q_inv)
    delta_G = aJit @ js.delta_G
    delta_Ft = delta_H @ np.abs(geo.v_t_dot) + delta_C @ np.abs(geo.v_t)
    delta_f = bounds.viscous * np.abs(qd) + bounds.coulomb + bounds.disturbance
    delta_Ftilde = aJit @ delta_f

    J_r_inv = np.linalg.inv(geo.J_r)
    L_r = J_r_inv.T @ geo.N
    delta_Lr = np.empty_like(L_r)
    for i in range(geo.N.shape[1]):
        n_i = geo.N[:, i]
        P_i = np.eye(n_i.size) - np.outer(n_i, n_i)
        delta_Lr[:, i] = bounds.mu_max[i] * np.linalg.norm(P_i @ J_r_inv, axis=0)
    return TaskSpaceTerms(r=geo.r, r_dot=r_dot, J_q=J_q, J_q_dot=J_q_dot, J_q_inv=J_q_inv,
                          H=H, C_r=C_r, G_r=G_r, F_t=F_t, L_r=L_r, delta_H=delta_H, delta_C=delta_C,
                          delta_G=delta_G, delta_Ft=delta_Ft, delta_Ftilde=delta_Ftilde,
                          delta_Lr=delta_Lr, sigma_min=float(sv[-1]))
