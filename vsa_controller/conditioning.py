"""Measurement conditioning for the robust VSA law: first-order low-pass filters and the
bound on what their lag hides.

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
