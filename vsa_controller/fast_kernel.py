"""The VSA step compiled with numba: model sums, task space, law and adaptation in one call.

Yao, Chan and Wang, Automatica 30(9), 1994. A line-by-line transcription of the reference
path (robot_model.RobotModel.evaluate, surfaces, task_space.task_space, controller
VSAController.step_reference with law and adaptation) over plain arrays, for any n
joints, m surfaces and k compliance parameters. The reference stays the definition; the
tests hold this one equal to it to 1e-12. Inputs that the reference turns into a fault
(non-finite measurement, singular J_q, non-finite torque) return a status instead, and
the caller answers them with the reference path.

Joint-space inputs are Pinocchio's raw outputs in Pinocchio's joint order: perm[a] is the
Pinocchio index of our joint a (robot_model). The gains arrive packed in one vector
(fast_step.pack_gains, same order as unpack_gains below).

Small dense linear algebra is written out in loops: numba's own ``np.linalg`` and ``@``
call SciPy's LAPACK/BLAS, which this package does not depend on, and the matrices are
tiny (n <= 6), so loops cost no more than a library call. They live in this file
because numba's on-disk cache is invalidated only by changes to the file that defines
the cached function, not to callees in other files.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .task_space import SIGMA_MIN_SINGULAR

# -- small dense linear algebra (results equal numpy's to rounding) ----------------------
#: numba options shared by every compiled function of the step: on-disk cache (a fresh
#: process loads the machine code instead of compiling it), numpy's float semantics
#: (x / 0 gives inf or nan as in the reference path, no ZeroDivisionError), and no
#: fusing of array expressions into one loop each (each fused expression is compiled on
#: its own: about a quarter of the first compile; unfused, each operation's loop is
#: compiled once and shared, at a cost of about 1 us per step for the temporaries).
jit = nb.njit(cache=True, error_model='numpy', nogil=True, no_rewrites=True)

#: Jacobi sweeps before sigma_min gives up (each sweep squares the off-diagonal error;
#: 2 x 2 needs one or two, 6 x 6 about six).
_MAX_SWEEPS = 60


@jit
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B for A (p, r), B (r, q)."""
    p, r = A.shape
    q = B.shape[1]
    out = np.zeros((p, q))
    for i in range(p):
        for k in range(r):
            a = A[i, k]
            for j in range(q):
                out[i, j] += a * B[k, j]
    return out


@jit
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for A (p, r), x (r,)."""
    p, r = A.shape
    out = np.zeros(p)
    for i in range(p):
        acc = 0.0
        for k in range(r):
            acc += A[i, k] * x[k]
        out[i] = acc
    return out


@jit
def transpose(A: np.ndarray) -> np.ndarray:
    """A^T as a new C-ordered array."""
    p, r = A.shape
    out = np.empty((r, p))
    for i in range(p):
        for j in range(r):
            out[j, i] = A[i, j]
    return out


@jit
def inv(A: np.ndarray) -> np.ndarray:
    """A^-1 (p, p) by Gauss-Jordan elimination with partial pivoting; all nan when a
    pivot is exactly zero (the callers test conditioning before they invert)."""
    p = A.shape[0]
    a = A.copy()
    X = np.eye(p)
    for c in range(p):
        piv = c
        for r in range(c + 1, p):
            if abs(a[r, c]) > abs(a[piv, c]):
                piv = r
        if a[piv, c] == 0.0:
            X[:, :] = np.nan
            return X
        if piv != c:
            for j in range(p):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
                X[c, j], X[piv, j] = X[piv, j], X[c, j]
        d = a[c, c]
        for j in range(p):
            a[c, j] /= d
            X[c, j] /= d
        for r in range(p):
            if r != c:
                f = a[r, c]
                if f != 0.0:
                    for j in range(p):
                        a[r, j] -= f * a[c, j]
                        X[r, j] -= f * X[c, j]
    return X


@jit
def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b, A (p, p) (via inv: p is at most a few)."""
    return mv(inv(A), b)


@jit
def sigma_min(A: np.ndarray) -> float:
    """The smallest singular value of A (p, p), by one-sided Jacobi rotations (Hestenes):
    rotate column pairs until all are orthogonal; the column norms are then the singular
    values, to high relative accuracy. nan if A is not finite."""
    p = A.shape[0]
    for i in range(p):
        for j in range(p):
            if not np.isfinite(A[i, j]):
                return np.nan
    U = A.copy()
    eps = np.finfo(np.float64).eps
    for _ in range(_MAX_SWEEPS):
        rotated = False
        for j in range(p - 1):
            for k in range(j + 1, p):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(p):
                    alpha += U[i, j] * U[i, j]
                    beta += U[i, k] * U[i, k]
                    gamma += U[i, j] * U[i, k]
                if abs(gamma) <= eps * np.sqrt(alpha * beta) or gamma == 0.0:
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for i in range(p):
                    uj, uk = U[i, j], U[i, k]
                    U[i, j] = c * uj - s * uk
                    U[i, k] = s * uj + c * uk
        if not rotated:
            break
    smallest = np.inf
    for j in range(p):
        norm = 0.0
        for i in range(p):
            norm += U[i, j] * U[i, j]
        smallest = min(smallest, np.sqrt(norm))
    return smallest


@jit
def is_positive_definite(A: np.ndarray) -> bool:
    """Whether the symmetric part (A + A^T) / 2 of A (p, p) is positive definite: every
    Cholesky pivot > 0 (the same test as lambda_min > 0, up to rounding at lambda = 0)."""
    p = A.shape[0]
    L = np.zeros((p, p))
    for j in range(p):
        d = 0.5 * (A[j, j] + A[j, j])
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, p):
            v = 0.5 * (A[i, j] + A[j, i])
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    return True



STATUS_OK, STATUS_BAD_INPUT, STATUS_SINGULAR, STATUS_BAD_TORQUE = 0, 1, 2, 3

#: How the kernel gets the surface geometry (4)-(5): from the caller's surface.evaluate
#: (any Surface, packed by fast_step.pack_geometry), or computed here for the two shipped
#: surfaces (their parameters packed by fast_step.pack_surface).
SURFACE_GIVEN, SURFACE_ROTATING_PLANE, SURFACE_STATIC_PLANES = 0, 1, 2

#: Trailing scalars of the output vector (after the arrays, fast_step.OUTPUT_LAYOUT).
N_OUTPUT_SCALARS = 3


@jit
def all_finite(x: np.ndarray) -> bool:
    for v in x.ravel():
        if not np.isfinite(v):
            return False
    return True


# -- (1), (10): the estimate and its bounds from the per-body terms ----------------------
@jit
def model_terms(M_raw, C_raw, G_raw, s_coef, rho_coef, perm):
    """^M = sum_b s_b M_b, delta_M = sum_b rho_b |M_b| and likewise C, G (robot_model).

    M_raw, C_raw: (B, n, n), G_raw: (B, n), Pinocchio order, one entry per evaluated
    model b (crba fills the upper triangle only); s_coef, rho_coef: (B,) its weights.
    Returns M, C, delta_M, delta_C (n, n) and G, delta_G (n,) in our joint order.
    """
    B, n = G_raw.shape
    M = np.zeros((n, n))
    C = np.zeros((n, n))
    G = np.zeros(n)
    dM = np.zeros((n, n))
    dC = np.zeros((n, n))
    dG = np.zeros(n)
    for b in range(B):
        s_b, rho_b = s_coef[b], rho_coef[b]
        for a in range(n):
            pa = perm[a]
            G[a] += s_b * G_raw[b, pa]
            if rho_b != 0.0:
                dG[a] += rho_b * abs(G_raw[b, pa])
            for c in range(n):
                pc = perm[c]
                Mb = M_raw[b, pa, pc] if pa <= pc else M_raw[b, pc, pa]   # mirror the upper triangle
                Cb = C_raw[b, pa, pc]
                M[a, c] += s_b * Mb
                C[a, c] += s_b * Cb
                if rho_b != 0.0:
                    dM[a, c] += rho_b * abs(Mb)
                    dC[a, c] += rho_b * abs(Cb)
    return M, C, G, dM, dC, dG


@jit
def tool_kinematics(J6, dJ6, x3, perm, rows):
    """x (d,), J, J' (d, n) from the tool frame's 6 x n Jacobian, its time variation
    (LOCAL_WORLD_ALIGNED, Pinocchio order) and its position (3,): workspace rows only."""
    d, n = rows.size, perm.size
    x = np.empty(d)
    J = np.empty((d, n))
    J_dot = np.empty((d, n))
    for i in range(d):
        x[i] = x3[rows[i]]
        for a in range(n):
            J[i, a] = J6[rows[i], perm[a]]
            J_dot[i, a] = dJ6[rows[i], perm[a]]
    return x, J, J_dot


# -- (2)-(5), (33)-(34): the surfaces ----------------------------------------------------
@jit
def rotating_plane(par, x, x_dot, t):
    """surfaces.RotatingPlane.evaluate; par = (phi_mean, phi_amplitude, phi_omega, center x, y)."""
    a, w = par[1], par[2]
    phi = par[0] + a * np.cos(w * t)
    dphi = -a * w * np.sin(w * t)
    ddphi = -a * w * w * np.cos(w * t)
    c, s = np.cos(phi), np.sin(phi)
    p0, p1 = x[0] - par[3], x[1] - par[4]
    # (element by element: the same products and sums as the 2-vector forms)
    J_r = np.empty((2, 2))
    J_r[0, 0], J_r[0, 1], J_r[1, 0], J_r[1, 1] = -s, c, c, s
    r = np.empty(2)
    r[0], r[1] = -s * p0 + c * p1, c * p0 + s * p1
    v_t = np.empty(2)
    v_t[0], v_t[1] = dphi * -r[1], dphi * r[0]
    r_dot_0 = -s * x_dot[0] + c * x_dot[1] + v_t[0]          # r' = J_r x' + v_t
    r_dot_1 = c * x_dot[0] + s * x_dot[1] + v_t[1]
    v_t_dot = np.empty(2)
    v_t_dot[0] = ddphi * -r[1] + dphi * -r_dot_1
    v_t_dot[1] = ddphi * r[0] + dphi * r_dot_0
    J_r_dot = np.empty((2, 2))
    J_r_dot[0, 0], J_r_dot[0, 1], J_r_dot[1, 0], J_r_dot[1, 1] = dphi * -c, dphi * -s, dphi * -s, dphi * c
    N = np.empty((2, 1))
    N[0, 0], N[1, 0] = -s, c
    return r, J_r, v_t, J_r_dot, v_t_dot, N


@jit
def static_planes(par, x, m):
    """surfaces.StaticPlanes.evaluate; par = (J_r row-major (d*d), origin (d))."""
    d = x.size
    J_r = par[:d * d].copy().reshape((d, d))
    r = mv(J_r, x - par[d * d:d * d + d])
    N = transpose(J_r[:m].copy())
    return r, J_r, np.zeros(d), np.zeros((d, d)), np.zeros(d), N


@jit
def given_geometry(geo, n, m):
    """Unpack fast_step.pack_geometry: r (n), J_r (n, n), v_t (n), J_r' (n, n), v_t' (n), N (n, m)."""
    o = 0
    r = geo[o:o + n].copy()
    o += n
    J_r = geo[o:o + n * n].copy().reshape((n, n))
    o += n * n
    v_t = geo[o:o + n].copy()
    o += n
    J_r_dot = geo[o:o + n * n].copy().reshape((n, n))
    o += n * n
    v_t_dot = geo[o:o + n].copy()
    o += n
    N = geo[o:o + n * m].copy().reshape((n, m))
    return r, J_r, v_t, J_r_dot, v_t_dot, N


@jit
def trajectory(tr, t):
    """trajectories.CosineTrajectory at t: tr (4, p) = offset, amplitude, omega, phase rows;
    the position, velocity and acceleration (p,) each, element by element (the same
    products as the array forms, without their temporaries)."""
    p = tr.shape[1]
    pos, vel, acc = np.empty(p), np.empty(p), np.empty(p)
    for i in range(p):
        arg = tr[2, i] * t + tr[3, i]
        c, s = np.cos(arg), np.sin(arg)
        pos[i] = tr[0, i] + tr[1, i] * c
        vel[i] = -tr[1, i] * tr[2, i] * s
        acc[i] = -tr[1, i] * tr[2, i] ** 2 * c
    return pos, vel, acc


# -- the gains ----------------------------------------------------------------------------
@jit
def unpack_gains(g, n, m, k):
    """The gains (gains.Gains) from fast_step.pack_gains' vector, as views into it."""
    p = n - m
    o = 0
    K_s = g[o:o + n * n].reshape((n, n))
    o += n * n
    epsilon = g[o:o + n]
    o += n
    D_f = g[o:o + m * m].reshape((m, m))
    o += m * m
    D_p = g[o:o + p * p].reshape((p, p))
    o += p * p
    Gamma = g[o:o + k * k].reshape((k, k))
    o += k * k
    Delta = g[o:o + n]
    o += n
    beta_0 = g[o:o + k]
    o += k
    beta_min = g[o:o + k]
    o += k
    beta_max = g[o:o + k]
    o += k
    K_e_hat = g[o:o + m * m].reshape((m, m))
    o += m * m
    delta_Ke = g[o:o + m * m].reshape((m, m))
    o += m * m
    mu_max = g[o:o + m]
    o += m
    b_v = g[o:o + n]
    o += n
    b_c = g[o:o + n]
    o += n
    b_d = g[o:o + n]
    o += n
    sigma, threshold = g[o], g[o + 1]
    sat, adaptive, projection, from_K_f = g[o + 2] != 0.0, g[o + 3] != 0.0, g[o + 4] != 0.0, g[o + 5] != 0.0
    return (K_s, epsilon, D_f, D_p, Gamma, Delta, beta_0, beta_min, beta_max, K_e_hat, delta_Ke, mu_max,
            b_v, b_c, b_d, sigma, threshold, sat, adaptive, projection, from_K_f)


# -- the step -----------------------------------------------------------------------------
@jit
def vsa_step(M_raw, C_raw, G_raw, s_coef, rho_coef, J6, dJ6, x3, perm, rows,
             surface_kind, surface_par, geo, traj_p, traj_f, basis, K_f0, g, T, effort_limits,
             q, qd, f_n, t, beta_hat, freeze, out):
    """One VSA step (controller module docstring) into ``out``; returns a STATUS_ code.

    out (fast_step.OUTPUT_LAYOUT): tau (n), next beta_hat (k), e_p (n-m), e_f (m), s, z,
    z_1', delta_r, r, r', T_r, tau_raw (n each), K_f_hat (m*m), saturated, contact_lost,
    sigma_min. On a non-zero status ``out`` is not complete.
    """
    n, m, k = perm.size, f_n.size, beta_hat.size
    if not (all_finite(q) and all_finite(qd) and all_finite(f_n)):
        return STATUS_BAD_INPUT
    (K_s, epsilon, D_f, D_p, Gamma, Delta, beta_0, beta_min, beta_max, K_e_hat_const, delta_Ke, mu_max,
     b_v, b_c, b_d, sigma, threshold, sat, adaptive, projection, from_K_f) = unpack_gains(g, n, m, k)

    # (1), (10): the estimated model, its bounds, the kinematics
    M, C, G, dM, dCq, dGq = model_terms(M_raw, C_raw, G_raw, s_coef, rho_coef, perm)
    x, J, J_dot = tool_kinematics(J6, dJ6, x3, perm, rows)

    # (2)-(5): task coordinates of the known surfaces
    if surface_kind == SURFACE_ROTATING_PLANE:
        r, J_r, v_t, J_r_dot, v_t_dot, N = rotating_plane(surface_par, x, mv(J, qd), t)
    elif surface_kind == SURFACE_STATIC_PLANES:
        r, J_r, v_t, J_r_dot, v_t_dot, N = static_planes(surface_par, x, m)
    else:
        r, J_r, v_t, J_r_dot, v_t_dot, N = given_geometry(geo, n, m)

    # (5): J_q = J_r J and J_q' = J_r' J + J_r J'; singular J_q -> fault
    J_q = mm(J_r, J)
    J_q_dot = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            a = 0.0
            b = 0.0
            for l_ in range(n):
                a += J_r_dot[i, l_] * J[l_, j]
                b += J_r[i, l_] * J_dot[l_, j]
            J_q_dot[i, j] = a + b
    sv_min = sigma_min(J_q)
    if not (np.isfinite(sv_min) and sv_min >= SIGMA_MIN_SINGULAR):
        return STATUS_SINGULAR
    J_q_inv = inv(J_q)
    Jit = transpose(J_q_inv)

    # (7): H, C_r, G_r, F_t
    H = mm(mm(Jit, M), J_q_inv)
    C_r = mm(mm(Jit, C), J_q_inv) - mm(mm(H, J_q_dot), J_q_inv)
    G_r = mv(Jit, G)
    F_t = np.empty(n)
    r_dot = np.empty(n)
    for i in range(n):
        h = 0.0
        c_ = 0.0
        v = 0.0
        for j in range(n):
            h += H[i, j] * v_t_dot[j]
            c_ += C_r[i, j] * v_t[j]
            v += J_q[i, j] * qd[j]
        F_t[i] = -h - c_
        r_dot[i] = v + v_t[i]

    # (10): the bounds in task space
    aJit, aJi = np.abs(Jit), np.abs(J_q_inv)
    delta_H = mm(mm(aJit, dM), aJi)
    delta_C = mm(mm(aJit, dCq), aJi) + mm(mm(aJit, dM), np.abs(mm(mm(J_q_inv, J_q_dot), J_q_inv)))
    delta_G = mv(aJit, dGq)
    delta_Ft = np.empty(n)
    delta_Ftilde = np.empty(n)
    for i in range(n):
        h = 0.0
        c_ = 0.0
        f = 0.0
        for j in range(n):
            h += delta_H[i, j] * abs(v_t_dot[j])
            c_ += delta_C[i, j] * abs(v_t[j])
            f += aJit[i, j] * (b_v[j] * abs(qd[j]) + b_c[j] + b_d[j])
        delta_Ft[i] = h + c_
        delta_Ftilde[i] = f

    # (9): ^L_r = J_r^-T N and delta_Lr from the tangent projectors P_i
    J_r_inv = inv(J_r)
    L_r = mm(transpose(J_r_inv), N)
    delta_Lr = np.empty((n, m))
    for i in range(m):
        P_i = np.eye(n)
        for a in range(n):
            for c in range(n):
                P_i[a, c] -= N[a, i] * N[c, i]
        PJ = mm(P_i, J_r_inv)
        for j in range(n):
            acc = 0.0
            for a in range(n):
                acc += PJ[a, j] * PJ[a, j]
            delta_Lr[j, i] = mu_max[i] * np.sqrt(acc)

    # errors e_p = r_p - r_pd, e_f = f_n - f_nd
    r_pd, r_pd_dot, r_pd_ddot = trajectory(traj_p, t)
    f_nd, f_nd_dot, f_nd_ddot = trajectory(traj_f, t)
    e_p = r[m:] - r_pd
    e_p_dot = r_dot[m:] - r_pd_dot
    e_f = f_n - f_nd

    # (15): Y_1(f')[i, l] = (E_l f')_i, Y_2(f') = K_f0 f'
    Y_1 = np.zeros((m, k))
    Y_1_dd = np.zeros((m, k))
    for l_ in range(k):
        for i in range(m):
            for j in range(m):
                Y_1[i, l_] += basis[l_, i, j] * f_nd_dot[j]
                Y_1_dd[i, l_] += basis[l_, i, j] * f_nd_ddot[j]
    Y_2 = mv(K_f0, f_nd_dot)
    Y_2_dd = mv(K_f0, f_nd_ddot)

    # (17) with sigma-modification and projection (Remark 2)
    rate = np.zeros(k)
    if adaptive and not freeze:
        drive = mv(transpose(Y_1), e_f)
        if sigma != 0.0:
            drive = drive + sigma * (beta_hat - beta_0)
        rate = -mv(Gamma, drive)
        if projection:
            for l_ in range(k):
                pushes_out = ((beta_hat[l_] <= beta_min[l_] and rate[l_] < 0.0)
                              or (beta_hat[l_] >= beta_max[l_] and rate[l_] > 0.0))
                if pushes_out:
                    rate[l_] = 0.0
        beta = beta_hat
    elif adaptive:
        beta = beta_hat
    else:
        beta = beta_0

    # (16): z = [Y_1 beta_hat + Y_2 - D_f e_f; r_pd' - D_p e_p]; (11): s = r' - z
    # (the matrix-vector products written as loops into the results: the same sums in the
    # same order as mv, without a temporary per product)
    p_dim = n - m
    z = np.empty(n)
    s = np.empty(n)
    for i in range(m):
        y = 0.0
        for l_ in range(k):
            y += Y_1[i, l_] * beta[l_]
        d = 0.0
        for j in range(m):
            d += D_f[i, j] * e_f[j]
        z[i] = y + Y_2[i] - d
    for i in range(p_dim):
        d = 0.0
        for j in range(p_dim):
            d += D_p[i, j] * e_p[j]
        z[m + i] = r_pd_dot[i] - d
    for i in range(n):
        s[i] = r_dot[i] - z[i]

    # (15): K_f_hat; (21): ^K_e constant or ^K_f^-1
    K_f_hat = K_f0.copy()
    for l_ in range(k):
        K_f_hat += beta[l_] * basis[l_]
    K_e_hat = K_e_hat_const
    if from_K_f and is_positive_definite(K_f_hat):
        K_e_hat = inv(K_f_hat)

    # (21): z_1' = [Y_1 beta_hat' + Y_1(f'') beta_hat + Y_2(f'') - D_f (^K_e r_f' - f_nd'); r_pd'' - D_p e_p']
    z_1_dot = np.empty(n)
    u = np.empty(m)                       # ^K_e r_f' - f_nd'
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += K_e_hat[i, j] * r_dot[j]
        u[i] = acc - f_nd_dot[i]
    for i in range(m):
        a1 = 0.0
        for l_ in range(k):
            a1 += Y_1[i, l_] * rate[l_]
        a2 = 0.0
        for l_ in range(k):
            a2 += Y_1_dd[i, l_] * beta[l_]
        d = 0.0
        for j in range(m):
            d += D_f[i, j] * u[j]
        z_1_dot[i] = a1 + a2 + Y_2_dd[i] - d
    for i in range(p_dim):
        d = 0.0
        for j in range(p_dim):
            d += D_p[i, j] * e_p_dot[j]
        z_1_dot[m + i] = r_pd_ddot[i] - d

    # (22): delta_z2 = [|D_f| delta_Ke |r_f'|; 0]
    dz2 = np.zeros(n)
    for i in range(m):
        acc = 0.0
        for j in range(m):
            e = 0.0
            for l_ in range(m):
                e += abs(D_f[i, l_]) * delta_Ke[l_, j]
            acc += e * abs(r_dot[j])
        dz2[i] = acc

    # (25): delta_r = delta_H |z_1'| + (|H| + delta_H) delta_z2 + delta_C |z| + delta_G
    #       + delta_Ft + delta_Ftilde + delta_Lr |f_n|
    # (23)-(24): T_r = H z_1' + C_r z + G_r + F_t + L_r f_n - (delta_r + epsilon) w - K_s s,
    #       w = sgn(s) or sat(s / Delta) (Remark 2)
    delta_r = np.empty(n)
    T_r = np.empty(n)
    for i in range(n):
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a7 = 0.0
        h1 = 0.0
        h2 = 0.0
        h5 = 0.0
        ks = 0.0
        for j in range(n):
            a1 += delta_H[i, j] * abs(z_1_dot[j])
            a2 += (abs(H[i, j]) + delta_H[i, j]) * dz2[j]
            a3 += delta_C[i, j] * abs(z[j])
            h1 += H[i, j] * z_1_dot[j]
            h2 += C_r[i, j] * z[j]
            ks += K_s[i, j] * s[j]
        for j in range(m):
            a7 += delta_Lr[i, j] * abs(f_n[j])
            h5 += L_r[i, j] * f_n[j]
        delta_r[i] = a1 + a2 + a3 + delta_G[i] + delta_Ft[i] + delta_Ftilde[i] + a7
        if sat:                                  # (numpy's min/max: a nan stays a nan)
            w_i = np.minimum(np.maximum(s[i] / Delta[i], -1.0), 1.0)
        else:
            w_i = np.sign(s[i])
        T_r[i] = (h1 + h2 + G_r[i] + F_t[i] + h5
                  - delta_r[i] * w_i - ks - epsilon[i] * w_i)

    # tau = J_q^T T_r, saturated at the effort limits
    tau_raw = mv(transpose(J_q), T_r)
    if not all_finite(tau_raw):
        return STATUS_BAD_TORQUE
    saturated = False
    contact_lost = False
    o = 0
    for a in range(n):
        lim = effort_limits[a]
        out[o + a] = min(max(tau_raw[a], -lim), lim)
        saturated = saturated or abs(tau_raw[a]) > lim
    o += n

    # forward Euler of (17) over one sample, projected
    for l_ in range(k):
        b_next = beta[l_] + T * rate[l_]
        if adaptive and projection:
            b_next = min(max(b_next, beta_min[l_]), beta_max[l_])
        out[o + l_] = b_next
    o += k
    for i in range(m):
        contact_lost = contact_lost or (f_nd[i] < 0.0 and abs(f_n[i]) < threshold)

    for v in (e_p, e_f, s, z, z_1_dot, delta_r, r, r_dot, T_r, tau_raw, K_f_hat.ravel()):
        out[o:o + v.size] = v
        o += v.size
    out[o] = 1.0 if saturated else 0.0
    out[o + 1] = 1.0 if contact_lost else 0.0
    out[o + 2] = sv_min
    return STATUS_OK


# -- the node's other per-period calls --------------------------------------------------
@jit
def hold_torque(G_raw, perm, qd, damping, effort_limits, out):
    """controller.hold_torque: tau = ^G(q) - damping q' with nan -> 0 and +-inf -> the
    limit (numpy.nan_to_num then clip), into out (n,). G_raw (n,) in Pinocchio order."""
    for a in range(perm.size):
        v = G_raw[perm[a]] - damping * qd[a]
        lim = effort_limits[a]
        out[a] = 0.0 if np.isnan(v) else min(max(v, -lim), lim)


@jit
def normal_force(R, force_tool, rows, surface_kind, surface_par, m, t, out):
    """controller.force_from_wrench for the shipped surfaces: F = R F_tool (workspace
    rows), N the unit normals at t, f_n (m,) from N^T N f_n = N^T F (9), into out."""
    d = rows.size
    F = np.empty(d)
    for i in range(d):
        acc = 0.0
        for j in range(3):
            acc += R[rows[i], j] * force_tool[j]
        F[i] = acc
    if surface_kind == SURFACE_ROTATING_PLANE:
        phi = surface_par[0] + surface_par[1] * np.cos(surface_par[2] * t)
        N = np.array([[-np.sin(phi)], [np.cos(phi)]])
    else:
        N = transpose(surface_par[:d * d].copy().reshape((d, d))[:m].copy())
    Nt = transpose(N)
    out[:] = mv(inv(mm(Nt, N)), mv(Nt, F))
