"""The discrete-time margin of the boundary layer, and the layer chosen from it.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994 (Remark 2 leaves Delta to the user).
Inside the layer |s_i| < Delta_i the law (23)-(24) with sat(s/Delta) is linear in s: with
W = diag((eps + delta_r) / Delta) the reaching dynamics H s' = -(K_s + W) s + (bounded
terms) become, sampled at T with the command acting d periods late,

    s_k+1 = s_k - T H^-1 (K_s + W) s_k-d.                                          (M1)

H and K_s + W are s.p.d., so T H^-1 (K_s + W) has real eigenvalues a_j >= 0 and (M1)
splits into scalar loops x_k+1 = x_k - a x_k-d. Their characteristic polynomial
z^(d+1) - z^d + a has all roots inside the unit circle exactly for

    0 < a < a_max(d) = 2 sin(pi / (2 (2 d + 1)))                                    (M2)

(2, 1, 0.618 for d = 0, 1, 2; a root crosses |z| = 1 at z = e^{i w}, w = pi/(2d+1)). A
filter lag of l periods in the loop is counted as extra delay: (M2) at d + l (for a
non-integer delay this interpolates the integer limits).

Choosing Delta. Keep the in-layer loop gain g = T rho(H^-1 (K_s + W)) <= g_max =
fraction a_max. With D_H = diag(H_ii) (each coordinate's own inertia) and
c_max = g_max / (T rho(H^-1 D_H)), any A with 0 <= A <= c_max D_H (in the s.p.d. order)
gives rho(H^-1 A) = lambda_max(H^-1/2 A H^-1/2) <= c_max rho(H^-1 D_H) = g_max / T.
(rho(H^-1 D_H) = 1 / lambda_min of the unit-diagonal D_H^-1/2 H D_H^-1/2, near 1 when H is
nearly diagonal, so each coordinate gets a loop gain in proportion to its own inertia.)
For a diagonal K_s the budget c_max H_ii is split per coordinate: K_s,i keeps its value up
to half of it (K_s,i <= c_max H_ii / 2, scaled down otherwise) and the switching part gets
the rest, W_ii <= w_i = c_max H_ii - K_s,i, so K_s + W <= c_max D_H and g <= g_max. The
thinnest Delta doing so, never thinner than the configured one, is

    Delta_i = max(Delta_0,i, (eps_i + delta_r,i) / w_i).                             (M3)

A non-diagonal K_s is scaled as a whole to at most half the budget (rho(H^-1 K_s) <=
g_max / (2 T)), and Weyl's inequality rho(H^-1 (K_s + W)) <= rho(H^-1 K_s) +
rho(H^-1 W) gives w_i = (g_max / T - rho(H^-1 K_s)) H_ii / rho(H^-1 D_H).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def delay_gain_limit(d: float) -> float:
    """a_max(d) = 2 sin(pi / (2 (2 d + 1))) of (M2); d >= 0 periods."""
    return float(2.0 * np.sin(np.pi / (2.0 * (2.0 * d + 1.0))))


def loop_gain(H: np.ndarray, A: np.ndarray, T: float) -> float:
    """T rho(H^-1 A) for s.p.d. H (n, n) [kg] and A (n, n) [N s/m]; dimensionless."""
    return float(T * np.max(np.abs(np.linalg.eigvals(np.linalg.solve(H, A)))))


@dataclass(frozen=True)
class LayerChoice:
    """Delta (n,) [m/s] of (M3), the K_s (n, n) used (scaled when needed), the in-layer gain
    g it gives (exact, after the choice) and the bound g_max it keeps."""

    Delta: np.ndarray
    K_s: np.ndarray
    gain: float
    gain_max: float


def choose_layer(H: np.ndarray, K_s: np.ndarray, epsilon: np.ndarray, delta_r: np.ndarray, Delta_0: np.ndarray,
                 T: float, gain_max: float) -> LayerChoice:
    """(M3): the thinnest Delta >= Delta_0 with T rho(H^-1 (K_s + diag((eps + delta_r)/Delta))) <= gain_max.

    H (n, n) [kg], K_s (n, n) [N s/m], epsilon, delta_r (n,) [N], Delta_0 (n,) [m/s], T [s].
    """
    D_H = np.diag(H).copy()
    rho_HD = loop_gain(H, np.diag(D_H), 1.0)
    budget = gain_max / T
    c_max = budget / rho_HD
    if np.count_nonzero(K_s - np.diag(np.diag(K_s))) == 0:
        k = np.minimum(np.diag(K_s), 0.5 * c_max * D_H)
        K_s, w = np.diag(k), c_max * D_H - k
    else:
        rho_K = loop_gain(H, K_s, 1.0)
        if rho_K > 0.5 * budget:
            K_s, rho_K = K_s * (0.5 * budget / rho_K), 0.5 * budget
        w = (budget - rho_K) * D_H / rho_HD
    Delta = np.maximum(Delta_0, (epsilon + delta_r) / w)
    gain = loop_gain(H, K_s + np.diag((epsilon + delta_r) / Delta), T)
    return LayerChoice(Delta=Delta, K_s=K_s, gain=gain, gain_max=gain_max)
