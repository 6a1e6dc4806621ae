"""Adaptive robust control (ARC) in the spirit of Yao and Tomizuka (1994-1997), on the
sliding structure of Yao, Chan and Wang (Automatica 30(9), 1994).

Same switching function s = r' - z (11), design functions z (16) and model compensation
(23) as the VSA law, with three changes that make it ARC rather than VSA:

1. A smooth robust term instead of sgn: with h = delta_r (25) the bound on the uncertainty d
   of the s-dynamics H s' + C_r s = T_r - (model terms) + d,

       T_r = ^H z_1' + ^C_r z + ^G_r + ^F_t + ^L_r f_n - K_s s - h * tanh(h * s / eps_h)   (n,) [N]

   (elementwise). Since |x| - x tanh(x / e) <= kappa e for every x and e > 0 (kappa = 0.2785,
   Polycarpou and Ioannou), |d_i| <= h_i gives s_i (d_i - h_i tanh(h_i s_i / eps_h,i))
   <= h_i |s_i| - h_i s_i tanh(h_i s_i / eps_h,i) <= kappa eps_h,i, and with V = 1/2 s^T H s
   (Property 2):

       V' <= -2 lambda_min(K_s) / k'' V + kappa sum_i eps_h,i,

   an exponential approach to a ball set by eps_h (guaranteed transient and final
   tracking accuracy, ARC's robust performance) with a smooth control.
2. Discrete-time guard: the slope of the robust term at s = 0 is h^2 / eps_h; it is kept
   below gain_max by eps_h,i = max(epsilon_h,i, h_i^2 / gain_max,i), so the loop gain inside
   the layer, T H^-1 (K_s + gain), stays under the sampled-data limit (2) for the configured
   gain_max; the guarantee above then holds with this eps_h.
3. Adaptation with discontinuous projection (17): beta_hat' = Proj(-Gamma Y_1^T e_f), the
   rate zeroed where it would leave [beta_min, beta_max] (always on, beta_min > 0), so
   ^K_f stays positive definite. ^K_e in z_1' (21) follows the shared ``K_e_hat_mode``: the
   constant ``K_e_hat`` by default, since ^H D_f ^K_e acts as a gain on r_f' inside the sampled
   loop and T |^H| D_f ^K_e must stay well below 1 (about 4000 N/m for the paper's arm and
   D_f): ^K_e = ^K_f^-1 of an estimate on the projection floor beta_min destabilises stiff
   contact.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import law
from ..adaptation import adaptation_rate, project_rate
from ..controller import ControllerState, Measurement, StepResult
from ..gains import GainSpec
from .common import ModelLaw, build_model, diagnostics, finish, task_frame
from .spec import check_table

PREFIX = 'arc'
KAPPA = 0.2785
"""kappa of |x| - x tanh(x / e) <= kappa e for every x and e > 0."""

GAIN_TABLE: tuple[GainSpec, ...] = (
    GainSpec('epsilon_h', 'eps_h', 'robust performance level of the smooth term h tanh(h s / eps_h)', 'W', 'positive',
             'n', [0.05, 0.05]),
    GainSpec('gain_max', 'g_max', 'largest slope h^2 / eps_h of the robust term at s = 0 (discrete-time guard)',
             'N s/m', 'positive', 'n', [600.0, 400.0]),
)


@dataclass(frozen=True)
class ARCGains:
    """Validated arc gains: epsilon_h (n,) [W], gain_max (n,) [N s/m]."""

    epsilon_h: np.ndarray
    gain_max: np.ndarray


def robust_term(h: np.ndarray, s: np.ndarray, epsilon_h: np.ndarray, gain_max: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """h tanh(h s / eps_h) (n,) [N] with eps_h = max(epsilon_h, h^2 / gain_max) (n,) [W]."""
    eps = np.maximum(epsilon_h, h * h / gain_max)
    return h * np.tanh(h * s / eps), eps


@dataclass
class ARCLaw(ModelLaw):
    """The law of the module docstring; the VSA gains (K_s, D_f, D_p, Gamma, beta_*, bounds)
    come from the shared table, arc.* from ARCGains. State: ControllerState (beta_hat)."""

    gains: ARCGains | None = None

    def initial_state(self) -> ControllerState:
        return ControllerState(beta_hat=self.shared.beta_hat_0.copy())

    def _step(self, state: ControllerState, meas: Measurement, freeze: bool) -> StepResult:
        v, g, n = self.shared, self.gains, self.dims.n
        fr = task_frame(self.ctrl, v, meas)
        ts, P = fr.ts, self.ctrl.parameterization
        Y_1, Y_2 = P.Y_1(fr.f_nd_dot), P.Y_2(fr.f_nd_dot)
        beta = state.beta_hat
        rate = np.zeros_like(beta)
        if not freeze:
            rate = project_rate(beta, adaptation_rate(v.Gamma, Y_1, fr.e_f, beta, v.sigma, v.beta_hat_0),
                                v.beta_min, v.beta_max)
        z = law.design_functions(Y_1, Y_2, beta, v.D_f, fr.e_f, fr.r_pd_dot, v.D_p, fr.e_p)
        s = ts.r_dot - z
        K_f_hat = P.K_f(beta)
        K_e_hat = v.K_e_hat
        if v.K_e_hat_mode == 'from_K_f' and np.linalg.eigvalsh(0.5 * (K_f_hat + K_f_hat.T)).min() > 0:
            K_e_hat = np.linalg.inv(K_f_hat)
        z_1_dot = law.z1_dot(Y_1, rate, P.Y_1(fr.f_nd_ddot), beta, P.Y_2(fr.f_nd_ddot), v.D_f, K_e_hat,
                             fr.r_f_dot, fr.f_nd_dot, fr.r_pd_ddot, v.D_p, fr.e_p_dot)
        h = law.robust_bound(ts.delta_H, ts.H, z_1_dot, law.delta_z2(v.D_f, v.delta_Ke, fr.r_f_dot, n), ts.delta_C,
                             z, ts.delta_G, ts.delta_Ft, ts.delta_Ftilde, ts.delta_Lr, fr.f_n)
        smooth, _ = robust_term(h, s, g.epsilon_h, g.gain_max)
        T_r = (ts.H @ z_1_dot + ts.C_r @ z + ts.G_r + ts.F_t + ts.L_r @ fr.f_n - v.K_s @ s - smooth)
        tau, tau_raw, saturated, lost = finish(self.ctrl, v, fr, T_r)
        new_beta = np.clip(beta + self.T * rate, v.beta_min, v.beta_max)
        diag = diagnostics(self.ctrl, fr, T_r, tau_raw, saturated, lost, s=s, z=z, z_1_dot=z_1_dot, delta_r=h,
                           K_f_hat=K_f_hat)
        return StepResult(tau=tau, state=ControllerState(beta_hat=new_beta), diagnostics=diag)


def make_gains(params: Mapping[str, Any], dims) -> ARCGains:
    """arc.* gains from flat parameters (defaults for missing ones); ValueError naming the field."""
    return ARCGains(**check_table(GAIN_TABLE, PREFIX, params, dims))


def build_arc(params: Mapping[str, Any]) -> ARCLaw:
    """The law from a flat controller parameter section (structural + the VSA table, arc.*).
    ValueError when beta_min is not > 0 (the projection must keep ^K_f invertible)."""
    ctrl, shared = build_model(params)
    if np.any(shared.beta_min <= 0):
        raise ValueError(f'beta_min: {shared.beta_min.tolist()!r} must be > 0 for arc (^K_e = ^K_f^-1)')
    if np.any((shared.beta_hat_0 < shared.beta_min) | (shared.beta_hat_0 > shared.beta_max)):
        raise ValueError(f'beta_hat_0: {shared.beta_hat_0.tolist()!r} must lie in [beta_min, beta_max] for arc')
    return ARCLaw(ctrl, shared, make_gains(params, ctrl.dims))
