"""One discrete-time step of the VSA controller: measurement in, joint torque out.

Yao, Chan and Wang, Automatica 30(9), 1994. At each sample t_k = k T (paper: T = 2.5 ms,
zero-order hold of tau between samples) the step

    1. evaluates the estimated model and its bounds at (q, q') (1), (10),
    2. transforms to task space for the known surface (4)-(7),
    3. forms the errors e_p = r_p - r_pd, e_f = f_n - f_nd, the design functions z (16),
       the switching function s = r' - z (11), the adaptation rate (17), z_1' (21),
       delta_z2 (22) and delta_r (25),
    4. computes T_r (23)-(24) and tau = J_q^T T_r, saturated at the effort limits,
    5. integrates beta_hat over one sample (forward Euler: the rate is held like tau).

The state (beta_hat) is an explicit value the caller passes in and gets back; the gains
are a frozen value the caller may swap between steps (live parameter changes).

Two paths compute the same step. ``step_reference`` (and ``force_from_wrench_reference``,
``hold_torque_reference``) is the definition, written with the paper's terms one numpy
operation at a time. ``step`` (and ``force_from_wrench``, ``hold_torque``) takes the fast
path of fast_step (fused Pinocchio calls and one numba-compiled kernel, equal to the
reference to 1e-12) unless the controller is built with ``fast=False``; any input the
fast path does not answer (faults) goes to the reference.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import law
from .adaptation import ComplianceParameterization, adaptation_rate, project_rate
from .gains import Dims, Gains
from .robot_model import RobotModel
from .surfaces import Surface
from .task_space import ModelErrorBounds, TaskSpaceTerms, task_space
from .trajectories import CosineTrajectory


@dataclass(frozen=True)
class Measurement:
    """What the robot measures at t [s]: q (n,) [rad], q' (n,) [rad/s], f_n (m,) [N]."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    f_n: np.ndarray


@dataclass(frozen=True)
class ControllerState:
    """The controller's memory: the compliance estimate beta_hat (k,) [m/N]."""

    beta_hat: np.ndarray


@dataclass(frozen=True)
class Diagnostics:
    """What one step computed (for topics, recording and tests).

    e_p (n-m,) [m], e_f (m,) [N], s, z, z_1_dot, delta_r (n,), r, r_dot (n,), T_r (n,) [N],
    tau_raw (n,) [N m] before saturation, K_f_hat (m, m) [m/N] from beta_hat,
    saturated / contact_lost / fault flags, fault_reason text, sigma_min of J_q [m].
    """

    e_p: np.ndarray
    e_f: np.ndarray
    s: np.ndarray
    z: np.ndarray
    z_1_dot: np.ndarray
    delta_r: np.ndarray
    r: np.ndarray
    r_dot: np.ndarray
    T_r: np.ndarray
    tau_raw: np.ndarray
    K_f_hat: np.ndarray
    saturated: bool
    contact_lost: bool
    fault: bool = False
    fault_reason: str = ''
    sigma_min: float = float('nan')


@dataclass(frozen=True)
class StepResult:
    """tau (n,) [N m] to apply until the next sample, the next state, the diagnostics."""

    tau: np.ndarray
    state: ControllerState
    diagnostics: Diagnostics


@dataclass
class VSAController:
    """The VSA controller for one arm, one set of surfaces and one task.

    model: the estimated arm; surface: the known constraint geometry; r_pd, f_nd: the
    desired trajectories; parameterization: K_f(beta) of (15); T: the sample time [s];
    effort_limits: (n,) [N m] (default: the URDF's); fast: step, force_from_wrench and
    hold_torque take the compiled path (False: always the reference path).
    """

    model: RobotModel
    surface: Surface
    r_pd: CosineTrajectory
    f_nd: CosineTrajectory
    parameterization: ComplianceParameterization
    T: float = 0.0025
    effort_limits: np.ndarray | None = None
    fast: bool = True
    dims: Dims = field(init=False)
    _fast: Any = field(init=False, default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n, m = self.model.n, self.surface.m
        if self.surface.d != self.model.d:
            raise ValueError(f'surface: works in {self.surface.d} coordinates but the arm\'s workspace has '
                             f'{self.model.d} ({self.model.workspace_axes})')
        if self.parameterization.m != m:
            raise ValueError(f'K_f_parameterization: is for m = {self.parameterization.m}, the surface has m = {m}')
        if self.r_pd.offset.size != n - m or self.f_nd.offset.size != m:
            raise ValueError(f'r_pd / f_nd: need {n - m} and {m} components, got '
                             f'{self.r_pd.offset.size} and {self.f_nd.offset.size}')
        if not (np.isfinite(self.T) and self.T > 0):
            raise ValueError(f'sample_time: {self.T!r} must be > 0')
        lim = self.model.effort_limits if self.effort_limits is None else np.asarray(self.effort_limits, float)
        if lim.shape != (n,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ValueError(f'effort_limits: {lim!r} must be {n} finite values > 0')
        self.effort_limits = lim
        self.dims = Dims(n, m, self.parameterization.k)

    def __setattr__(self, name: str, value: Any) -> None:
        super().__setattr__(name, value)
        if name != '_fast' and self.__dict__.get('_fast') is not None:
            # the fast path copied the old value: it is rebuilt from the new one on next use
            super().__setattr__('_fast', None)

    def __getstate__(self) -> dict:
        # the fast path's work data (Pinocchio datas, buffers) is rebuilt where it is used
        return {**self.__dict__, '_fast': None}

    def fast_path(self):
        """The fast path's work data (fast_step.FastStep), built on first use; None when
        the controller was built with fast=False."""
        if not self.fast:
            return None
        if self._fast is None:
            try:
                # numba is imported only by controllers that use it
                from .fast_step import FastStep
            except ImportError as err:      # numba missing: the reference path, said once
                warnings.warn(f'fast path unavailable ({err}); VSAController uses the reference path',
                              RuntimeWarning, stacklevel=2)
                self.fast = False
                return None
            self._fast = FastStep(self)
        return self._fast

    def warm_up(self) -> None:
        """Build the fast path and compile its kernels (or load them from numba's cache)
        now, e.g. when a node starts, instead of in the first control step."""
        fast = self.fast_path()
        if fast is not None:
            fast.warm_up()

    def initial_state(self, gains: Gains) -> ControllerState:
        """beta_hat = beta_hat_0 (also what reset_adaptation returns to)."""
        return ControllerState(beta_hat=gains.beta_hat_0.copy())

    def conform_state(self, gains: Gains, state: ControllerState) -> ControllerState:
        """The state under new gains: beta_hat = beta_hat_0 when the adaptation is 'fixed',
        beta_hat projected onto [beta_min, beta_max] when adaptive with projection, else as
        it is. What any step would do to beta_hat first, done once when the gains change, so
        that a step with the adaptation frozen keeps beta_hat exactly."""
        if gains.adaptation == 'fixed':
            return ControllerState(beta_hat=gains.beta_hat_0.copy())
        if gains.projection:
            return ControllerState(beta_hat=np.clip(state.beta_hat, gains.beta_min, gains.beta_max))
        return state

    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray:
        """f_n (m,) [N]: force_from_wrench_reference, on the fast path when it is on."""
        fast = self.fast_path()
        f_n = None if fast is None else fast.force_from_wrench(q, force_tool, t)
        return self.force_from_wrench_reference(q, force_tool, t) if f_n is None else f_n

    def force_from_wrench_reference(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray:
        """f_n (m,) [N] from the force F the tool exerts on the environment, in the tool frame.

        F_world = R_tool F; the normal components solve N f_n = F in least squares, (9) with the
        friction part orthogonal to the normals: N^T N f_n = N^T F (N has independent unit
        columns). f_n <= 0 while pressing.
        """
        x, R = self.model.tool_pose(q)
        F = self.model.workspace_part(R @ np.asarray(force_tool, dtype=float))
        N = self.surface.evaluate(x, np.zeros(self.model.d), t).N
        return np.linalg.solve(N.T @ N, N.T @ F)

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """hold_torque_reference (n,) [N m], on the fast path when it is on."""
        fast = self.fast_path()
        tau = None if fast is None else fast.hold_torque(q, qd, damping)
        return self.hold_torque_reference(q, qd, damping) if tau is None else tau

    def hold_torque_reference(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """A safe command when the force loop cannot run (no valid wrench): estimated
        gravity compensation and joint damping, tau = ^G(q) - damping q', saturated. (n,) [N m]."""
        G = self.model.dynamics(q, np.zeros(self.dims.n))[2]
        tau = G - float(damping) * np.asarray(qd, dtype=float)
        return np.clip(np.nan_to_num(tau), -self.effort_limits, self.effort_limits)

    def step(self, gains: Gains, state: ControllerState, meas: Measurement,
             freeze_adaptation: bool = False) -> StepResult:
        """One control step: step_reference, on the fast path when it is on."""
        fast = self.fast_path()
        out = None if fast is None else fast.step(gains, state, meas, freeze_adaptation)
        if out is None:
            return self.step_reference(gains, state, meas, freeze_adaptation)
        return self.result_from_fast(out, fast)

    def result_from_fast(self, out: np.ndarray, fast: Any) -> StepResult:
        """The StepResult of the output vector ``out`` of the fast path ``fast`` (a
        FastStep; laid out by its ``layout``; the result's arrays are views of ``out``)."""
        m, L = self.dims.m, fast.layout
        flags = out[fast.n_out - 3:]          # saturated, contact_lost, sigma_min
        diag = Diagnostics(e_p=out[L['e_p']], e_f=out[L['e_f']], s=out[L['s']], z=out[L['z']],
                           z_1_dot=out[L['z_1_dot']], delta_r=out[L['delta_r']], r=out[L['r']],
                           r_dot=out[L['r_dot']], T_r=out[L['T_r']], tau_raw=out[L['tau_raw']],
                           K_f_hat=out[L['K_f_hat']].reshape(m, m), saturated=bool(flags[0]),
                           contact_lost=bool(flags[1]), sigma_min=float(flags[2]))
        return StepResult(tau=out[L['tau']], state=ControllerState(beta_hat=out[L['beta_hat']]), diagnostics=diag)

    def step_reference(self, gains: Gains, state: ControllerState, meas: Measurement,
                       freeze_adaptation: bool = False) -> StepResult:
        """One control step (module docstring). Never returns a non-finite or over-limit tau.

        freeze_adaptation: keep beta_hat as it is this step (e.g. when the force
        measurement is old), the law otherwise unchanged.
        """
        n, m = self.dims.n, self.dims.m
        try:
            return self._step(gains, state, meas, freeze_adaptation)
        except (ValueError, np.linalg.LinAlgError) as err:
            # Singular J_q or a non-finite intermediate: hold the arm against the estimated
            # gravity and keep the estimate; the fault is reported.
            ok = np.shape(meas.q) == (n,) and np.all(np.isfinite(meas.q))
            tau = self.hold_torque_reference(meas.q, np.zeros(n), 0.0) if ok else np.zeros(n)
            nan_n = np.full(n, np.nan)
            diag = Diagnostics(e_p=np.full(n - m, np.nan), e_f=np.full(m, np.nan), s=nan_n, z=nan_n,
                               z_1_dot=nan_n, delta_r=nan_n, r=nan_n, r_dot=nan_n, T_r=nan_n, tau_raw=nan_n,
                               K_f_hat=self.parameterization.K_f(state.beta_hat), saturated=False,
                               contact_lost=False, fault=True, fault_reason=str(err))
            return StepResult(tau=tau, state=state, diagnostics=diag)

    def task_terms(self, gains: Gains, meas: Measurement) -> TaskSpaceTerms:
        """The task-space terms (4)-(10) of the estimated model at ``meas`` with the gains'
        model-error bounds (the reference step's and every baseline's first computation).
        ValueError for a non-finite or wrongly sized q, q' or f_n (and, from task_space, a
        singular J_q)."""
        n, m = self.dims.n, self.dims.m
        q, qd, f_n = meas.q, meas.qd, np.asarray(meas.f_n, dtype=float)
        for label, v, size in (('q', q, n), ('qd', qd, n), ('f_n', f_n, m)):
            if np.shape(v) != (size,) or not np.all(np.isfinite(v)):
                raise ValueError(f'measurement {label}: {v!r} must be {size} finite values')
        js = self.model.evaluate(q, qd)
        geo = self.surface.evaluate(js.x, js.J @ qd, float(meas.t))
        bounds = ModelErrorBounds(gains.joint_viscous_bound, gains.joint_coulomb_bound,
                                  gains.disturbance_bound, gains.mu_max)
        return task_space(js, geo, qd, bounds)

    def _step(self, gains: Gains, state: ControllerState, meas: Measurement, freeze: bool) -> StepResult:
        n, m = self.dims.n, self.dims.m
        f_n, t = np.asarray(meas.f_n, dtype=float), float(meas.t)
        ts = self.task_terms(gains, meas)
        r_p = ts.r[m:]
        r_f_dot, r_p_dot = ts.r_dot[:m], ts.r_dot[m:]

        r_pd, r_pd_dot, r_pd_ddot = self.r_pd(t)
        f_nd, f_nd_dot, f_nd_ddot = self.f_nd(t)
        e_p, e_p_dot = r_p - r_pd, r_p_dot - r_pd_dot
        e_f = f_n - f_nd

        P = self.parameterization
        Y_1, Y_2 = P.Y_1(f_nd_dot), P.Y_2(f_nd_dot)
        beta_hat = state.beta_hat
        if gains.adaptation == 'adaptive' and not freeze:
            rate = adaptation_rate(gains.Gamma, Y_1, e_f, beta_hat, gains.sigma, gains.beta_hat_0)
            if gains.projection:
                rate = project_rate(beta_hat, rate, gains.beta_min, gains.beta_max)
        else:
            beta_hat = gains.beta_hat_0 if gains.adaptation == 'fixed' else beta_hat
            rate = np.zeros_like(beta_hat)

        z = law.design_functions(Y_1, Y_2, beta_hat, gains.D_f, e_f, r_pd_dot, gains.D_p, e_p)
        s = ts.r_dot - z
        K_f_hat = P.K_f(beta_hat)
        K_e_hat = gains.K_e_hat
        if gains.K_e_hat_mode == 'from_K_f' and np.linalg.eigvalsh(0.5 * (K_f_hat + K_f_hat.T)).min() > 0:
            K_e_hat = np.linalg.inv(K_f_hat)
        z_1_dot = law.z1_dot(Y_1, rate, P.Y_1(f_nd_ddot), beta_hat, P.Y_2(f_nd_ddot), gains.D_f, K_e_hat,
                             r_f_dot, f_nd_dot, r_pd_ddot, gains.D_p, e_p_dot)
        dz2 = law.delta_z2(gains.D_f, gains.delta_Ke, r_f_dot, n)
        delta_r = law.robust_bound(ts.delta_H, ts.H, z_1_dot, dz2, ts.delta_C, z, ts.delta_G, ts.delta_Ft,
                                   ts.delta_Ftilde, ts.delta_Lr, f_n)
        Delta = gains.Delta if gains.switching == 'sat' else None
        T_r = law.task_force(ts.H, z_1_dot, ts.C_r, z, ts.G_r, ts.F_t, ts.L_r, f_n, delta_r, gains.K_s,
                             gains.epsilon, s, Delta)
        tau_raw = ts.J_q.T @ T_r
        if not np.all(np.isfinite(tau_raw)):
            raise ValueError(f'tau: non-finite torque {tau_raw!r}')
        tau = np.clip(tau_raw, -self.effort_limits, self.effort_limits)
        saturated = bool(np.any(np.abs(tau_raw) > self.effort_limits))

        new_beta = beta_hat + self.T * rate
        if gains.adaptation == 'adaptive' and gains.projection:
            new_beta = np.clip(new_beta, gains.beta_min, gains.beta_max)
        contact_lost = bool(np.any((f_nd < 0) & (np.abs(f_n) < gains.contact_threshold)))
        diag = Diagnostics(e_p=e_p, e_f=e_f, s=s, z=z, z_1_dot=z_1_dot, delta_r=delta_r, r=ts.r, r_dot=ts.r_dot,
                           T_r=T_r, tau_raw=tau_raw, K_f_hat=K_f_hat, saturated=saturated,
                           contact_lost=contact_lost, sigma_min=ts.sigma_min)
        return StepResult(tau=tau, state=ControllerState(beta_hat=new_beta), diagnostics=diag)


class OnModel:
    """The constants of the Law surface (vsa_controller.laws.Law) of a law built on a
    VSAController ``ctrl``, its estimated model: dims (n, m, k), the sample time T [s] and the
    effort limits (n,) [N m]. A mixin for the laws' dataclasses, which hold ``ctrl``."""

    ctrl: VSAController

    @property
    def dims(self) -> Dims:
        return self.ctrl.dims

    @property
    def T(self) -> float:
        return self.ctrl.T

    @property
    def effort_limits(self) -> np.ndarray:
        return self.ctrl.effort_limits
