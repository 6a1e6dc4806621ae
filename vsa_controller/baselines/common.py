"""What every baseline law shares: the estimated model's task-space frame of one measurement,
the torque from a task-space force, and the Law surface (dims, T, limits, wrench, hold).

Yao, Chan and Wang, Automatica 30(9), 1994, (4)-(10): the baselines use the very model the
VSA law uses (``VSAController``'s robot model, surface, desired trajectories and effort
limits) and the same shared knowledge from the VSA gain table (the bounds of (10), the
contact threshold), so that a comparison differs only in the law.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import STRUCTURAL_DEFAULTS, build
from ..controller import Diagnostics, Measurement, OnModel, StepResult, VSAController
from ..gains import GAIN_NAMES, Gains
from ..task_space import TaskSpaceTerms


def build_model(params: Mapping[str, Any]) -> tuple[VSAController, Gains]:
    """The estimated model and the shared knowledge from a flat controller parameter section:
    the structural parameters (vsa_controller.config) and the VSA gain table's entries (only
    its bounds, beta_* and contact_threshold are used by a baseline); other keys are ignored."""
    return build({k: v for k, v in params.items() if k in STRUCTURAL_DEFAULTS or k in GAIN_NAMES})


@dataclass(frozen=True)
class TaskFrame:
    """One measurement in task coordinates, with the desired trajectories at its time.

    ts: the estimated terms (6)-(7) and bounds (10); r_f, r_f_dot (m,) [m], [m/s]; r_p, r_p_dot
    (n-m,); r_pd, r_pd_dot, r_pd_ddot (n-m,) [m, m/s, m/s^2]; f_nd, f_nd_dot, f_nd_ddot (m,)
    [N, N/s, N/s^2]; e_p = r_p - r_pd, e_p_dot (n-m,); e_f = f_n - f_nd (m,) [N]; f_n (m,) [N].
    """

    ts: TaskSpaceTerms
    r_f: np.ndarray
    r_f_dot: np.ndarray
    r_p: np.ndarray
    r_p_dot: np.ndarray
    r_pd: np.ndarray
    r_pd_dot: np.ndarray
    r_pd_ddot: np.ndarray
    f_nd: np.ndarray
    f_nd_dot: np.ndarray
    f_nd_ddot: np.ndarray
    e_p: np.ndarray
    e_p_dot: np.ndarray
    e_f: np.ndarray
    f_n: np.ndarray


def task_frame(ctrl: VSAController, gains: Gains, meas: Measurement) -> TaskFrame:
    """The frame of ``meas``; ValueError for a non-finite or wrongly sized measurement and for
    a singular J_q (as ``VSAController.step``)."""
    m = ctrl.dims.m
    f_n, t = np.asarray(meas.f_n, dtype=float), float(meas.t)
    ts = ctrl.task_terms(gains, meas)
    r_pd, r_pd_dot, r_pd_ddot = ctrl.r_pd(t)
    f_nd, f_nd_dot, f_nd_ddot = ctrl.f_nd(t)
    return TaskFrame(ts=ts, r_f=ts.r[:m], r_f_dot=ts.r_dot[:m], r_p=ts.r[m:], r_p_dot=ts.r_dot[m:],
                     r_pd=r_pd, r_pd_dot=r_pd_dot, r_pd_ddot=r_pd_ddot, f_nd=f_nd, f_nd_dot=f_nd_dot,
                     f_nd_ddot=f_nd_ddot, e_p=ts.r[m:] - r_pd, e_p_dot=ts.r_dot[m:] - r_pd_dot, e_f=f_n - f_nd,
                     f_n=f_n)


def model_force(fr: TaskFrame, a: np.ndarray) -> np.ndarray:
    """Computed torque in task space for the acceleration a (n,) [m/s^2], from (6):
    ^H a + ^C_r r' + ^G_r + ^F_t (n,) [N]; the contact force is added by each law."""
    ts = fr.ts
    return ts.H @ a + ts.C_r @ ts.r_dot + ts.G_r + ts.F_t


def finish(ctrl: VSAController, gains: Gains, fr: TaskFrame, T_r: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """tau = J_q^T T_r clipped at the effort limits: (tau, tau_raw, saturated, contact_lost).
    ValueError for a non-finite torque."""
    tau_raw = fr.ts.J_q.T @ T_r
    if not np.all(np.isfinite(tau_raw)):
        raise ValueError(f'tau: non-finite torque {tau_raw!r}')
    tau = np.clip(tau_raw, -ctrl.effort_limits, ctrl.effort_limits)
    saturated = bool(np.any(np.abs(tau_raw) > ctrl.effort_limits))
    contact_lost = bool(np.any((fr.f_nd < 0) & (np.abs(fr.f_n) < gains.contact_threshold)))
    return tau, tau_raw, saturated, contact_lost


def diagnostics(ctrl: VSAController, fr: TaskFrame, T_r: np.ndarray, tau_raw: np.ndarray, saturated: bool,
                contact_lost: bool, s: np.ndarray | None = None, z: np.ndarray | None = None,
                z_1_dot: np.ndarray | None = None, delta_r: np.ndarray | None = None,
                K_f_hat: np.ndarray | None = None) -> Diagnostics:
    """The controller's Diagnostics for a baseline; a quantity the law does not define is NaN."""
    n, m = ctrl.dims.n, ctrl.dims.m
    nan_n = np.full(n, np.nan)
    return Diagnostics(e_p=fr.e_p, e_f=fr.e_f, s=nan_n if s is None else s, z=nan_n if z is None else z,
                       z_1_dot=nan_n if z_1_dot is None else z_1_dot, delta_r=nan_n if delta_r is None else delta_r,
                       r=fr.ts.r, r_dot=fr.ts.r_dot, T_r=T_r, tau_raw=tau_raw,
                       K_f_hat=np.full((m, m), np.nan) if K_f_hat is None else K_f_hat, saturated=saturated,
                       contact_lost=contact_lost, sigma_min=fr.ts.sigma_min)


def fault_result(ctrl: VSAController, meas: Measurement, state, err: Exception) -> StepResult:
    """What ``VSAController.step`` gives on a singular J_q or a non-finite intermediate: the
    estimated gravity hold, the state kept, a fault flag with the reason."""
    n, m = ctrl.dims.n, ctrl.dims.m
    ok = np.shape(meas.q) == (n,) and np.all(np.isfinite(meas.q))
    tau = ctrl.hold_torque(meas.q, np.zeros(n), 0.0) if ok else np.zeros(n)
    nan_n = np.full(n, np.nan)
    diag = Diagnostics(e_p=np.full(n - m, np.nan), e_f=np.full(m, np.nan), s=nan_n, z=nan_n, z_1_dot=nan_n,
                       delta_r=nan_n, r=nan_n, r_dot=nan_n, T_r=nan_n, tau_raw=nan_n,
                       K_f_hat=np.full((m, m), np.nan), saturated=False, contact_lost=False, fault=True,
                       fault_reason=str(err))
    return StepResult(tau=tau, state=state, diagnostics=diag)


@dataclass
class ModelLaw(OnModel, ABC):
    """The Law surface every baseline shares (vsa_controller.laws.Law): the estimated model
    (``ctrl``) and the shared knowledge (``shared``: bounds of (10), contact threshold)."""

    ctrl: VSAController
    shared: Gains

    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray:
        """f_n (m,) [N] from the tool-frame force, as the VSA law (9)."""
        return self.ctrl.force_from_wrench(q, force_tool, t)

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """Estimated gravity and joint damping, saturated (n,) [N m]."""
        return self.ctrl.hold_torque(q, qd, damping)

    def step(self, state, meas: Measurement, freeze_adaptation: bool = False) -> StepResult:
        """One step of the law; a singular J_q or non-finite intermediate gives the fault hold."""
        try:
            return self._step(state, meas, freeze_adaptation)
        except (ValueError, np.linalg.LinAlgError) as err:
            return fault_result(self.ctrl, meas, state, err)

    @abstractmethod
    def _step(self, state, meas: Measurement, freeze: bool) -> StepResult:
        """The law itself (each baseline); may raise ValueError / LinAlgError."""
