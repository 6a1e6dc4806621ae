"""Measurement conditioning for the robust VSA law: first-order low-pass filters, the
velocity from the joint positions, and the bound on what their lag hides.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994: the paper's law (23) feeds q' and f_n
straight into s = r' - z (11), (16), so sensor noise reaches the torque through the
high-gain terms K_s s and (eps + delta_r) sat(s/Delta). A sliding-mode law must not be fed
a lagged signal blindly either: the lag is a model error, so it is bounded and put into
delta_r (see ``vsa_controller.robust``).

The filter is the first-order low-pass y' = (x - y)/tau_c, tau_c = 1/(2 pi f_c),
discretised exactly for its pole at period T and fed the newest sample:

    y_k = y_k-1 + alpha (x_k - y_k-1),   alpha = 1 - exp(-T/tau_c)                  (F)

It starts at the first sample (y_0 = x_0), so it adds no start transient.

Lag bound. With e_k = y_k - x_k, (F) gives e_k = (1 - alpha) (e_k-1 - (x_k - x_k-1)). For
samples of a signal with |x'| <= x'_max, |x_k - x_k-1| <= T x'_max, so from e_0 = 0

    |y_k - x_k| <= (1 - alpha)/alpha T x'_max  (<= tau_c x'_max)                    (L)

with equality in the limit for a ramp. (1 - alpha)/alpha periods is the filter's DC group
delay, the lag the margins count. White noise of standard deviation sigma leaves
sigma sqrt(alpha / (2 - alpha)) after the filter.

Velocity from positions. The joint positions q carry far less noise than the measured q'
(an encoder against a differentiated or tachometer signal; in this project's plant q has
none), and their backward difference is the mean of q' over the last period:

    v_k = (q_k - q_k-1)/T = (1/T) int_{t_k-1}^{t_k} q'(s) ds,
    |v_k - q'(t_k)| <= (1/T) int q''_max (t_k - s) ds = T/2 q''_max                       (D)

with equality for a constant q''. Its phase is exactly -omega T/2: a delay of half a period
at every frequency. The law uses the blend q'_c = w v_k + (1 - w) y_k (y the low-pass (F)
of the measured q', w = ``robust.qd_from_q``): by the triangle inequality its lag is at
most (w/2 + (1 - w)(1 - alpha)/alpha) T q''_max, and since both parts have unit gain at
DC its DC group delay is the same weighted sum w/2 + (1 - w)(1 - alpha)/alpha periods
(H = w H_D + (1 - w) H_F = 1 - j omega T (w l_D + (1 - w) l_F) + O(omega^2)), the lag the
margins count. Position noise of standard deviation sigma_q would give sigma_q sqrt(2)/T
in v_k (an encoder quantum dq at most dq/T): w = 0 keeps the measured q' alone.
"""
from __future__ import annotations

import numpy as np


def time_constant(cutoff: float) -> float:
    """tau_c = 1 / (2 pi f_c) [s] of a first-order low-pass with cut-off f_c [Hz]."""
    return 1.0 / (2.0 * np.pi * cutoff)


def smoothing(cutoff: float, T: float) -> float:
    """alpha = 1 - exp(-T / tau_c) of (F)."""
    return float(-np.expm1(-T / time_constant(cutoff)))


def low_pass(y_prev: np.ndarray, x: np.ndarray, alpha: float) -> np.ndarray:
    """One step of (F), y_k = y_k-1 + alpha (x_k - y_k-1) (any shape)."""
    return y_prev + alpha * (np.asarray(x, dtype=float) - y_prev)


def lag_periods(cutoff: float, T: float) -> float:
    """The filter's DC group delay (1 - alpha)/alpha, in periods (counted by the margins)."""
    a = smoothing(cutoff, T)
    return (1.0 - a) / a


def lag_bound(cutoff: float, T: float, rate_max: np.ndarray | float) -> np.ndarray:
    """(L): the bound (1 - alpha)/alpha T x'_max on |y_k - x_k| for |x'| <= rate_max."""
    return lag_periods(cutoff, T) * T * np.asarray(rate_max, dtype=float)


DIFFERENCE_LAG_PERIODS = 0.5
"""The delay of the backward difference (D), in periods (its phase is -omega T/2)."""


def backward_difference(q_prev: np.ndarray, q: np.ndarray, T: float) -> np.ndarray:
    """v_k = (q_k - q_k-1)/T of (D) (any shape) [rad/s for q in rad, T in s]."""
    return (np.asarray(q, dtype=float) - np.asarray(q_prev, dtype=float)) / T


def blend_lag_periods(w: float, cutoff: float, T: float) -> float:
    """DC group delay w/2 + (1 - w)(1 - alpha)/alpha [periods] of the blend
    w v_k + (1 - w) y_k of (D) and (F) (w in [0, 1])."""
    return w * DIFFERENCE_LAG_PERIODS + (1.0 - w) * lag_periods(cutoff, T)
