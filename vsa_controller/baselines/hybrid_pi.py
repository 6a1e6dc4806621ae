"""Hybrid position/force control (Raibert and Craig, 1981) with a PI force loop, in the
surface's task coordinates, on the estimated model of Yao, Chan and Wang (1994), (6)-(7).

The task coordinates r = [r_f; r_p] (3) already split the space into the m force-controlled
normal directions and the n - m position-controlled directions along the surfaces (the
selection matrix of Raibert and Craig is the identity split of r). The law is computed
torque with an acceleration a and, in the normal rows, a force command f_c instead of the
modelled contact force:

    a_f = -K_v_f r_f'                                       normal damping          (m,) [m/s^2]
    a_p = r_pd'' - K_d_p e_p' - K_p_p e_p                   motion along the surface (n-m,)
    f_c = f_nd - K_P_f e_f - K_I_f xi,   xi' = e_f          PI force loop            (m,) [N]
    T_r = ^H a + ^C_r r' + ^G_r + ^F_t + [f_c ; (^L_r f_n)_p]                            (n,) [N]

the normal rows get the force command f_c, the tangential rows the modelled contact force
of the measured f_n. In the normal rows (6) then reads, with ^* = * and ^L_r = [I; 0] (and the
coupling H_fp (r_p'' - a_p) left out),

    H_ff (r_f'' + K_v_f r_f') = f_c - f_n = -(1 + K_P_f) e_f - K_I_f xi.

At rest on a static spring f_n = k_e (r_f - r_fe) with a constant task-space disturbance F~
(T_r = F_r + F~) the equilibrium is exact, coupling included: e_f = 0 and
K_I_f xi = (^H a)_f - F~_f, a_p = (^H_pp)^-1 F~_p (without the integral:
e_f = ((^H a)_f - F~_f) / (1 + K_P_f)). The third-order loop H_ff s^3 + H_ff K_v_f s^2 +
(1 + K_P_f) k_e s + K_I_f k_e is stable iff K_I_f < K_v_f (1 + K_P_f) (Routh) for every
stiffness in continuous time (checked at construction); the sampled loop also needs
(1 + K_P_f) k_e T^2 / H_ff well below 1, which a stiff surface and a high K_P_f break.

Anti-windup: xi integrates only while the command is not saturated and is clipped to
|K_I_f xi| <= integral_limit; ``freeze_adaptation`` holds xi (a stale wrench).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controller import Measurement, StepResult
from ..gains import GainSpec
from .common import ModelLaw, build_model, diagnostics, finish, model_force, task_frame
from .spec import check_table

PREFIX = 'hybrid_pi'

GAIN_TABLE: tuple[GainSpec, ...] = (
    GainSpec('K_P_f', 'K_P,f', 'proportional force gain of the PI force loop', 'N/N', 'spd', 'm', [1.0]),
    GainSpec('K_I_f', 'K_I,f', 'integral force gain of the PI force loop (stable iff K_I_f < K_v_f (1 + K_P_f))',
             '1/s', 'spd', 'm', [20.0]),
    GainSpec('K_v_f', 'K_v,f', 'active damping along the normals (acceleration per normal velocity)', '1/s', 'spd',
             'm', [60.0]),
    GainSpec('K_p_p', 'K_p,p', 'motion stiffness along the surfaces (computed torque)', '1/s^2', 'spd', 'n-m',
             [1600.0]),
    GainSpec('K_d_p', 'K_d,p', 'motion damping along the surfaces (computed torque)', '1/s', 'spd', 'n-m', [80.0]),
    GainSpec('integral_limit', 'I_max', 'anti-windup clamp on the integral force term', 'N', 'positive', 'm',
             [20.0]),
)


@dataclass(frozen=True)
class HybridPIGains:
    """Validated hybrid_pi gains (see GAIN_TABLE): matrices (p, p), integral_limit (m,)."""

    K_P_f: np.ndarray
    K_I_f: np.ndarray
    K_v_f: np.ndarray
    K_p_p: np.ndarray
    K_d_p: np.ndarray
    integral_limit: np.ndarray


@dataclass(frozen=True)
class HybridPIState:
    """xi (m,) [N s], the integral of e_f; beta_hat (k,) NaN: this law has no compliance estimate."""

    xi: np.ndarray
    beta_hat: np.ndarray


@dataclass
class HybridPILaw(ModelLaw):
    """The law of the module docstring on the model and shared knowledge of ModelLaw."""

    gains: HybridPIGains | None = None

    def initial_state(self) -> HybridPIState:
        return HybridPIState(xi=np.zeros(self.dims.m), beta_hat=np.full(self.dims.k, np.nan))

    def _step(self, state: HybridPIState, meas: Measurement, freeze: bool) -> StepResult:
        g, m = self.gains, self.dims.m
        fr = task_frame(self.ctrl, self.shared, meas)
        a = np.concatenate([-g.K_v_f @ fr.r_f_dot, fr.r_pd_ddot - g.K_d_p @ fr.e_p_dot - g.K_p_p @ fr.e_p])
        f_c = fr.f_nd - g.K_P_f @ fr.e_f - g.K_I_f @ state.xi
        contact = fr.ts.L_r @ fr.f_n
        T_r = model_force(fr, a) + np.concatenate([f_c, contact[m:]])
        tau, tau_raw, saturated, lost = finish(self.ctrl, self.shared, fr, T_r)
        xi = state.xi
        if not (freeze or saturated):
            xi = xi + self.T * fr.e_f
            # |K_I xi| <= limit, componentwise in the (diagonal or full) gain's image
            integral = g.K_I_f @ xi
            xi = np.linalg.solve(g.K_I_f, np.clip(integral, -g.integral_limit, g.integral_limit))
        diag = diagnostics(self.ctrl, fr, T_r, tau_raw, saturated, lost)
        return StepResult(tau=tau, state=HybridPIState(xi=xi, beta_hat=state.beta_hat), diagnostics=diag)


def make_gains(params: Mapping[str, Any], dims) -> HybridPIGains:
    """hybrid_pi.* gains from flat parameters (defaults for missing ones); ValueError naming the field."""
    g = HybridPIGains(**check_table(GAIN_TABLE, PREFIX, params, dims))
    # Routh: H s^3 + H K_v s^2 + (1 + K_P) k_e s + K_I k_e, per normal direction (the diagonals)
    kv, kp, ki = np.diag(g.K_v_f), np.diag(g.K_P_f), np.diag(g.K_I_f)
    if np.any(ki >= kv * (1.0 + kp)):
        raise ValueError(f'{PREFIX}.K_I_f: {ki.tolist()!r} must be below K_v_f (1 + K_P_f) = '
                         f'{(kv * (1.0 + kp)).tolist()!r} for a stable force loop')
    return g


def build_hybrid_pi(params: Mapping[str, Any]) -> HybridPILaw:
    """The law from a flat controller parameter section: the structural parameters and the
    shared VSA table entries (bounds, contact_threshold) build the model, hybrid_pi.* the gains."""
    ctrl, shared = build_model(params)
    return HybridPILaw(ctrl, shared, make_gains(params, ctrl.dims))
