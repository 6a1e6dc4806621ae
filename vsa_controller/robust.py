"""Robust VSA: the paper's law (11)-(25) made to survive noise, delay and unknown stiffness.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994; the paper's law itself stays in
``vsa_controller.controller`` (Section 4 reproduces with it). This law is selected by the
controller parameter ``law: robust_vsa``; ``build_robust(params)`` builds it. Each step
uses the core's pure functions (``task_space``, ``law``, ``adaptation``) on conditioned
inputs, in this order (symbols as in the core; m normals, n task coordinates):

1. Conditioning (``conditioning``, ``force_observer``): q' and f_n pass first-order
   low-passes (F). The law's velocity is the blend q'_c = w (q_k - q_k-1)/T + (1 - w) LP(q')
   of (D) (w = ``robust.qd_from_q``: the joint positions carry far less noise than q'; the
   difference over the samples' own spacing, LP(q') alone after an irregular one), its
   force ^f the filtered f_n until k_e is identified and then, if ``robust.observer_cutoff``
   > 0, the observer (O), which predicts f_n from r_f by the contact model (8) with ^k_e and
   corrects it by the sensor through a low-pass: no lag where the model is right, so the
   correction may be slow and pass little of the sensor's noise. s, z, (21) and (25) use
   q'_c and ^f. Their errors are model errors, bounded by (D), (L) and (B):
   e_q' = l_q T q''_max per joint with l_q = w/2 + (1-w)(1-a_v)/a_v the blend's lag in
   periods, and e_f = (1-a_f)/a_f T k_up (|r_f'| + e_r'f) for the filtered f_n, with
   e_r' = |J_q| e_q' and k_up the stiffness upper bound of 3, or for the observer e_f = b_k
   of (B), b_k = (1 - a_o)(b_k-1 + delta_k |r_f,k - r_f,k-1|) (delta_k the half width of the
   stiffness interval of 3; it starts from the filter's bound). They change r' by at
   most e_r', z by dz = [|D_f| e_f; 0], s by ds = e_r' + dz, z_1' by dz1 =
   [|D_f ^K_e| e_r'f + omega_I |D_f| e_f + |Y_1 Gamma Y_1^T| e_f; |D_p| e_r'p] and f_n by
   e_f, so T_r of (23) differs from the law on true signals by at most

       delta_lag = |^H| dz1 + |^C_r| dz + (|^L_r| + delta_Lr) e_f + |K_s| ds
                   + sum_j |A_j| e_q' (|z| + |v_t|) + |J_q^-T| b_v e_q',             (R1)

   (A_j the change of ^C_r per unit of q'_j, see ``_velocity_terms_lag``)

   which is added to delta_r of (25): the sliding condition of Theorem 1 then holds for
   the true s outside the layer, as (25) makes it hold for the other model errors.
   (The current |r_f'| stands for its recent supremum; noise is not bounded, it is what
   the filters, the layer and the dead zone absorb.) The margins (M2), (R2) count the
   low-pass's lag l_v = (1-a_v)/a_v whatever w: a velocity with less lag buys phase
   margin, not gain. The in-layer gain is computed with ^H, so an arm lighter than modelled
   runs above it, and the contact mode (arm mass on the surface spring) is not in (M1):
   counted at the blend's lag l_q the budget rose by a fifth and an arm 10 % lighter than
   modelled on 10^4 N/m with two periods of delay cycled at 32 Hz (Monte Carlo seed 43).
2. Contact phase (``contact_phase``): APPROACH with z_f = -v_a; RAMP from the measured
   force (at least the touch force; an overloaded start is released along the ramp) to
   f_nd(t); TRACK. f_d replaces f_nd in e_f, (16), (17), (21).
3. Stiffness handling (the delta_Ke trap). delta_z2 = |D_f| delta_Ke |r_f'| (22) puts the
   stiffness uncertainty times the normal speed into delta_r, and the force loop
   r_f' = -D_f K_e (r_f - r_f*) on s = 0 is a discrete loop of gain T D_f k_e. So:
   (a) in APPROACH z_f' = 0 exactly and neither ^K_e nor delta_Ke enters (22), (25);
   (b) until k_e is identified the prior (10), k_e in [k_lo, k_hi] = [``robust.k_e_min``,
   ``robust.k_e_max``] (^K_e its centre, delta_Ke its half width), is used; once
   identified (least squares, ``contact_phase``) the interval becomes the prior's
   intersected with k_e,id (1 -+ rho_k) (rho_k = ``robust.k_e_rel_error``), [k_low, k_up],
   with ^K_e its centre and delta_Ke its half width, so (22) shrinks by the ratio of the
   intervals instead of carrying the prior's width through the whole task;
   (c) D_f is scaled so that T rho(D_f diag(k_up)) <= g_f, with
   g_f = gain_fraction a_max(d + l_f + l_v + 1/g_max) of (M2): the force loop sees the
   command delay d, both filter lags l_f, l_v and the inner loop's settling (about 1/g_max
   periods) as delay (with the observer the force path has no filter lag where the model is
   right and the rest is carried by (B), (O2); l_f is still counted, which only errs on the
   safe side);                                                                      (R2)
   (d) the boundary layer follows delta_r (M3), so a large delta_z2 (impact, a wide
   prior) widens Delta instead of raising the in-layer gain past the margin.
   Gamma: on s = 0, k_f e_f' = -D_f e_f - (beta_hat - k_f) f_d', so e_f follows
   -(beta_hat - k_f) f_d' / D_f and (17) makes beta_hat converge at about
   lambda_a = Gamma |Y_1|^2 / D_f. That is only an adaptation (and not a second,
   oscillating loop) while lambda_a is well below the force loop rate lambda_f =
   lambda_min(D_f diag(k_low)); so Gamma is scaled with D_f (which keeps lambda_a) and at
   most to lambda_a = adaptation_ratio lambda_f, with |Y_1| <= max |f_nd'|.       (R4)
4. Integral design terms (R3). The layer leaves s at about (disturbance)/(K_s + W), which
   the force loop turns into e_f ~ s / D_f: large where D_f must be small (stiff
   surfaces, delay). So z_f = Y_1 beta_hat + Y_2 - D_f (e_f + e_I) with e_I' = omega_I e_f,
   omega_I = integral_ratio lambda_min(D_f diag(k_low)) (a fraction of the slowest force
   loop rate, from k_e,id on; held at |e_I| <= integral_limit), and likewise
   z_p = r_pd' - D_p (e_p + e_Ip), e_Ip' = omega_p e_p, omega_p = integral_ratio
   lambda_min(D_p). Their rates are known, so z_1' of (21) carries -D_f omega_I e_f and
   -D_p omega_p e_p exactly (only the filter lag of e_f enters dz1).
5. Adaptation that noise cannot walk: (17) on the dead-zoned error e_f - clip(e_f, -e_0,
   e_0); only in TRACK, with contact, and not frozen by the caller (a stale wrench);
   beta_hat is set to 1 / k_e,id while the ramp refines k_e,id (and when it is first
   identified) and projected onto the interval the identification guarantees,
   [1/k_up, 1/k_low], intersected with [beta_min, beta_max].
   A start that presses harder than the task (f_s < f_nd(t_c): the ramp releases) and has
   no k_e yet holds the feedforward to the approach speed: at the touch beta_hat <-
   min(beta_hat, v_a / f_d'_max), f_d'_max = 15/8 |f_s - f_nd(t_c)| / t_ramp + max |f_nd'|
   (the ramp's largest |f_d'|: |h'| <= 15/8 and h <= 1).                          (R5)
   Why: on s = 0, (16) gives r_f' = Y_1 beta_hat + Y_2 - D_f (e_f + e_I) with Y_1 = f_d'
   (Y_2 = 0 for 'diagonal'), a normal speed of up to f_d'_max beta_hat from the
   feedforward alone. Contact is one-sided: pushing in too fast is met by a force that
   rises at once (the force feedback and the identification, after a change of id_force,
   see it within a few samples on a stiff surface, where it matters), so a light touch
   keeps beta_hat_0, which is what loads a soft surface at all while D_f is scaled for k_hi
   (R2). Pulling out too fast is met by nothing once the force reaches zero: lift-off. The
   only speed the design knows any surface of the prior (10) survives is the approach
   speed v_a, so a release without k_e moves no faster; -D_f e_f closes the rest until
   k_e,id sets beta_hat = 1/k_e,id. With beta_hat_0 = 1/500 m/N the release of a 29 N
   start on 32000 N/m was ramped at up to 0.7 m/s and threw the tool off the surface within
   25 ms (Monte Carlo seed 31).
6. Boundary layer from the margin (``margin``): Delta = (M3) for g_max = gain_fraction
   a_max(d + l_v) of (M2) (l_v the low-pass's lag, see 1.); the gain it gives and Delta
   are reported.
7. T_r of (23) with sat(s/Delta) (always a layer, whatever ``switching`` says),
   tau = J_q^T T_r within the limits.

Supported: K_f_parameterization 'diagonal' (k = m; the identification is per normal).
The paper's K_e_hat, delta_Ke and K_e_hat_mode are not used (^K_e and delta_Ke come from
the prior interval, then from the identification), nor is ``switching``; so the law runs
on any of the paper's params files with only ``law: robust_vsa`` added.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import law
from .adaptation import adaptation_rate, project_rate
from .conditioning import backward_difference, blend_lag_periods, lag_bound, lag_periods, low_pass, smoothing
from .force_observer import error_bound, loop_alpha, predict_correct
from .config import STRUCTURAL_DEFAULTS, build
from .contact_phase import (
    APPROACH,
    PHASE_NAMES,
    RAMP,
    RAMP_SLOPE,
    TRACK,
    PhaseSettings,
    PhaseState,
    advance,
    desired_force,
)
from .controller import Diagnostics, Measurement, StepResult, VSAController
from .gains import GAIN_NAMES, Gains
from .margin import choose_layer, delay_gain_limit
from .robust_gains import PREFIX, RobustGains, make_robust_gains
from .task_space import ModelErrorBounds, task_space


@dataclass(frozen=True)
class RobustState:
    """beta_hat (k,) [m/N]; the filter states qd_f (n,) [rad/s] and f_f (m,) [N] (None
    before the first sample); the contact phase (``contact_phase.PhaseState``); e_I (m,) [N]
    the integral force term omega_I int e_f dt and e_Ip (n-m,) [m] the integral motion term
    omega_p int e_p dt of (R3) (None: zero); the force observer (O) of ``force_observer``:
    f_hat (m,) [N] its estimate ^f, f_hat_bound (m,) [N] its error bound b of (B) and r_f
    (m,) [m] the r_f they belong to; q (n,) [rad] and t_q [s] the previous sample of (D)
    (None: not started)."""

    beta_hat: np.ndarray
    qd_f: np.ndarray | None
    f_f: np.ndarray | None
    phase: PhaseState
    e_I: np.ndarray | None = None
    e_Ip: np.ndarray | None = None
    f_hat: np.ndarray | None = None
    f_hat_bound: np.ndarray | None = None
    r_f: np.ndarray | None = None
    q: np.ndarray | None = None
    t_q: float | None = None


@dataclass(frozen=True)
class RobustDiagnostics(Diagnostics):
    """The core's Diagnostics (e_f = f_n - f_nd(t) as measured against the task, like every
    law's) plus: e_f_d (m,) [N] the error the law works on, filtered f_n - the phase's f_d;
    loop_gain (in-layer T rho(H^-1 (K_s + W))) and loop_gain_max (its bound g_max), Delta
    (n,) [m/s] used, phase name, f_d (m,) [N] the phase's desired force (f_d and e_f_d are
    NaN in APPROACH, where the normal loop tracks the speed -v_a and no force; the supervisor
    judges this law by Delta and f_d), k_e_id (m,) [N/m] (nan until identified), D_f (m, m)
    used, delta_lag (n,) [N] of (R1), adapting (beta_hat moved this step), K_s (n, n) used (M3),
    f_hat (m,) [N] the force the law works on (the observer's ^f, else the filtered f_n) and
    f_hat_bound (m,) [N] the bound on its error that (R1) carries."""

    loop_gain: float = float('nan')
    loop_gain_max: float = float('nan')
    Delta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    phase: str = ''
    f_d: np.ndarray = field(default_factory=lambda: np.zeros(0))
    k_e_id: np.ndarray = field(default_factory=lambda: np.zeros(0))
    D_f: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    delta_lag: np.ndarray = field(default_factory=lambda: np.zeros(0))
    adapting: bool = False
    K_s: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    e_f_d: np.ndarray = field(default_factory=lambda: np.zeros(0))
    f_hat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    f_hat_bound: np.ndarray = field(default_factory=lambda: np.zeros(0))


class RobustVSA:
    """The robust VSA law (module docstring) for one arm, surface and task; a Law.

    core: the paper's controller (model, surface, r_pd, f_nd, K_f parameterisation, T,
    effort limits); gains: its validated Gains (the paper's symbols); robust: RobustGains.
    """

    def __init__(self, core: VSAController, gains: Gains, robust: RobustGains) -> None:
        if core.parameterization.k != core.dims.m or np.any(core.parameterization.K_f0):
            raise ValueError("K_f_parameterization: the robust VSA law needs 'diagonal' (k = m)")
        self.core, self.gains, self.robust = core, gains, robust
        self.dims, self.T, self.effort_limits = core.dims, core.T, core.effort_limits
        T, r = self.T, robust
        self.alpha_v, self.alpha_f = smoothing(r.qd_cutoff, T), smoothing(r.f_cutoff, T)
        self.alpha_o = smoothing(r.observer_cutoff, T) if r.observer_cutoff > 0 else 1.0
        # the margins (M2) count the low-pass's lag l_v whatever the velocity source: a blend
        # with less lag (D) buys phase margin, not gain (see 1. in the module docstring)
        l_v, l_f = lag_periods(r.qd_cutoff, T), lag_periods(r.f_cutoff, T)
        self.gain_max = r.gain_fraction * delay_gain_limit(r.design_delay + l_v)
        self.force_gain_max = r.gain_fraction * delay_gain_limit(r.design_delay + l_f + l_v + 1.0 / self.gain_max)
        # the lag bound of (D) and (L) for the blend, in (R1)
        self.e_qd = blend_lag_periods(r.qd_from_q, r.qd_cutoff, T) * T * r.qdd_max
        self.e_qd_filter = float(lag_bound(r.qd_cutoff, T, r.qdd_max))       # (L) alone
        self.f_nd_rate_max = float(np.linalg.norm(core.f_nd.amplitude * core.f_nd.omega))
        self.f_lag_time = l_f * T
        self.k_lo, self.k_hi = np.full(core.dims.m, r.k_e_min), np.full(core.dims.m, r.k_e_max)
        self.K_e_prior = np.diag(np.full(core.dims.m, 0.5 * (r.k_e_min + r.k_e_max)))
        self.delta_Ke_prior = np.diag(np.full(core.dims.m, 0.5 * (r.k_e_max - r.k_e_min)))
        self.bounds = ModelErrorBounds(gains.joint_viscous_bound, gains.joint_coulomb_bound,
                                       gains.disturbance_bound, gains.mu_max)
        self.phase_cfg = PhaseSettings(r.detect_force, r.detect_time, r.lost_time, r.ramp_time, r.id_force,
                                       gains.contact_threshold, self.k_lo, self.k_hi, r.touch_force,
                                       r.k_e_rel_error)

    # --- the Law interface ---------------------------------------------------------------
    def initial_state(self) -> RobustState:
        """beta_hat_0, empty filters, APPROACH."""
        return RobustState(self.gains.beta_hat_0.copy(), None, None, PhaseState.initial(self.dims.m))

    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray:
        """f_n (m,) [N] from the tool-frame force, as the core does (9)."""
        return self.core.force_from_wrench(q, force_tool, t)

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray:
        """The core's safe command: ^G(q) - damping q', saturated."""
        return self.core.hold_torque(q, qd, damping)

    def step(self, state: RobustState, meas: Measurement, freeze_adaptation: bool = False) -> StepResult:
        """One step (module docstring). A singular J_q or a non-finite input or result gives
        the core's hold torque, the state unchanged and a fault in the diagnostics."""
        try:
            return self._step(state, meas, freeze_adaptation)
        except (ValueError, np.linalg.LinAlgError) as err:
            n, m = self.dims.n, self.dims.m
            ok = np.shape(meas.q) == (n,) and np.all(np.isfinite(meas.q))
            tau = self.hold_torque(meas.q, np.zeros(n), 0.0) if ok else np.zeros(n)
            nan_n = np.full(n, np.nan)
            diag = RobustDiagnostics(
                e_p=np.full(n - m, np.nan), e_f=np.full(m, np.nan), s=nan_n, z=nan_n, z_1_dot=nan_n, delta_r=nan_n,
                r=nan_n, r_dot=nan_n, T_r=nan_n, tau_raw=nan_n, K_f_hat=self.core.parameterization.K_f(state.beta_hat),
                saturated=False, contact_lost=False, fault=True, fault_reason=str(err),
                phase=PHASE_NAMES[state.phase.phase], k_e_id=state.phase.k_e_id)
            return StepResult(tau=tau, state=state, diagnostics=diag)

    # --- the step ----------------------------------------------------------------------------
    def _step(self, state: RobustState, meas: Measurement, freeze: bool) -> StepResult:
        core, g, rb = self.core, self.gains, self.robust
        n, m, T = self.dims.n, self.dims.m, self.T
        q, qd, f_n, t = meas.q, meas.qd, np.asarray(meas.f_n, dtype=float), float(meas.t)
        for label, v, size in (('q', q, n), ('qd', qd, n), ('f_n', f_n, m)):
            if np.shape(v) != (size,) or not np.all(np.isfinite(v)):
                raise ValueError(f'measurement {label}: {v!r} must be {size} finite values')
        # 1. conditioning (F)
        qd_f = np.array(qd, dtype=float) if state.qd_f is None else low_pass(state.qd_f, qd, self.alpha_v)
        # (D) over the samples' own spacing dt; an irregular one (dt outside [T/2, 3T/2]: a lost,
        # repeated or late sample) uses LP(q') alone for this step, with its bound (L)
        w, dt = rb.qd_from_q, (t - state.t_q if state.t_q is not None else np.nan)
        if w > 0 and state.q is not None and 0.5 * T <= dt <= 1.5 * T:
            qd_c = w * backward_difference(state.q, q, dt) + (1.0 - w) * qd_f
            e_qd = w * 0.5 * dt * rb.qdd_max + (1.0 - w) * self.e_qd_filter
        else:
            qd_c, e_qd = qd_f, self.e_qd_filter
        f_f = f_n.copy() if state.f_f is None else low_pass(state.f_f, f_n, self.alpha_f)
        js = core.model.evaluate(q, qd_c)
        geo = core.surface.evaluate(js.x, js.J @ qd_c, t)
        ts = task_space(js, geo, qd_c, self.bounds)
        r_f, r_f_dot = ts.r[:m], ts.r_dot[:m]
        # 2. contact phase and identification
        f_nd = core.f_nd(t)
        ph = advance(state.phase, t, f_f, r_f, self.phase_cfg)
        identified = ~np.isnan(ph.k_e_id)
        k_id = np.where(identified, ph.k_e_id, 0.0)
        # 3. stiffness interval per normal: the prior (10), intersected with k_e,id (1 +- rho_k)
        rho_k = rb.k_e_rel_error
        k_low = np.where(identified, np.maximum(self.k_lo, (1.0 - rho_k) * k_id), self.k_lo)
        k_up = np.where(identified, np.minimum(self.k_hi, (1.0 + rho_k) * k_id), self.k_hi)
        K_e_hat = np.where(np.diag(identified), np.diag(0.5 * (k_low + k_up)), self.K_e_prior)
        delta_Ke = np.where(identified[:, None] | identified[None, :], np.diag(0.5 * (k_up - k_low)),
                            self.delta_Ke_prior)
        scale = min(1.0, self.force_gain_max / (T * float(np.max(np.abs(np.linalg.eigvals(g.D_f @ np.diag(k_up)))))))
        D_f = scale * g.D_f
        # Gamma: the adaptation's rate Gamma |Y_1|^2 / D_f (on s = 0) at most adaptation_ratio of
        # the slowest force loop rate lambda_min(D_f diag(k_low)), |Y_1| <= max |f_nd'| (R4)
        lam_f = float(np.min(np.abs(np.linalg.eigvals(D_f @ np.diag(k_low)))))
        lam_a = float(np.max(np.abs(np.linalg.eigvals(g.Gamma)))) * self.f_nd_rate_max ** 2 / float(
            np.min(np.abs(np.linalg.eigvals(D_f))))
        Gamma = g.Gamma * min(scale, rb.adaptation_ratio * lam_f / lam_a) if lam_a > 0 else g.Gamma
        # the force the law works on: the observer (O) once k_e is identified, else the filtered f_n;
        # its error bound (B), else the filter's lag bound (L), goes into (R1)
        e_r = np.abs(ts.J_q) @ np.full(n, e_qd)
        e_f_lag = self.f_lag_time * k_up * (np.abs(r_f_dot) + e_r[:m])
        observe = identified & (ph.phase != APPROACH) & (rb.observer_cutoff > 0) & (state.f_hat is not None)
        if np.any(observe):
            k_hat, delta_k = 0.5 * (k_low + k_up), 0.5 * (k_up - k_low)
            a_o = loop_alpha(self.alpha_o, T, np.abs(D_f).sum(axis=1), delta_k)
            f_hat = np.where(observe, predict_correct(state.f_hat, r_f, state.r_f, k_hat, f_n, a_o), f_f)
            f_hat_bound = np.where(observe, error_bound(state.f_hat_bound, r_f, state.r_f, delta_k, a_o), e_f_lag)
        else:
            f_hat, f_hat_bound = f_f, e_f_lag
        # desired trajectories
        r_pd, r_pd_dot, r_pd_ddot = core.r_pd(t)
        f_d, f_d_dot, f_d_ddot = desired_force(ph, t, f_nd, rb.touch_force, rb.ramp_time)
        e_p, e_p_dot = ts.r[m:] - r_pd, ts.r_dot[m:] - r_pd_dot
        e_f = f_hat - f_d
        e_I = np.zeros(m) if state.e_I is None or ph.phase == APPROACH else state.e_I
        # 4. adaptation: identified start, guaranteed box, dead zone, gating
        P = core.parameterization
        beta_hat, beta_lo, beta_hi = state.beta_hat.copy(), g.beta_min.copy(), g.beta_max.copy()
        if np.any(identified):
            lo, hi = 1.0 / k_up[identified], 1.0 / k_low[identified]
            beta_lo[identified] = np.clip(lo, g.beta_min[identified], g.beta_max[identified])
            beta_hi[identified] = np.clip(hi, g.beta_min[identified], g.beta_max[identified])
            reset = identified & ((ph.phase == RAMP) | np.isnan(state.phase.k_e_id))
            beta_hat[reset] = np.clip(1.0 / k_id[reset], beta_lo[reset], beta_hi[reset])
        # (R5): a release from an overloaded touch, unidentified: feedforward speed held to the approach speed
        touched = ~identified & (ph.phase == RAMP) & (state.phase.phase == APPROACH) & (ph.f_start < f_nd[0])
        if np.any(touched):
            rate_max = RAMP_SLOPE / rb.ramp_time * np.abs(ph.f_start - f_nd[0]) + self.f_nd_rate_max
            beta_hat[touched] = np.minimum(beta_hat, rb.approach_speed / rate_max)[touched]
        beta_hat = np.clip(beta_hat, beta_lo, beta_hi) if g.adaptation == 'adaptive' else g.beta_hat_0.copy()
        contact_lost = bool(ph.phase != APPROACH and np.any((f_d < 0) & (np.abs(f_f) < g.contact_threshold)))
        adapting = g.adaptation == 'adaptive' and ph.phase == TRACK and not freeze and not contact_lost
        Y_1, Y_2 = P.Y_1(f_d_dot), P.Y_2(f_d_dot)
        rate = np.zeros_like(beta_hat)
        if adapting:
            e_dz = e_f - np.clip(e_f, -rb.dead_zone, rb.dead_zone)
            rate = adaptation_rate(Gamma, Y_1, e_dz, beta_hat, g.sigma, g.beta_hat_0)
            rate = project_rate(beta_hat, rate, beta_lo, beta_hi)
        # design functions (16), z_1' (21), delta_z2 (22); APPROACH: z_f = -v_a, z_f' = 0
        if ph.phase == APPROACH:
            z = np.concatenate([np.full(m, -rb.approach_speed), r_pd_dot - g.D_p @ e_p])
            z_1_dot = np.concatenate([np.zeros(m), r_pd_ddot - g.D_p @ e_p_dot])
            dz2, dz = np.zeros(n), np.zeros(n)
            e_I_next = np.zeros(m)
            dz1 = np.concatenate([np.zeros(m), np.abs(g.D_p) @ e_r[m:]])
        else:
            # (R3): z_f = Y_1 beta_hat + Y_2 - D_f (e_f + e_I), e_I' = omega_I e_f (held at its limit)
            omega_I = 0.0
            if rb.integral_ratio > 0 and np.all(identified) and not contact_lost:
                omega_I = rb.integral_ratio * float(np.min(np.abs(np.linalg.eigvals(D_f @ np.diag(k_low)))))
            e_I_rate = omega_I * e_f
            e_I_next = np.clip(e_I + T * e_I_rate, -rb.integral_limit, rb.integral_limit)
            e_I_rate = np.where(e_I_next == e_I + T * e_I_rate, e_I_rate, 0.0)
            z = law.design_functions(Y_1, Y_2, beta_hat, D_f, e_f + e_I, r_pd_dot, g.D_p, e_p)
            z_1_dot = law.z1_dot(Y_1, rate, P.Y_1(f_d_ddot), beta_hat, P.Y_2(f_d_ddot), D_f, K_e_hat, r_f_dot,
                                 f_d_dot, r_pd_ddot, g.D_p, e_p_dot)
            z_1_dot[:m] -= D_f @ e_I_rate
            dz2 = law.delta_z2(D_f, delta_Ke, np.abs(r_f_dot) + e_r[:m], n)
            dz = np.concatenate([np.abs(D_f) @ f_hat_bound, np.zeros(n - m)])
            dz1_f = (np.abs(D_f @ K_e_hat) @ e_r[:m] + omega_I * np.abs(D_f) @ f_hat_bound
                     + (np.abs(Y_1 @ Gamma @ Y_1.T) @ f_hat_bound if adapting else 0.0))
            dz1 = np.concatenate([dz1_f, np.abs(g.D_p) @ e_r[m:]])
        # (R3) on the motion side: z_p = r_pd' - D_p (e_p + e_Ip), e_Ip' = omega_p e_p
        e_Ip = np.zeros(n - m) if state.e_Ip is None else state.e_Ip
        omega_p = rb.integral_ratio * float(np.min(np.linalg.eigvalsh(g.D_p)))
        e_Ip_rate = omega_p * e_p
        e_Ip_next = np.clip(e_Ip + T * e_Ip_rate, -rb.integral_limit_p, rb.integral_limit_p)
        e_Ip_rate = np.where(e_Ip_next == e_Ip + T * e_Ip_rate, e_Ip_rate, 0.0)
        z[m:] -= g.D_p @ e_Ip
        z_1_dot[m:] -= g.D_p @ e_Ip_rate
        s = ts.r_dot - z
        delta_lag = (np.abs(ts.H) @ dz1 + np.abs(ts.C_r) @ dz + (np.abs(ts.L_r) + ts.delta_Lr) @ f_hat_bound
                     + np.abs(g.K_s) @ (e_r + dz) + self._velocity_terms_lag(q, ts, geo, z, e_qd))
        delta_r = law.robust_bound(ts.delta_H, ts.H, z_1_dot, dz2, ts.delta_C, z, ts.delta_G, ts.delta_Ft,
                                   ts.delta_Ftilde, ts.delta_Lr, f_hat) + delta_lag
        # 5. the layer from the margin (M3)
        layer = choose_layer(ts.H, g.K_s, g.epsilon, delta_r, g.Delta, T, self.gain_max)
        # 6. T_r (23) with sat(s/Delta)
        T_r = law.task_force(ts.H, z_1_dot, ts.C_r, z, ts.G_r, ts.F_t, ts.L_r, f_hat, delta_r, layer.K_s,
                             g.epsilon, s, layer.Delta)
        tau_raw = ts.J_q.T @ T_r
        if not np.all(np.isfinite(tau_raw)):
            raise ValueError(f'tau: non-finite torque {tau_raw!r}')
        tau = np.clip(tau_raw, -self.effort_limits, self.effort_limits)
        tracks_force = ph.phase != APPROACH          # APPROACH tracks the speed -v_a, no force
        new_beta = np.clip(beta_hat + T * rate, beta_lo, beta_hi) if adapting else beta_hat
        diag = RobustDiagnostics(
            e_p=e_p, e_f=f_n - f_nd[0], s=s, z=z, z_1_dot=z_1_dot, delta_r=delta_r, r=ts.r, r_dot=ts.r_dot, T_r=T_r,
            tau_raw=tau_raw, K_f_hat=P.K_f(beta_hat), saturated=bool(np.any(np.abs(tau_raw) > self.effort_limits)),
            contact_lost=contact_lost, sigma_min=ts.sigma_min, loop_gain=layer.gain, loop_gain_max=layer.gain_max,
            Delta=layer.Delta, phase=PHASE_NAMES[ph.phase], f_d=np.where(tracks_force, f_d, np.nan), k_e_id=ph.k_e_id,
            D_f=D_f, delta_lag=delta_lag, adapting=adapting, K_s=layer.K_s, e_f_d=np.where(tracks_force, e_f, np.nan),
            f_hat=f_hat, f_hat_bound=f_hat_bound)
        return StepResult(tau=tau, state=RobustState(new_beta, qd_f, f_f, ph, e_I_next, e_Ip_next, f_hat, f_hat_bound,
                                                     r_f.copy(), np.array(q, dtype=float), t), diagnostics=diag)

    def _velocity_terms_lag(self, q: np.ndarray, ts, geo, z: np.ndarray, e: float) -> np.ndarray:
        """The part of (R1) from the model terms evaluated at the filtered q': C_r z and
        F_t = -H v_t' - C_r v_t of (7) change with q' only through C(q, q') and J'(q, q'),
        both linear in q', so with A_j = J_q^-T C(q, e_j) J_q^-1 - ^H J_r J'(q, e_j) J_q^-1
        (the change of C_r per unit of q'_j) the change is at most
        sum_j |A_j| e_q' (|z| + |v_t|); the viscous friction bound b_v |q'| of delta_F~
        (10) adds |J_q^-T| b_v e_q' (e = e_q' [rad/s] of this step). (n,) [N]."""
        n, model = self.dims.n, self.core.model
        Ji, A = ts.J_q_inv, np.zeros((n, n))
        for j in range(n):
            e_j = np.zeros(n)
            e_j[j] = 1.0
            C_j, Jd_j = model.dynamics(q, e_j)[1], model.kinematics(q, e_j)[2]
            A += np.abs(Ji.T @ C_j @ Ji - ts.H @ geo.J_r @ Jd_j @ Ji)
        return e * (A @ (np.abs(z) + np.abs(geo.v_t)) + np.abs(Ji.T) @ self.gains.joint_viscous_bound)

    def reset_adaptation(self, state: RobustState) -> RobustState:
        """Forget what was learnt about the surface: beta_hat back to beta_hat_0 and the
        identified stiffness (and its least-squares sums) cleared, so the prior (10) holds
        again until k_e is identified anew from the current touch point (filters, phase and
        integral terms kept)."""
        ps = state.phase
        m = self.dims.m
        fresh = dataclasses.replace(ps, k_e_id=np.full(m, np.nan), sums=np.zeros((m, 6)))
        return dataclasses.replace(state, beta_hat=self.gains.beta_hat_0.copy(), phase=fresh)


def split_params(params: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The core's parameters (structure and GAIN_TABLE) and the ``robust.*`` ones of a flat
    controller parameter mapping; node-only keys (law, use_sim_time, ...) are left out."""
    core_keys = set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)
    return ({k: v for k, v in params.items() if k in core_keys},
            {k: v for k, v in params.items() if k.startswith(PREFIX)})


def build_robust(params: Mapping[str, Any]) -> RobustVSA:
    """The robust VSA law from the flat controller parameters of a params YAML section
    (e.g. ``load_params('config/robust_case1.yaml')['vsa_controller']``); ValueError names
    a bad field."""
    core_params, robust_params = split_params(params)
    core, gains = build(core_params)
    return RobustVSA(core, gains, make_robust_gains(robust_params))
