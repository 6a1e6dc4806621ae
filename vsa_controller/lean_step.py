"""The controller node's per-period law call with its compiled kernels called directly.

Yao, Chan and Wang, Automatica 30(9), 1994. What one node step computes from a measured
state and wrench is, on the paper's arm and surfaces, six compiled calls: the tool's
placement (``chain_kernel.tool_placement``), the normal force of (9) from the wrench
(``fast_kernel.normal_force``), the errors e_p of (34) and e_f = f_n - f_nd at the
measurement (``delay_kernel.errors``), in realtime the disturbance estimate and the
prediction d periods ahead (``chain_kernel.observe_predict``, vsa_controller.delay), and
the step itself, (4)-(7), (10)-(25) and the adaptation (17) (``chain_kernel.step_terms``,
``fast_kernel.vsa_step``). Reached through the public methods (DelayCompensator.tool_pass,
normal_force, observe_and_predict, errors, VSAController.step) each call comes with its
checks, fresh buffers and result records, which on this arm cost more than the kernels
(in a tight loop, `benchmarks/bench_delay_prediction.py`: 67 us per step against 53 us for
the same calls made here).

:class:`LeanStep` makes the same calls on the same arrays, in the same order, with its
buffers allocated once and the checks made once for the whole node (the joint order is
Pinocchio's, both compiled passes read the arm, the surface has closed forms, the law is
the paper's): so the numbers are the public path's bit for bit
(test/test_lean_step.py holds them equal on random states, with and without the
prediction). Where a call would not answer (a kernel reports a fault or a non-finite
input, the controller's surface was replaced, the force trend is not known yet) it
returns None and the node takes the public path, which answers as before (the reference
step on a fault).

:meth:`LeanStep.answer` is what the node calls first: measure, the veto of (17)'s
adaptation (plausibility.adaptation_allowed's on a trusted wrench) and step or
predicted_step as one compiled call (vsa_controller.lean_kernel), again bit for bit the
separate calls' numbers (test/test_lean_step.py). It removes the Python between the six
kernels: 16 us of the realtime answer's 238 us, 8 of lockstep's 220, side by side with the
separate calls (`benchmarks/bench_node_answer_ab.py`). The node warms it up at start-up.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from . import chain_kernel as CK
from . import delay_kernel as DK
from . import fast_kernel as K
from . import lean_kernel as LK
from .controller import ControllerState, Gains, StepResult, VSAController
from .delay import DelayCompensator, _f64
from .supervisor import make_limits


class Measured(NamedTuple):
    """A state's measured force and errors: f_n (m,) [N] of (9), e_p (n-m,) [m] of (34),
    e_f = f_n - f_nd (m,) [N] (None: not computed, the lockstep step reports its own)."""

    f_n: np.ndarray
    e_p: np.ndarray | None
    e_f: np.ndarray | None


class Answer(NamedTuple):
    """One law call's answer (LeanStep.answer): the step's output vector ``out``
    (fast_step's layout: LeanStep.result makes the StepResult of it), its tau (n,) [N m] and
    next beta_hat (k,) (views of out), f_n (m,) [N] of (9) at the measurement, e_p (n-m,)
    [m] and e_f (m,) [N] at the measurement (the step's own without the prediction),
    whether (17)'s adaptation froze, and the disturbance estimate to keep (the
    prediction's; w_hat as given without it)."""

    out: np.ndarray
    tau: np.ndarray
    beta_hat: np.ndarray
    f_n: np.ndarray
    e_p: np.ndarray
    e_f: np.ndarray
    frozen: bool
    w_hat: np.ndarray | None


class LeanStep:
    """The node's law call on the compiled kernels (module docstring) for ``ctrl`` and, when
    the node predicts over its loop delay, its DelayCompensator ``comp``.

    Build it with :meth:`build`, which returns None where the public path must answer every
    step (fast path off, an arm a compiled pass does not read, joints not in Pinocchio's
    order, a surface without closed forms)."""

    @classmethod
    def build(cls, ctrl: VSAController, comp: DelayCompensator | None) -> LeanStep | None:
        fast = ctrl.fast_path()
        if fast is None or fast._chain is None or fast._to_pin is not None or fast.surface_kind == K.SURFACE_GIVEN:
            return None
        if comp is not None:
            if comp.ctrl is not ctrl or comp._chain is None or not comp._identity or not comp.fast:
                return None
            if ctrl.surface is not comp._surface:
                comp._closed_forms()
            if not comp._e_kind or (comp._n_kind == CK.NORMALS_GIVEN and comp._N_static is None):
                return None
        return cls(ctrl, comp)

    def __init__(self, ctrl: VSAController, comp: DelayCompensator | None) -> None:
        self.ctrl, self.comp, self.fast = ctrl, comp, ctrl.fast_path()
        fast = self.fast
        n, m = ctrl.dims.n, ctrl.dims.m
        self.n, self.m, self.p = n, m, n - m
        self.T = float(ctrl.T)
        self._J6, self._H = np.zeros((6, n)), np.zeros((4, 4))
        self._q1, self._qd1, self._f_pred = np.zeros(n), np.zeros(n), np.zeros(m)
        self._x = np.zeros(0 if comp is None else comp._rows_c.size)   # (the prediction's x, unread)
        self._commands: dict[int, np.ndarray] = {}
        self._flags = np.zeros(1)
        L = fast.layout
        self._tau_at, self._beta_at, self._e_p_at, self._e_f_at = L['tau'], L['beta_hat'], L['e_p'], L['e_f']
        self._s_at, self._flags_at = L['s'].start, fast.n_out - 3      # (saturated, contact_lost, sigma_min)
        self._zero_n = np.zeros(n)
        self._limits: tuple[object, np.ndarray] = (None, np.zeros(5))
        self._surface = ctrl.surface
        #: steps these calls answered (the others went to the public path); of them by answer
        self.answered = self.whole = 0
        # each call's fixed arguments (read-only model data and work buffers), gathered once
        self._ints, self._floats, self._terms = fast._chain
        self._force_fixed = (fast.rows, fast.surface_kind, fast.surface_par, m)
        self._vsa_fixed = (fast._M_raw, fast._C_raw, fast._G_raw, fast.s_coef, fast.rho_coef, fast._J6, fast._dJ6,
                           fast._x3, fast.perm, fast.rows, fast.surface_kind, fast.surface_par, fast._no_geo,
                           fast.traj_p, fast.traj_f, fast.basis, fast.K_f0)
        if comp is not None:
            self._errors_fixed = (comp._e_kind, comp._par, comp._A_p, comp._origin)
            self._errors_rows = (comp._rows_c, comp._traj)
            self._predict_fixed = (comp.substeps, comp._n_kind, comp._par, comp._N_given, comp._rows_c)
        # answer's: the measurement's pass (the predictor's arm and buffers when there is one, as
        # in measure), its force, then the step's chain
        fixed_m = ((*comp._chain, self._J6, self._H) if comp is not None
                   else (self._ints, self._floats, fast._J6_scratch, fast._H))
        self._answer_head = (*fixed_m, self._ints, self._floats, self._terms)
        self._answer_force = (fast.rows, fast.surface_kind, fast.surface_par)
        if comp is not None:
            self._answer_predict = (comp.substeps, comp._n_kind, comp._par, comp._N_given)

    def current(self) -> bool:
        """Whether the controller still has the fast path and surface this was built on (a
        field assigned to the controller rebuilds its fast path: VSAController.__setattr__)."""
        ctrl = self.ctrl
        return ctrl._fast is self.fast and ctrl.surface is self._surface

    # -- the measurement: f_n (9) and the errors (34) -----------------------------------
    def measure(self, q: np.ndarray, force: np.ndarray, t: float, f_nd: np.ndarray) -> Measured | None:
        """f_n of (9) at q (n,) [rad] from the force on the environment ``force`` (3,) [N] in
        the tool frame at t [s], and with the prediction (``comp`` given) the errors at the
        measurement for f_nd (m,) [N] = f_nd(t): what VSAController.force_from_wrench (or
        DelayCompensator.tool_pass, normal_force and errors) give. None: the public path
        answers (arrays not C-contiguous float64 of their sizes, the surface replaced)."""
        if not self.current() or _f64(q, self.n) is None or _f64(force, 3) is None:
            return None
        comp, t = self.comp, float(t)
        f_n = np.empty(self.m)
        if comp is None:            # as FastStep.force_from_wrench: its chain and its buffers
            fast = self.fast
            CK.tool_placement(self._ints, self._floats, q, fast._J6_scratch, fast._H)
            K.normal_force(fast._H, force, *self._force_fixed, t, f_n)
            return Measured(f_n, None, None)
        f_nd = _f64(f_nd, self.m)
        if f_nd is None:
            return None
        H = self._H                 # as DelayCompensator.tool_pass, normal_force and errors
        CK.tool_placement(*comp._chain, q, self._J6, H)
        K.normal_force(H, force, *self._force_fixed, t, f_n)
        e = np.empty(self.n)
        DK.errors(*self._errors_fixed, H, *self._errors_rows, t, f_n, f_nd, e)
        return Measured(f_n, e[:self.p], e[self.p:])

    @classmethod
    def warm_up(cls, ctrl: VSAController, gains: Gains, comp: DelayCompensator | None = None) -> None:
        """Compile answer's kernels now (or load them from numba's cache: a cold compile takes
        seconds, which the first control step must not pay), for ctrl and, when given, its
        predictor comp, on a throw-away state at rest in contact. Nothing of ctrl or comp
        changes."""
        lean = cls.build(ctrl, comp)
        if lean is not None:
            lean.warm(gains)

    def warm(self, gains: Gains) -> None:
        """warm_up for this instance (its counters and the predictor's force trend kept)."""
        n, m = self.n, self.m
        q, qd, f = np.full(n, 0.5), np.zeros(n), np.full(m, -5.0)
        state, force, saved = self.ctrl.initial_state(gains), np.array([0.0, 0.0, 5.0]), (self.answered, self.whole)
        ans = self.answer(gains, state, q, qd, force, 0.0, f, False, True, 0.5)
        if ans is not None:
            self.quiet(ans, f, False, 0.0, None, make_limits())
        if self.comp is not None:
            f_rate = self.comp._f_rate.copy()
            self.answer(gains, state, q, qd, force, 0.0, f, False, True, 0.5, [np.zeros(n)], qd, np.zeros(n), f)
            self.comp._f_rate[:] = f_rate
        self.answered, self.whole = saved

    # -- the whole call ------------------------------------------------------------------
    def answer(self, gains: Gains, state: ControllerState, q: np.ndarray, qd: np.ndarray, force: np.ndarray,
               t: float, f_nd: np.ndarray, stale: bool, age_ok: bool, contact_threshold: float,
               sent: list[np.ndarray] | None = None, qd_prev: np.ndarray | None = None,
               tau_prev: np.ndarray | None = None, f_prev: np.ndarray | None = None,
               w_hat: np.ndarray | None = None) -> Answer | None:
        """measure, the adaptation's veto and step (``sent`` None or empty) or predicted_step
        (``sent`` the commands acting over the horizon, oldest first) in one compiled call
        (vsa_controller.lean_kernel), bit for bit what those calls give. The veto is
        plausibility.adaptation_allowed's for a trusted wrench: ``stale`` (the wrench is not
        this state's) or not ``age_ok`` (its age beyond gate.wrench_max_age) or not every
        f_n_i <= -contact_threshold freezes (17). Arguments otherwise as for measure and
        predicted_step. None where those calls would not answer (the public path answers)."""
        n, m = self.n, self.m
        if (not self.current() or _f64(q, n) is None or _f64(qd, n) is None or _f64(force, 3) is None
                or _f64(f_nd, m) is None):
            return None
        fast, t = self.fast, float(t)
        beta_hat = state.beta_hat
        if _f64(beta_hat, fast.k) is None:
            return None
        f_n, out, flags = np.empty(m), np.empty(fast.n_out), self._flags
        g = fast._packed(gains)
        d = len(sent) if sent else 0
        if not d:
            status = LK.answer(*self._answer_head, q, qd, force, t, *self._answer_force, bool(stale), bool(age_ok),
                               float(contact_threshold), *self._vsa_fixed, g, self.T, fast.effort_limits, beta_hat,
                               f_n, flags, out)
            if status != 0:
                return None
            self.answered += 1
            self.whole += 1
            return Answer(out, out[self._tau_at], out[self._beta_at], f_n, out[self._e_p_at], out[self._e_f_at],
                          bool(flags[0]), w_hat)
        comp = self.comp
        if comp is None or _f64(f_prev, m) is None:
            return None
        horizon = self._horizon(sent, qd_prev, tau_prev, w_hat)
        if horizon is None:
            return None
        observe, commands, has_w = horizon
        e, w_out = np.empty(n), np.empty(n)
        status = LK.predicted_answer(*self._answer_head, q, qd, force, t, f_nd, *self._answer_force,
                                     *self._errors_fixed, *self._errors_rows, bool(stale), bool(age_ok),
                                     float(contact_threshold), f_prev, comp._f_rate,
                                     w_hat if has_w else comp._zero_n, has_w, qd_prev if observe else qd,
                                     tau_prev if observe else qd, observe, comp.disturbance_gain, commands,
                                     *self._answer_predict, *self._vsa_fixed, g, self.T, fast.effort_limits,
                                     beta_hat, f_n, e, self._q1, self._qd1, self._f_pred, w_out, self._x, flags, out)
        if status < 0:
            return None
        self.answered += 1
        self.whole += 1
        return Answer(out, out[self._tau_at], out[self._beta_at], f_n, e[:self.p], e[self.p:], bool(flags[0]),
                      w_out if status & 2 else w_hat)

    def result(self, ans: Answer) -> StepResult:
        """The StepResult of an answer (VSAController.result_from_fast: its arrays views of
        ans.out), the records the public step returns."""
        return self.ctrl.result_from_fast(ans.out, self.fast)

    def quiet(self, ans: Answer, f_nd: np.ndarray, stale: bool, delay: float, Delta: np.ndarray | None,
              limits: Any) -> bool:
        """Whether no condition of the supervisor (vsa_controller.supervisor) holds on the
        step of ``ans``, judged as supervise judges the paper's law (input_from_step with
        ans.e_p, ans.e_f, the step's s and flags; f_nd (m,) [N] = f_nd(t); the wrench
        ``stale``; the loop ``delay`` [periods]; the layer Delta (n,) or None for 'sgn';
        SupervisorLimits ``limits``), without the step's records (lean_kernel.quiet). Then
        supervise's next state is supervisor.quiet_state(t). False also where it does not
        judge (a Delta that is not a float64 (n,)): supervise decides."""
        if Delta is not None and _f64(Delta, self.n) is None:
            return False
        src, lim = self._limits
        if src is not limits:
            lim = np.array([limits.max_e_p, limits.max_f_n, limits.max_e_f, limits.max_s, limits.max_delay],
                           dtype=float)
            self._limits = (limits, lim)
        return LK.quiet(ans.e_p, ans.e_f, ans.f_n, f_nd, ans.out, self._s_at, self._flags_at, self.n,
                        self._zero_n if Delta is None else Delta, Delta is not None, bool(stale), float(delay), lim)

    # -- the step -----------------------------------------------------------------------
    def step(self, gains: Gains, state: ControllerState, q: np.ndarray, qd: np.ndarray, t: float,
             f_n: np.ndarray, freeze: bool) -> StepResult | None:
        """VSAController.step at the measurement (t, q, q', f_n) itself (no prediction)."""
        n = self.n
        if not self.current() or _f64(q, n) is None or _f64(qd, n) is None or _f64(f_n, self.m) is None:
            return None
        return self._step(gains, state, q, qd, f_n, float(t), freeze)

    def predicted_step(self, gains: Gains, state: ControllerState, q: np.ndarray, qd: np.ndarray, t: float,
                       f_n: np.ndarray, freeze: bool, sent: list[np.ndarray], qd_prev: np.ndarray | None,
                       tau_prev: np.ndarray | None, f_prev: np.ndarray | None, w_hat: np.ndarray | None
                       ) -> tuple[StepResult, np.ndarray | None] | None:
        """DelayCompensator.observe_and_predict (the estimate w_hat from the last period, the
        measurement predicted len(sent) >= 1 periods ahead), then VSAController.step at the
        prediction: (the step's result, the new w_hat). Arguments as the node passes them to
        observe_and_predict (sent: the commands acting over the horizon, oldest first)."""
        comp = self.comp
        n, m, d, t = self.n, self.m, len(sent), float(t)
        if comp is None or not d or not self.current():
            return None
        # DelayCompensator.fused's checks (the kernels are compiled for C-contiguous float64;
        # without f_prev the force trend is the stiffness route, in Python)
        if _f64(q, n) is None or _f64(qd, n) is None or _f64(f_n, m) is None or _f64(f_prev, m) is None:
            return None
        horizon = self._horizon(sent, qd_prev, tau_prev, w_hat)
        if horizon is None:
            return None
        observe, commands, has_w = horizon
        w_out = np.empty(n)         # (kept by the caller as the next w_hat: never a work buffer)
        q1, qd1, f_pred = self._q1, self._qd1, self._f_pred
        status = CK.observe_predict(*comp._chain, q, qd, f_n, f_prev, True, comp._f_rate,
                                    w_hat if has_w else comp._zero_n, has_w, qd_prev if observe else qd,
                                    tau_prev if observe else qd, observe, comp.disturbance_gain, t, self.T, commands,
                                    *self._predict_fixed, q1, qd1, f_pred, w_out, self._x)
        if not status & 4:          # (0: a non-finite input; the public path answers it)
            return None
        res = self._step(gains, state, q1, qd1, f_pred, t + d * self.T, freeze)
        if res is None:
            return None
        return res, (w_out if status & 2 else w_hat)

    def _horizon(self, sent: list[np.ndarray], qd_prev: np.ndarray | None, tau_prev: np.ndarray | None,
                 w_hat: np.ndarray | None) -> tuple[bool, np.ndarray, bool] | None:
        """For the prediction's call (DelayCompensator.fused's checks): whether the estimate
        is observed (the previous q' and command known and usable), the commands (d, n) of
        the horizon in a buffer, whether w_hat is given; None where the public path answers
        (w_hat not a float64 (n,), a previous sample the kernel is not compiled for)."""
        comp, n = self.comp, self.n
        if w_hat is not None and _f64(w_hat, n) is None:
            return None
        observe = comp.disturbance_gain != 0.0 and _f64(qd_prev, n) is not None and _f64(tau_prev, n) is not None
        if not observe and comp._observable(qd_prev, tau_prev):
            return None
        d = len(sent)
        commands = self._commands.get(d)
        if commands is None:
            commands = self._commands[d] = np.empty((d, n))
        for i, command in enumerate(sent):
            commands[i] = command
        return observe, commands, w_hat is not None

    def _step(self, gains: Gains, state: ControllerState, q: np.ndarray, qd: np.ndarray, f_n: np.ndarray, t: float,
              freeze: bool) -> StepResult | None:
        """FastStep.step_into on checked q, q', f_n, wrapped as VSAController.step wraps it."""
        fast = self.fast
        beta_hat = state.beta_hat
        if _f64(beta_hat, fast.k) is None:
            return None
        CK.step_terms(self._ints, self._floats, q, qd, self._terms)
        out = np.empty(fast.n_out)
        status = K.vsa_step(*self._vsa_fixed, fast._packed(gains), self.T, fast.effort_limits, q, qd, f_n, t,
                            beta_hat, bool(freeze), out)
        if status != K.STATUS_OK:   # a fault: the reference step answers it (and reports it)
            return None
        self.answered += 1
        return self.ctrl.result_from_fast(out, fast)
