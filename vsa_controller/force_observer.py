"""Model-based force observer for the robust VSA law: the contact model predicts, the
sensor corrects.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994. The paper's contact model (8),
f_n = K_e (r_f - r_fe), ties the normal force to r_f, which the law computes from the
joint positions q and the known surface geometry: q carries no noise worth the name, the
force sensor does. Once the contact phase has identified k_e (``contact_phase``) the law
knows the slope of (8) up to its stiffness interval, k_e in [k_low, k_up] with centre
^k_e and half width delta_k (``robust``, step 3), but not the offset r_fe. So the force is
predicted from the change of r_f and corrected by a first-order low-pass of the innovation
(an alpha filter with a model, per normal; ^f the estimate of f_n, all (m,) [N]):

    ^f_k^- = ^f_k-1 + ^k_e (r_f,k - r_f,k-1)            prediction by (8)
    ^f_k   = ^f_k^- + alpha_o (f_n,k - ^f_k^-)          correction, alpha_o = 1 - exp(-T/tau_o)   (O)

(tau_o = 1/(2 pi f_o), f_o = ``robust.observer_cutoff``.) For a constant ^k_e this is the
complementary filter ^f = ^k_e r_f + LP(f_n - ^k_e r_f), LP the low-pass (F) of
``conditioning`` at f_o: high frequencies from the model, low ones (the unknown r_fe and
the stiffness error) from the sensor. Written as (O) a change of ^k_e (the identification
refines it while ramping) only scales the next increments, so ^f has no jump.

Error. With e_k = ^f_k - f_n,k and f_n,k - f_n,k-1 = k_e (r_f,k - r_f,k-1) on (8), (O) gives

    e_k = (1 - alpha_o) (e_k-1 - (k_e - ^k_e) (r_f,k - r_f,k-1))

so (i) on a noiseless linear spring with ^k_e = k_e the error decays as (1 - alpha_o)^k and
is zero from the first step if it starts at zero: the observer is exact, with no lag
whatever the speed; (ii) with |k_e - ^k_e| <= delta_k the error obeys the bound

    |e_k| <= b_k,   b_k = (1 - alpha_o) (b_k-1 + delta_k |r_f,k - r_f,k-1|)                  (B)

which needs no bound on r_f' (the increments of r_f are computed, not measured); for a
steady normal speed |r_f'| it tends to (1 - alpha_o)/alpha_o T delta_k |r_f'|, the lag
bound (L) of ``conditioning`` with the stiffness error delta_k in place of the stiffness
k_up that the low-pass on f_n alone lags by: the observer lags only by what the model gets
wrong. b_k replaces the filter's lag bound in the law's (R1). White noise of standard
deviation sigma leaves sigma sqrt(alpha_o / (2 - alpha_o)) (the innovation passes (F)),
against sigma sqrt(alpha_f / (2 - alpha_f)) of the filter on f_n alone.

Start. Before k_e is identified (and in the approach) the observer is not used: it holds
^f = the filtered f_n and b = its lag bound, so the first step with ^k_e starts from
them (continuous, and (B) starts from a valid bound).

Loop. The error feeds back: the force loop moves r_f by about T D_f e per period (16), and
that move re-enters (B) through delta_k. The recursion of e then grows by at most
(1 - alpha_o)(1 + x), x = T |D_f| delta_k, per period, so alpha_o is raised where needed to

    alpha_o >= 2 x / (1 + 2 x),   i.e.  (1 - alpha_o)(1 + x) <= (1 + x)/(1 + 2 x) < 1        (O2)

(a contraction). D_f is scaled so that T |D_f| k_up <= g_f (R2 of ``robust``) and
delta_k / k_up <= rho_k / (1 + rho_k), so x <= g_f rho_k / (1 + rho_k), about 0.04 with the
defaults: (O2) binds only for a cut-off below about 5 Hz there.
"""
from __future__ import annotations

import numpy as np


def predict_correct(f_prev: np.ndarray, r_f: np.ndarray, r_f_prev: np.ndarray, k_hat: np.ndarray,
                    f_n: np.ndarray, alpha: np.ndarray | float) -> np.ndarray:
    """(O): ^f_k (m,) [N] from ^f_k-1 (m,) [N], r_f,k and r_f,k-1 (m,) [m], ^k_e (m,) [N/m],
    the measured f_n,k (m,) [N] and alpha_o (scalar or (m,))."""
    f_pred = f_prev + k_hat * (r_f - r_f_prev)
    return f_pred + alpha * (np.asarray(f_n, dtype=float) - f_pred)


def error_bound(b_prev: np.ndarray, r_f: np.ndarray, r_f_prev: np.ndarray, delta_k: np.ndarray,
                alpha: np.ndarray | float) -> np.ndarray:
    """(B): b_k (m,) [N] from b_k-1 (m,) [N], r_f,k, r_f,k-1 (m,) [m], the stiffness error
    bound delta_k (m,) [N/m] and alpha_o."""
    return (1.0 - alpha) * (b_prev + delta_k * np.abs(r_f - r_f_prev))


def loop_alpha(alpha_o: float, T: float, D_f_abs_row: np.ndarray, delta_k: np.ndarray) -> np.ndarray:
    """(O2): max(alpha_o, 2 x / (1 + 2 x)) (m,), x = T (|D_f| row sums) delta_k [-]."""
    x = T * np.asarray(D_f_abs_row, dtype=float) * np.asarray(delta_k, dtype=float)
    return np.maximum(alpha_o, 2.0 * x / (1.0 + 2.0 * x))


def steady_bound(alpha: float, T: float, delta_k: float, rate: float) -> float:
    """The limit of (B) for a steady |r_f'| = rate [m/s]: (1 - alpha)/alpha T delta_k rate [N]."""
    return (1.0 - alpha) / alpha * T * delta_k * rate
