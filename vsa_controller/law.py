"""The VSA motion and force law (11)-(25), as pure functions of arrays.

Yao, Chan and Wang, Automatica 30(9), 1994. n task coordinates r = [r_f; r_p], m of
them normal (r_f), n - m along the surfaces (r_p). Units: r_f, r_p [m], f [N],
T_r [N] (task-space generalised force, for the planar paper arm a force).
"""
from __future__ import annotations

import numpy as np


def switch(s: np.ndarray, Delta: np.ndarray | None) -> np.ndarray:
    """sgn(s) per component (24), or the boundary layer sat(s_i / Delta_i) of Remark 2."""
    if Delta is None:
        return np.sign(s)
    return np.clip(s / Delta, -1.0, 1.0)


def design_functions(Y_1: np.ndarray, Y_2: np.ndarray, beta_hat: np.ndarray, D_f: np.ndarray, e_f: np.ndarray,
                     r_pd_dot: np.ndarray, D_p: np.ndarray, e_p: np.ndarray) -> np.ndarray:
    """z = [z_f; z_p]: z_f = Y_1(f_nd') beta_hat + Y_2(f_nd') - D_f e_f (16),
    z_p = r_pd' - D_p e_p (Section 3). Shapes: Y_1 (m, k), Y_2 (m,), e_f (m,), e_p (n-m,)."""
    return np.concatenate([Y_1 @ beta_hat + Y_2 - D_f @ e_f, r_pd_dot - D_p @ e_p])


def z1_dot(Y_1: np.ndarray, beta_hat_dot: np.ndarray, Y_1_dd: np.ndarray, beta_hat: np.ndarray,
           Y_2_dd: np.ndarray, D_f: np.ndarray, K_e_hat: np.ndarray, r_f_dot: np.ndarray, f_nd_dot: np.ndarray,
           r_pd_ddot: np.ndarray, D_p: np.ndarray, e_p_dot: np.ndarray) -> np.ndarray:
    """The computable part z_1' of z' (21):

        z_1f' = Y_1(f_nd') beta_hat' + Y_1(f_nd'') beta_hat + Y_2(f_nd'') - D_f (^K_e r_f' - f_nd')
        z_1p' = r_pd'' - D_p e_p'

    (the force derivative f_n' = K_e r_f' is not measured; ^K_e stands in for K_e).
    """
    z1f = Y_1 @ beta_hat_dot + Y_1_dd @ beta_hat + Y_2_dd - D_f @ (K_e_hat @ r_f_dot - f_nd_dot)
    return np.concatenate([z1f, r_pd_ddot - D_p @ e_p_dot])


def delta_z2(D_f: np.ndarray, delta_Ke: np.ndarray, r_f_dot: np.ndarray, n: int) -> np.ndarray:
    """delta_z2 = [|D_f| delta_Ke |r_f'|; 0] (22), the bound on |z_2'| = |D_f dK_e r_f'|. (n,)."""
    out = np.zeros(n)
    out[:r_f_dot.size] = np.abs(D_f) @ delta_Ke @ np.abs(r_f_dot)
    return out


def robust_bound(delta_H: np.ndarray, H_hat: np.ndarray, z_1_dot: np.ndarray, delta_z_2: np.ndarray,
                 delta_C: np.ndarray, z: np.ndarray, delta_G: np.ndarray, delta_Ft: np.ndarray,
                 delta_Ftilde: np.ndarray, delta_Lr: np.ndarray, f_n: np.ndarray) -> np.ndarray:
    """delta_r of (25), taken with equality (the smallest bound the theorem admits):

        delta_r = delta_H |z_1'| + (|^H| + delta_H) delta_z2 + delta_C |z| + delta_G
                  + delta_Ft + delta_F~ + delta_Lr |f_n|                             (n,) [N]
    """
    return (delta_H @ np.abs(z_1_dot) + (np.abs(H_hat) + delta_H) @ delta_z_2 + delta_C @ np.abs(z)
            + delta_G + delta_Ft + delta_Ftilde + delta_Lr @ np.abs(f_n))


def task_force(H_hat: np.ndarray, z_1_dot: np.ndarray, C_r_hat: np.ndarray, z: np.ndarray, G_r_hat: np.ndarray,
               F_t_hat: np.ndarray, L_r_hat: np.ndarray, f_n: np.ndarray, delta_r: np.ndarray, K_s: np.ndarray,
               epsilon: np.ndarray, s: np.ndarray, Delta: np.ndarray | None) -> np.ndarray:
    """T_r of (23)-(24):

        T_r = ^H z_1' + ^C_r z + ^G_r + ^F_t + ^L_r f_n - T_d - K_s s - eps sgn(s),
        (T_d)_i = (delta_r)_i sgn(s_i),

    with every sgn replaced by sat(s/Delta) when Delta is given (Remark 2). (n,) [N].
    """
    w = switch(s, Delta)
    return (H_hat @ z_1_dot + C_r_hat @ z + G_r_hat + F_t_hat + L_r_hat @ f_n
            - delta_r * w - K_s @ s - epsilon * w)


def reaching_time_bound(lambda_min_K_s: float, epsilon: float, k_upper: float, V_0: float) -> float:
    """t_r of (26): (2 / c_3) ln(1 + (c_3 / c_4) sqrt(V_0)), c_3 = 2 lambda_min(K_s) / k'',
    c_4 = eps sqrt(2 / k'') (27); k'' the upper bound of H (Property 1). [s]"""
    c3 = 2.0 * lambda_min_K_s / k_upper
    c4 = epsilon * np.sqrt(2.0 / k_upper)
    return 2.0 / c3 * np.log1p(c3 / c4 * np.sqrt(V_0))


def reaching_envelope(t: np.ndarray, lambda_min_K_s: float, epsilon: float, k_lower: float, k_upper: float,
                      V_0: float) -> np.ndarray:
    """The bound (28) on ||s(t)||: sqrt(2/k') [(sqrt(V_0) + c_4/c_3) e^{-c_3 t / 2} - c_4/c_3],
    with k' the lower bound of H; clipped at 0 after the reaching time."""
    c3 = 2.0 * lambda_min_K_s / k_upper
    c4 = epsilon * np.sqrt(2.0 / k_upper)
    env = np.sqrt(2.0 / k_lower) * ((np.sqrt(V_0) + c4 / c3) * np.exp(-c3 * np.asarray(t) / 2.0) - c4 / c3)
    return np.maximum(env, 0.0)
