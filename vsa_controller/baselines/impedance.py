"""Task-space impedance by admittance (the structure of ros2_controllers' admittance_controller),
on the estimated model of Yao, Chan and Wang (1994), (6)-(7).

Outer loop, the admittance: along the m normals a virtual mass-spring-damper moves a
reference offset delta (m,) [m], driven by the force error e_f = f_n - f_nd (pressing too
little, e_f > 0, moves the reference into the surface, r_f down):

    M_a delta'' + D_a delta' + K_a delta = -e_f,     r_f,ref = r_f0 + delta            (m,)

r_f0 is r_f at the first step (the reference starts where the arm is). Semi-implicit Euler
over the sample T: delta' += T delta'', delta += T delta'. Inner loop, computed torque in task
space on r_ref = [r_f,ref; r_pd] with the measured contact force compensated:

    a   = r_ref'' - K_d (r' - r_ref') - K_p (r - r_ref)                               (n,)
    T_r = ^H a + ^C_r r' + ^G_r + ^F_t + ^L_r f_n                                      (n,) [N]

Equilibrium on a static spring f_n = k_e (r_f - r_fe) at rest (exact gravity, no joint
torque): the inner loop puts r = r_ref, the admittance K_a delta = -e_f, so

    e_f = (k_e (r_f0 - r_fe) - f_nd) / (1 + k_e / K_a),

the series combination of the virtual spring and the surface; K_a = 0 (the default, pure
force tracking) gives e_f = 0. ``freeze_adaptation`` (a stale wrench) drives the admittance
with e_f = 0: the reference relaxes by its own spring and damper.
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

PREFIX = 'impedance'

GAIN_TABLE: tuple[GainSpec, ...] = (
    GainSpec('M_a', 'M_a', 'admittance mass along the normals', 'kg', 'spd', 'm', [1.0]),
    GainSpec('D_a', 'D_a', 'admittance damping along the normals', 'N s/m', 'spd', 'm', [100.0]),
    GainSpec('K_a', 'K_a', 'admittance stiffness along the normals (0 = pure force tracking)', 'N/m', 'nonneg', 'm',
             [0.0]),
    GainSpec('K_p', 'K_p', 'inner-loop stiffness per task coordinate [normals; along the surfaces]', '1/s^2', 'spd',
             'n', [2500.0, 1600.0]),
    GainSpec('K_d', 'K_d', 'inner-loop damping per task coordinate', '1/s', 'spd', 'n', [100.0, 80.0]),
)


@dataclass(frozen=True)
class ImpedanceGains:
    """Validated impedance gains (see GAIN_TABLE): M_a, D_a (m, m); K_a (m,); K_p, K_d (n, n)."""

    M_a: np.ndarray
    D_a: np.ndarray
    K_a: np.ndarray
    K_p: np.ndarray
    K_d: np.ndarray


@dataclass(frozen=True)
class ImpedanceState:
    """The admittance: delta, delta_dot (m,) [m, m/s], r_f0 (m,) [m] (NaN until the first step);
    beta_hat (k,) NaN: this law has no compliance estimate."""

    delta: np.ndarray
    delta_dot: np.ndarray
    r_f0: np.ndarray
    beta_hat: np.ndarray


@dataclass
class ImpedanceLaw(ModelLaw):
    """The law of the module docstring on the model and shared knowledge of ModelLaw."""

    gains: ImpedanceGains | None = None

    def initial_state(self) -> ImpedanceState:
        m = self.dims.m
        return ImpedanceState(delta=np.zeros(m), delta_dot=np.zeros(m), r_f0=np.full(m, np.nan),
                              beta_hat=np.full(self.dims.k, np.nan))

    def _step(self, state: ImpedanceState, meas: Measurement, freeze: bool) -> StepResult:
        g = self.gains
        fr = task_frame(self.ctrl, self.shared, meas)
        r_f0 = np.where(np.isnan(state.r_f0), fr.r_f, state.r_f0)
        e_f = np.zeros_like(fr.e_f) if freeze else fr.e_f
        delta_ddot = np.linalg.solve(g.M_a, -e_f - g.D_a @ state.delta_dot - g.K_a * state.delta)
        r_ref = np.concatenate([r_f0 + state.delta, fr.r_pd])
        r_ref_dot = np.concatenate([state.delta_dot, fr.r_pd_dot])
        r_ref_ddot = np.concatenate([delta_ddot, fr.r_pd_ddot])
        ts = fr.ts
        a = r_ref_ddot - g.K_d @ (ts.r_dot - r_ref_dot) - g.K_p @ (ts.r - r_ref)
        T_r = model_force(fr, a) + ts.L_r @ fr.f_n
        tau, tau_raw, saturated, lost = finish(self.ctrl, self.shared, fr, T_r)
        delta_dot = state.delta_dot + self.T * delta_ddot
        new = ImpedanceState(delta=state.delta + self.T * delta_dot, delta_dot=delta_dot, r_f0=r_f0,
                             beta_hat=state.beta_hat)
        return StepResult(tau=tau, state=new, diagnostics=diagnostics(self.ctrl, fr, T_r, tau_raw, saturated, lost))


def make_gains(params: Mapping[str, Any], dims) -> ImpedanceGains:
    """impedance.* gains from flat parameters (defaults for missing ones); ValueError naming the field."""
    return ImpedanceGains(**check_table(GAIN_TABLE, PREFIX, params, dims))


def build_impedance(params: Mapping[str, Any]) -> ImpedanceLaw:
    """The law from a flat controller parameter section (structural + shared, impedance.*)."""
    ctrl, shared = build_model(params)
    return ImpedanceLaw(ctrl, shared, make_gains(params, ctrl.dims))
