"""Loop delay compensation: the step is computed for the measurement predicted d T ahead.

Yao, Chan and Wang, Automatica 30(9), 1994. The law (23)-(25) with the boundary layer of
Remark 2 is designed for a torque that acts at the sample it was computed from. A
realtime loop applies the answer to the state at t_k only over [t_{k+d}, t_{k+d+1})
(d = 1 nominally, 2 when compute and transport exceed a period). This module predicts,
with the controller's own model of the arm (its inertia bounds, see below), the
measurement at t_k + d T from the one at t_k and the d commands already sent that act
over [t_k, t_k + d T); the step is then computed at t_k + d T for the predicted
measurement, so its torque acts at the state it was computed for.

Why the paper's Delta then holds with delay. Inside the layer, |s_i| <= Delta_i,
sat(s/Delta) = s/Delta and (23) with (6) gives

    H s' = -K_L s + w,   K_L = K_s + diag((eps + delta_r) / Delta),   |w_i| <= (delta_r)_i   (25)

(w the model error that delta_r bounds). Held over a sample T, per mode of H^-1 K_L with
a = T lambda(H^-1 K_L) (the in-layer loop gain T H^-1 (K_s + (eps + delta_r)/Delta) of the
README's "The paper's arm"), the torque from s_{k-d} gives

    s_{k+1} = s_k - a s_{k-d},   characteristic polynomial  z^{d+1} - z^d + a,

stable iff 0 < a < 2 sin(pi / (2 (2d + 1))): a < 2 for d = 0, a < 1 for d = 1, a < 0.618
for d = 2, a < 0.445 for d = 3. Remark 2's layer is thin when a is close to the d = 0
limit; on the paper's arm with Delta = [0.01, 0.015] it holds d = 1 and loses d = 2
(test/test_delay_margin.py). With prediction, the command from step k is computed from
s^_k, the prediction of s_{k+d}: with ^a = T lambda(H_p^-1 K_L) the gain of the model H_p
the prediction integrates, s^_k = s_k - ^a (s^_{k-1} + ... + s^_{k-d}), and the loop becomes

    (z - 1)(z^d + ^a (z^{d-1} + ... + 1)) + a = 0,   i.e.   z^{d+1} - (1 - ^a) z^d + (a - ^a) = 0.

With an exact model (a = ^a) its roots are 1 - ^a and d at 0: the delay-free loop (d = 0,
stable for a < 2) whatever d, which is why the paper's Delta holds. The model matters:
for d = 1 the loop is stable iff |a - ^a| < 1 and ^a < 1 + a / 2 (Jury), so a prediction
model *lighter* than the arm (^a > a) can break it. The controller's estimate ^M is
exactly that in Section 4's spirit (links 20 % light, tool left out): along the paper's
case 1, a = 0.16 .. 0.96 and ^a / a = 1.34 .. 1.66 with ^M, and predicting with ^M makes
d = 1 worse than not predicting (rms e_f 0.6 N, saturated torques). The prediction
therefore integrates the *heaviest* arm the bounds (10) admit, M_u = sum_b (s_b + rho_b)
M_b (robot_model's docstring; C_u with it, gravity kept at ^G), so that r = ^a / a <= 1
for every arm inside the bounds: for d = 1 the loop is then stable whenever
a (1 - r) < 1, i.e. for every a < 1 / (1 - r_min), about 1.8 on the paper's arm (r_min
about 0.45, the lightest arm the bounds admit against the heaviest); for d = 2, 3 the
roots stay inside the unit circle over the paper's range of a (the tests compute them
along case 1).

What the prediction does not know. Unmodelled joint and surface friction, the
disturbance f~ and the inertia error leave an acceleration error; on the paper's arm
the surface friction (mu |f_n| = 2 N at the tool, bounded by delta_Lr |f_n| in (10)) is
the largest, about 0.5 N m, several rad/s^2 through the light distal inertia. A lumped
torque w (n,) is therefore estimated from the last period (``observe``: what (1) with the
prediction model misses between the last two samples) and low-pass filtered with gain
DISTURBANCE_GAIN per sample (an unfiltered estimate differentiates q' and, under
jittered delay, the wrong belief about which command acted, and destabilises the loop);
w is held over the horizon. What remains, the change dw of w over d T plus the filter's
lag (w is made of the terms that delta_r of (25) bounds, so |w| <= |J_q^T| delta_r),
leaves s^ off by about d T |H^-1| |J_q^-T dw|; it acts through K_L as a further
disturbance of size |K_L (s^ - s)| and widens the layer by about |s^ - s|, exactly as a
model error of that size would in Remark 2.

The normal force. K_e is unknown (the controller's ^K_e = 500 N/m against a true 5000
N/m in Section 4), so the stiffness route f_n + ^K_e (r^_f - r_f) would mispredict the force
change by (K_e - ^K_e) dr_f, bounded by delta_Ke d T |r_f'|, the bound delta_z2 of (22)
integrated over the horizon. The measured trend carries the true K_e: with f_n_prev (the
previous sample's f_n) the force is extrapolated linearly,
f_n(t + tau) = min(0, f_n + tau (f_n - f_n_prev) / T) (the contact only pushes, (8)), with
error of order (d T)^2 |f_n''| / 2 (plus (1 + 2d) times the force noise); without
f_n_prev it falls back to the stiffness
route with the law's own ^K_e of (21) (K_e_hat, or ^K_f^-1 for K_e_hat_mode 'from_K_f').
Either error reaches s through z_f (16) as D_f |f_n^ - f_n| and T_r through ^L_r f_n.

Integration: the zero-order-held torque of each period, ``substeps`` constant-acceleration
sub-steps per period (q+ = q + h q' + h^2/2 q'', q'+ = q' + h q''; the forward dynamics
of one model of the prediction inertia, the force term J^T N f_n re-evaluated per
sub-step). Two implementations, the tests holding them to 1e-12 of the numpy reference
(``fast=False``, ``integrate_reference``: Pinocchio's ABA):

- the split calls ``observe`` then ``predict`` (what vsa_tools.fast_run uses) with
  Pinocchio's ABA and the arithmetic between its calls compiled (vsa_controller.delay_kernel);
- the one-pass path, ``observe_and_predict`` with ``fast`` (joints in Pinocchio's order;
  what the node uses), answered by ``fused``: one call of
  vsa_controller.chain_kernel.observe_predict, the kinematics, the estimate's RNEA and the
  whole horizon (q'' by a Cholesky solve of that model's M, equal to ABA to rounding)
  compiled, for any arm chain_kernel reads (every revolute and prismatic arm; otherwise
  the split calls answer).

Cost on the paper's arm (benchmarks/bench_delay_prediction.py, a tight loop, a noisy host):
``observe_and_predict`` with ``errors_at``, what the node does per step, about 33 us
against about 140 us for ``observe``, ``predict`` and ``measured_errors``; in the node's
loop, with caches gone cold between periods, about 33 us for ``observe_and_predict``
alone (it was about 70 us with the Pinocchio calls). The node makes the pass at the
measurement ahead (``tool_pass``) and takes from it the normal force (``normal_force``, no
kinematics pass of force_from_wrench's own) and the errors (``errors``).

Measured limits (vsa_tools.fast_run, case 1, 4 s): any constant delay d = 1, 2, 3 with
loop_delay = d tracks as without delay; a delay jittering between 1 and 2 periods holds
with loop_delay = 1 or 2, and with sensor noise (q' 0.002 rad/s, force 0.1 N) when the
longer delay is rare (10 % of periods), not when it is half of them (rms e_f about 2 N),
nor under jitter up to 3 periods with loop_delay 1 or 2. loop_delay should be the
loop's nominal delay; a thicker Delta buys the rest.

Use per control step k (what the node and vsa_tools.fast_run do), with the controller's
own last d + 1 commands tau_{k-d-1} .. tau_{k-1} (zeros before the first):

    w_hat = comp.observe(meas_k, qd_{k-1}, tau_{k-d-1}, f_n_{k-1}, w_hat)
    result = comp.step(gains, state, meas_k, [tau_{k-d} .. tau_{k-1}], f_n_{k-1}, w_hat)
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from . import chain_kernel as CK
from . import delay_kernel as DK
from .controller import ControllerState, Measurement, StepResult, VSAController
from .delay_kernel import advance, force_input
from .gains import Gains
from .robot_model import RobotModel, _split_bodies
from .smallvec import all_finite
from .surfaces import RotatingPlane, StaticPlanes
from .trajectories import CosineTrajectory

#: Parameters of the controller node for the delay compensation: default, meaning, lower bound.
DELAY_PARAMS: dict[str, tuple[Any, str, int]] = {
    'loop_delay': (0, ('command delay d [control periods] the design compensates: each step is computed for the '
                       'measurement predicted d T ahead by the model from the last d commands sent '
                       "(vsa_controller.delay); 0 = off, the paper's law unchanged"), 0),
}
DISTURBANCE_GAIN = 0.1
"""Per-sample gain g of the lumped-torque filter (time constant T / g = 25 ms at T = 2.5 ms)."""
MAX_LOOP_DELAY = 20
"""Largest loop_delay accepted [periods]: 50 ms at the paper's T, far past any loop that works."""


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ToolPass(NamedTuple):
    """The kinematics at one measured q (``DelayCompensator.tool_pass``): q (n,) [rad] the
    array it was computed for (the very object, our order), J6 (6, n) the tool Jacobian
    (LOCAL_WORLD_ALIGNED, Pinocchio's column order), H (4, 4) the tool frame's placement
    (world from tool, homogeneous), rows (d,) the workspace axes' indices."""

    q: np.ndarray
    J6: np.ndarray
    H: np.ndarray
    rows: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """(d,) [m] the tool position in the workspace axes."""
        return self.H[self.rows, 3]

    @property
    def R(self) -> np.ndarray:
        """(3, 3) the tool frame's rotation (world from tool)."""
        return self.H[:3, :3]


def _f64(v: Any, size: int) -> np.ndarray | None:
    """v when it is a C-contiguous float64 (size,) ndarray (what the compiled kernels are
    specialised for), else None."""
    if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (size,) and v.flags.c_contiguous:
        return v
    return None


def check_loop_delay(value: Any) -> int:
    """loop_delay as an int in [0, MAX_LOOP_DELAY]; ValueError naming the field otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)) or int(value) != value \
            or not 0 <= value <= MAX_LOOP_DELAY:
        raise ValueError(f'loop_delay: {value!r} must be a whole number of periods in [0, {MAX_LOOP_DELAY}]')
    return int(value)


def estimated_pinocchio_model(model: RobotModel, scale: np.ndarray | None = None
                              ) -> tuple[pin.Model, np.ndarray, int]:
    """One Pinocchio model whose inertias are sum_b scale_b (body b) of robot_model's
    docstring (default scale: the estimate s_b, so that its M, C, G are ^M, ^C, ^G of
    RobotModel.dynamics; scale = s_b + rho_b gives the heaviest arm the bounds admit).

    Returns (model, perm, tool frame id): perm[i] is the Pinocchio index of our joint i.
    """
    full = model._kin                                  # the nominal model with the configured gravity
    est = full.copy() if hasattr(full, 'copy') else pin.Model(full)
    bodies = _split_bodies(full)
    scale = dict(zip(model.body_names, model.s if scale is None else np.asarray(scale, dtype=float)))
    params = {j: np.zeros(10) for j in range(1, full.njoints)}
    for name, joint_id, p in bodies:
        params[joint_id] = params[joint_id] + scale[name] * p
    for j, p in params.items():
        est.inertias[j] = pin.Inertia.FromDynamicParameters(p)
    idx_q = {full.names[i]: full.joints[i].idx_q for i in range(1, full.njoints)}
    perm = np.array([idx_q[j] for j in model.joint_names])
    return est, perm, full.getFrameId(model.tool_frame)


class DelayCompensator:
    """Predicts the measurement d periods ahead with the controller's estimated model.

    ctrl: the controller whose model (^M, ^C, ^G, kinematics), surface and sample time T
    are used. substeps: constant-acceleration sub-steps per period (>= 1). fast: the
    arithmetic of each sub-step compiled (vsa_controller.delay_kernel; False: numpy, the
    reference, ``integrate_reference``).
    """

    def __init__(self, ctrl: VSAController, substeps: int = 2, inertia: str = 'upper',
                 disturbance_gain: float = DISTURBANCE_GAIN, fast: bool = True):
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps: {substeps!r} must be a whole number >= 1')
        if inertia not in ('upper', 'estimate'):
            raise ValueError(f"inertia: {inertia!r} must be 'upper' or 'estimate'")
        if not 0.0 <= disturbance_gain <= 1.0:
            raise ValueError(f'disturbance_gain: {disturbance_gain!r} must be in [0, 1]')
        self.ctrl = ctrl
        self.substeps = int(substeps)
        self.inertia = inertia
        self.disturbance_gain = float(disturbance_gain)
        self.fast = bool(fast)
        s, rho = ctrl.model.s, ctrl.model.rho
        self._model, self._perm, self._tool = estimated_pinocchio_model(ctrl.model, s + rho if inertia == 'upper'
                                                                       else s)
        self._data = self._model.createData()
        # ^G of the estimate (the upper model's own gravity would double its error)
        self._g_model = estimated_pinocchio_model(ctrl.model)[0] if inertia == 'upper' else None
        self._g_data = self._g_model.createData() if self._g_model is not None else None
        self._identity = bool(np.all(self._perm == np.arange(ctrl.dims.n)))
        self._rows = np.array(['xyz'.index(a) for a in ctrl.model.workspace_axes])
        if isinstance(ctrl.surface, StaticPlanes):
            self._static_N = ctrl.surface.J_r[:ctrl.surface.m].T.copy()
        # the one-pass path (``fused``): its work buffers and surface closed forms
        n, m = ctrl.dims.n, ctrl.dims.m
        self._n, self._m = n, m
        self._f_rate = np.zeros(m)
        self._zero_n, self._zero_m = np.zeros(n), np.zeros(m)
        self._rows_c = np.ascontiguousarray(self._rows, dtype=np.int64)
        self._surface = None
        self._closed_forms()
        # the one-pass path's model calls compiled (chain_kernel) where it reads the arm
        models = [self._model] + ([self._g_model] if self._g_model is not None else [])   # (G of both: ^G - G_u)
        chain = CK.checked_pack(self._model, models, self._tool) if self._identity else None
        self._chain = (chain.ints(), chain.floats()) if chain is not None else None
        #: observe_and_predict calls answered by the one-pass compiled path
        self.fused_calls = 0

    def _well_formed(self, meas: Measurement) -> bool:
        """q, q' (n,) and f_n (m,) of the right shapes, all finite."""
        n, m = self.ctrl.dims.n, self.ctrl.dims.m
        return (np.shape(meas.q) == (n,) and np.shape(meas.qd) == (n,) and np.shape(meas.f_n) == (m,)
                and all_finite(meas.q, meas.qd, meas.f_n))

    def _normals(self, x: np.ndarray, t: float) -> np.ndarray:
        """N (d, m), the unit normals at (x, t); closed forms for the shipped surfaces (cheap)."""
        surf = self.ctrl.surface
        if isinstance(surf, RotatingPlane):
            phi = surf.phi_mean + surf.phi_amplitude * np.cos(surf.phi_omega * t)     # phi(t) (33)
            return np.array([[-np.sin(phi)], [np.cos(phi)]])      # row r_f of J_r (34)
        if isinstance(surf, StaticPlanes):
            return self._static_N
        return surf.evaluate(x, np.zeros(self.ctrl.model.d), t).N

    def _pin(self, v: np.ndarray) -> np.ndarray:
        if self._identity:
            return v
        out = np.empty_like(v)
        out[self._perm] = v
        return out

    def _force_map(self, q_pin: np.ndarray, N: np.ndarray) -> np.ndarray:
        """J(q)^T N (n, m) in Pinocchio's joint order: the joint torque of F = N f_n (9)."""
        J6 = pin.computeFrameJacobian(self._model, self._data, q_pin, self._tool,
                                      pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J6[self._rows].T @ N

    def force_rate(self, gains: Gains, meas: Measurement, f_n_prev: np.ndarray | None,
                   state: ControllerState | None = None) -> np.ndarray:
        """f_n' (m,) [N/s] used over the horizon: (f_n - f_n_prev) / T when f_n_prev is given,
        else ^K_e r_f' of (21) (^K_e = K_e_hat, or ^K_f(beta_hat)^-1 with K_e_hat_mode
        'from_K_f' and a state given) where in contact (f_n < 0), 0 elsewhere."""
        f_n = np.asarray(meas.f_n, dtype=float)
        if f_n_prev is not None:
            return (f_n - np.asarray(f_n_prev, dtype=float)) / self.ctrl.T
        K_e_hat = gains.K_e_hat
        if gains.K_e_hat_mode == 'from_K_f' and state is not None:
            K_f = self.ctrl.parameterization.K_f(state.beta_hat)
            if np.linalg.eigvalsh(0.5 * (K_f + K_f.T)).min() > 0:
                K_e_hat = np.linalg.inv(K_f)
        x, J = self.ctrl.model.kinematics(meas.q, meas.qd)[:2]
        geo = self.ctrl.surface.evaluate(x, J @ meas.qd, float(meas.t))
        rate = K_e_hat @ (geo.J_r @ (J @ meas.qd) + geo.v_t)[:self.ctrl.dims.m]
        return np.where(f_n < 0, rate, 0.0)                # no stiffness to go by out of contact

    def predict(self, gains: Gains, meas: Measurement, sent: Sequence[np.ndarray], d: int,
                f_n_prev: np.ndarray | None = None, state: ControllerState | None = None,
                w_hat: np.ndarray | None = None) -> Measurement:
        """The measurement predicted at t + d T (module docstring).

        meas: the measurement at t; sent: the d commands (n,) [N m] acting over [t, t + d T),
        oldest first, each held for one period; f_n_prev: f_n (m,) [N] of the previous
        sample (the measured force trend), or None for ^K_e r_f'; state: the controller
        state (only for K_e_hat_mode 'from_K_f' without f_n_prev); w_hat (n,) [N m]: the
        lumped unmodelled joint torque from ``observe`` (None: only the gravity correction
        of the 'upper' inertia). d = 0 returns meas. A malformed or non-finite measurement is
        passed on unpredicted at t + d T (the step then faults on it as usual).
        """
        d = self._check_sent(sent, d)
        if d == 0:
            return meas
        if not self._well_formed(meas):              # passed on: the step faults on it as usual
            return Measurement(t=float(meas.t) + d * self.ctrl.T, q=meas.q, qd=meas.qd, f_n=meas.f_n)
        return self._predict(gains, meas, sent, d, f_n_prev, state, w_hat, *self._at(meas))

    def _check_sent(self, sent: Sequence[np.ndarray], d: int) -> int:
        d = check_loop_delay(d)
        if len(sent) != d:
            raise ValueError(f'sent: {len(sent)} commands given, loop delay d = {d} needs the last {d}')
        n = self.ctrl.dims.n
        for tau in sent:
            if np.shape(tau) != (n,):
                raise ValueError(f'sent: commands must be {n} values each, got shape {np.shape(tau)}')
        return d

    def _at(self, meas: Measurement) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q, q' (Pinocchio order, fresh arrays), the tool Jacobian J6 (6, n) and the tool
        position x (d,) at a well-formed measurement: the kinematics observe and predict share."""
        q = self._pin(np.array(meas.q, dtype=float))
        qd = self._pin(np.array(meas.qd, dtype=float))
        J6 = pin.computeFrameJacobian(self._model, self._data, q, self._tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return q, qd, J6, self._data.oMf[self._tool].translation[self._rows]

    def _predict(self, gains: Gains, meas: Measurement, sent: Sequence[np.ndarray], d: int,
                 f_n_prev: np.ndarray | None, state: ControllerState | None, w_hat: np.ndarray | None,
                 q: np.ndarray, qd: np.ndarray, J6: np.ndarray, x: np.ndarray) -> Measurement:
        """predict on a well-formed measurement whose kinematics (``_at``) are given."""
        n, T = self.ctrl.dims.n, self.ctrl.T
        if f_n_prev is not None and not (np.shape(f_n_prev) == np.shape(meas.f_n) and all_finite(f_n_prev)):
            f_n_prev = None                                  # a bad previous sample: no trend from it
        if w_hat is not None and not (np.shape(w_hat) == (n,) and all_finite(w_hat)):
            w_hat = None
        f_n = np.asarray(meas.f_n, dtype=float)
        f_rate = self.force_rate(gains, meas, f_n_prev, state)
        # the normals at mid-horizon: N turns with phi(t) (33), by under 0.01 rad over 5 ms
        N = self._normals(x, float(meas.t) + 0.5 * d * T)
        B = J6[self._rows].T @ N
        w = self._pin(np.asarray(w_hat, dtype=float)) if w_hat is not None else self._gravity_correction(q)
        integrate = self._integrate_fast if self.fast else self.integrate_reference
        q, qd = integrate(q, qd, B, N, [self._pin(np.asarray(tau, dtype=float).reshape(n)) - w for tau in sent],
                          f_n, f_rate)
        if not self._identity:
            q, qd = q[self._perm], qd[self._perm]
        return Measurement(t=float(meas.t) + d * T, q=q, qd=qd, f_n=np.minimum(f_n + d * T * f_rate, 0.0))

    def integrate_reference(self, q: np.ndarray, qd: np.ndarray, B: np.ndarray, N: np.ndarray,
                            tau_p: Sequence[np.ndarray], f_n: np.ndarray, f_rate: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
        """q, q' (n,) (Pinocchio order) after the d periods of ``predict``: each period's
        torque tau_p (n,) [N m] (the command less w) held, ``substeps`` constant-acceleration
        sub-steps each, the force f = min(f_n + tau f_n', 0) at mid-sub-step through
        B = J^T N (B (n, m) given at q, recomputed at each later sub-step; N (d, m))."""
        h = self.ctrl.T / self.substeps
        tau_i = 0.0
        for tau in tau_p:
            for i in range(self.substeps):
                if i or tau_i:
                    B = self._force_map(q, N)
                f = np.minimum(f_n + (tau_i + 0.5 * h) * f_rate, 0.0)   # mid-sub-step; contact only pushes (8)
                u = tau - B @ f                                 # (1): M q'' + C q' + G = tau - J^T F - w
                qdd = pin.aba(self._model, self._data, q, qd, u)
                q = q + h * qd + (0.5 * h * h) * qdd
                qd = qd + h * qdd
                tau_i += h
        return q, qd

    def _integrate_fast(self, q: np.ndarray, qd: np.ndarray, B: np.ndarray, N: np.ndarray,
                        tau_p: Sequence[np.ndarray], f_n: np.ndarray, f_rate: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """integrate_reference with each sub-step's arithmetic compiled (delay_kernel)."""
        h = self.ctrl.T / self.substeps
        q, qd = np.array(q, dtype=float), np.array(qd, dtype=float)      # (advanced in place)
        f_n, f_rate = np.asarray(f_n, dtype=float), np.asarray(f_rate, dtype=float)
        u = np.empty_like(q)
        tau_i = 0.0
        for tau in tau_p:
            for i in range(self.substeps):
                if i or tau_i:
                    B = self._force_map(q, N)
                force_input(tau, B, f_n, f_rate, tau_i + 0.5 * h, u)
                advance(q, qd, pin.aba(self._model, self._data, q, qd, u), h)
                tau_i += h
        return q, qd

    def _gravity_correction(self, q_pin: np.ndarray) -> np.ndarray:
        """w = ^G - G_u (Pinocchio order): with tau - w on the right, the 'upper' model's
        M_u q'' + C_u q' + G_u = tau - J^T F - w is M_u q'' + C_u q' + ^G = tau - J^T F."""
        if self._g_model is None:
            return np.zeros(self.ctrl.dims.n)
        zero = np.zeros(self.ctrl.dims.n)
        return (pin.rnea(self._g_model, self._g_data, q_pin, zero, zero)
                - pin.rnea(self._model, self._data, q_pin, zero, zero))

    def observe(self, meas: Measurement, qd_prev: np.ndarray | None, tau_prev: np.ndarray | None,
                f_n_prev: np.ndarray | None, w_hat: np.ndarray | None) -> np.ndarray | None:
        """The next lumped unmodelled torque estimate w_hat (n,) [N m] (or None: not yet known).

        What (1) with the prediction's model misses over the last period [t - T, t]:
        w = tau_prev - J^T N f_bar - (M q''_bar + C q' + G),  q''_bar = (q'(t) - q'(t - T)) / T,
        f_bar the mean f_n of the period; filtered w_hat+ = w_hat + g (w - w_hat) with
        g = disturbance_gain (g = 0: always None). qd_prev: q' (n,) [rad/s] of the previous
        sample; tau_prev (n,) [N m]: the command that acted over [t - T, t) (the caller's
        belief; a wrong one under jitter is filtered like any other disturbance);
        f_n_prev: the previous f_n (m,) [N]. Non-finite results keep the old estimate.
        """
        if not self._observable(qd_prev, tau_prev) or not self._well_formed(meas):
            return w_hat
        return self._observe(meas, qd_prev, tau_prev, f_n_prev, w_hat, *self._at(meas))

    def _observable(self, qd_prev: np.ndarray | None, tau_prev: np.ndarray | None) -> bool:
        n = self.ctrl.dims.n
        return (self.disturbance_gain != 0.0 and qd_prev is not None and tau_prev is not None
                and np.shape(qd_prev) == (n,) and np.shape(tau_prev) == (n,))

    def _observe(self, meas: Measurement, qd_prev: np.ndarray, tau_prev: np.ndarray, f_n_prev: np.ndarray | None,
                 w_hat: np.ndarray | None, q: np.ndarray, qd: np.ndarray, J6: np.ndarray,
                 x: np.ndarray) -> np.ndarray | None:
        """observe on a well-formed measurement whose kinematics (``_at``) are given (q, qd
        are not changed)."""
        f_n = np.asarray(meas.f_n, dtype=float)
        f_bar = f_n if f_n_prev is None else 0.5 * (f_n + np.asarray(f_n_prev, dtype=float))
        N = self._normals(x, float(meas.t) - 0.5 * self.ctrl.T)
        B = J6[self._rows].T @ N
        qdd_bar = (qd - self._pin(np.asarray(qd_prev, dtype=float))) / self.ctrl.T
        w = self._pin(np.asarray(tau_prev, dtype=float)) - B @ f_bar - pin.rnea(self._model, self._data, q, qd,
                                                                                 qdd_bar)
        if not self._identity:
            w = w[self._perm]
        if not all_finite(w):
            return w_hat
        return w if w_hat is None else w_hat + self.disturbance_gain * (w - w_hat)

    def observe_and_predict(self, gains: Gains, meas: Measurement, qd_prev: np.ndarray | None,
                            tau_prev: np.ndarray | None, sent: Sequence[np.ndarray], f_n_prev: np.ndarray | None,
                            w_hat: np.ndarray | None, state: ControllerState | None = None,
                            tool: ToolPass | None = None
                            ) -> tuple[Measurement, np.ndarray | None, np.ndarray | None]:
        """``observe`` and then ``predict`` with its estimate, on one kinematics pass at the
        measurement (what a control step does; the same numbers as the two calls):

            w_hat+ = observe(meas, qd_prev, tau_prev, f_n_prev, w_hat)
            pred = predict(gains, meas, sent, len(sent), f_n_prev, state, w_hat+)

        Returns (pred, w_hat+, x): x (d,) [m] the tool position at the measurement (for the
        errors there, ``errors_at``), None when the measurement is malformed (then pred is
        passed on as ``predict`` does and w_hat unchanged). tool: ``tool_pass(meas.q)`` when
        the caller made it already (it is used only when tool.q is meas.q itself).

        With ``fast`` (and joints in Pinocchio's order), inputs the compiled kernels take
        (float64 vectors of the right sizes, a finite measurement, previous force and
        estimate) are answered by ``fused``; anything else by the calls above.
        """
        d = self._check_sent(sent, len(sent))
        if self.fast and self._identity:
            out = self.fused(gains, meas, qd_prev, tau_prev, sent, f_n_prev, w_hat, state, tool)
            if out is not None:
                return out
        if not self._well_formed(meas):
            return (meas if d == 0 else Measurement(t=float(meas.t) + d * self.ctrl.T, q=meas.q, qd=meas.qd,
                                                    f_n=meas.f_n)), w_hat, None
        q, qd, J6, x = self._at(meas)
        if self._observable(qd_prev, tau_prev):
            w_hat = self._observe(meas, qd_prev, tau_prev, f_n_prev, w_hat, q, qd, J6, x)
        if d == 0:
            return meas, w_hat, x
        return self._predict(gains, meas, sent, d, f_n_prev, state, w_hat, q, qd, J6, x), w_hat, x

    def _closed_forms(self) -> None:
        """``errors``' view of the controller's surface (again whenever it is replaced): the
        kernel's kind with its parameters (the rotating plane (33), static planes; any other
        surface goes to errors_at)."""
        surf = self._surface = self.ctrl.surface
        self._e_kind, self._par, self._A_p, self._origin = 0, np.zeros(5), np.zeros((1, 1)), np.zeros(1)
        self._n_kind, self._N_static = CK.NORMALS_GIVEN, None
        if type(surf) is RotatingPlane:
            self._par = np.array([surf.phi_mean, surf.phi_amplitude, surf.phi_omega, *surf.center], dtype=float)
            self._e_kind, self._n_kind = DK.ERRORS_ROTATING_PLANE, CK.NORMALS_ROTATING_PLANE
        elif type(surf) is StaticPlanes:
            self._e_kind = DK.ERRORS_STATIC_PLANES
            self._A_p = np.ascontiguousarray(surf.J_r[surf.m:], dtype=float)
            self._origin = np.ascontiguousarray(surf.origin, dtype=float)
            self._N_static = np.ascontiguousarray(surf.J_r[:surf.m].T, dtype=float)
        # observe_predict's normals given (static planes: the same at both times)
        self._N_given = (np.ascontiguousarray([self._N_static, self._N_static]) if self._N_static is not None
                         else np.zeros((2, self._rows.size, self._m)))
        r = self.ctrl.r_pd
        self._traj = np.ascontiguousarray([r.offset, r.amplitude, r.omega, r.phase], dtype=float)

    def tool_pass(self, q: np.ndarray) -> ToolPass | None:
        """The kinematics pass at the measured q (n,) [rad] that ``observe_and_predict`` makes
        first, made ahead (for the normal force from the tool's placement, ``normal_force``,
        and the errors there, ``errors``), or None when q is not a float64 (n,) vector or the
        joints are not in Pinocchio's order. (q is not checked for finiteness: ``fused``
        does; the node's input gate has.)"""
        if _f64(q, self._n) is None or not self._identity:
            return None
        if self._chain is not None:
            J6, H = np.empty((6, self._n)), np.empty((4, 4))
            CK.tool_placement(*self._chain, q, J6, H)
            return ToolPass(q, J6, H, self._rows_c)
        J6 = pin.computeFrameJacobian(self._model, self._data, q, self._tool, _LWA)
        return ToolPass(q, J6, self._data.oMf[self._tool].homogeneous, self._rows_c)

    def normal_force(self, tool: ToolPass, force_tool: np.ndarray, t: float) -> np.ndarray | None:
        """VSAController.force_from_wrench at the tool pass's q from its placement: f_n (m,) [N]
        of the force force_tool (3,) [N] on the environment in the tool frame at t [s], by the
        fast path's own kernel (fast_kernel.normal_force, which reads only the rotation rows
        of H), so the same f_n bit for bit without a kinematics pass of its own. None where
        the controller would not answer with that kernel (fast path off, a surface it does
        not know, a force not a float64 3-vector): then call force_from_wrench."""
        fast = self.ctrl.fast_path()
        return None if fast is None or _f64(force_tool, 3) is None else fast.force_from_rotation(tool.H, force_tool, t)

    def errors(self, tool: ToolPass, t: float, f_n: np.ndarray, f_nd: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """``errors_at`` at the tool pass's position: e_p (n-m,) [m], e_f = f_n - f_nd (m,) [N]
        with f_nd (m,) [N] = f_nd(t) given; compiled for the rotating plane and static planes
        (errors_at's operations: the tests hold them equal bit for bit), errors_at itself
        otherwise."""
        if self.ctrl.surface is not self._surface:
            self._closed_forms()
        fn, fd = _f64(f_n, self._m), _f64(f_nd, self._m)
        if not self._e_kind or fn is None or fd is None:
            return errors_at(self.ctrl, tool.x, t, f_n)
        out = np.empty(self._n)
        DK.errors(self._e_kind, self._par, self._A_p, self._origin, tool.H, self._rows_c, self._traj, float(t),
                  fn, fd, out)
        p = self._n - self._m
        return out[:p], out[p:]

    def fused(self, gains: Gains, meas: Measurement, qd_prev: np.ndarray | None, tau_prev: np.ndarray | None,
              sent: Sequence[np.ndarray], f_n_prev: np.ndarray | None, w_hat: np.ndarray | None,
              state: ControllerState | None = None, tool: ToolPass | None = None
              ) -> tuple[Measurement, np.ndarray | None, np.ndarray] | None:
        """``observe_and_predict`` (joints in Pinocchio's order, sent already checked) in one
        compiled call (chain_kernel.observe_predict: the model calls, the estimate and the
        whole horizon), or None where it must answer itself: an arm the compiled pass does not
        read, a surface without closed-form normals, any vector not a float64 of its size, a
        non-finite measurement, f_n_prev or w_hat. The same operations as ``_observe`` and
        ``_predict``: the tests hold the numbers to 1e-12 of the numpy reference's
        (``integrate_reference``) and of the split fast calls'. ``tool``'s pass is made again
        inside (the same numbers: one kinematics function)."""
        n, m = self._n, self._m
        q, qd, f_n = meas.q, meas.qd, meas.f_n
        if self._chain is None or _f64(q, n) is None or _f64(qd, n) is None or _f64(f_n, m) is None:
            return None
        has_prev, has_w = f_n_prev is not None, w_hat is not None
        fp = f_n_prev if has_prev else self._zero_m
        w_in = w_hat if has_w else self._zero_n
        observe = (self.disturbance_gain != 0.0 and qd_prev is not None and tau_prev is not None
                   and _f64(qd_prev, n) is not None and _f64(tau_prev, n) is not None)
        if (has_prev and _f64(fp, m) is None) or (has_w and _f64(w_in, n) is None) or (
                not observe and self._observable(qd_prev, tau_prev)):
            return None
        d, T, t = len(sent), self.ctrl.T, float(meas.t)
        f_rate = self._f_rate
        if d and not has_prev:           # the stiffness route (no force trend yet): rare, in Python
            f_rate = np.ascontiguousarray(self.force_rate(gains, meas, None, state), dtype=float)
        commands = np.empty((d, n))
        for i, command in enumerate(sent):
            commands[i] = command
        if self.ctrl.surface is not self._surface:
            self._closed_forms()
        kind, N_given = self._n_kind, self._N_given
        if kind == CK.NORMALS_GIVEN and self._N_static is None:   # a surface without closed forms: its own
            x_meas = self.tool_pass(q).x
            N_given = np.ascontiguousarray([self._normals(x_meas, t - 0.5 * T),
                                            self._normals(x_meas, t + 0.5 * d * T)], dtype=float)
        q1, qd1, f_pred, w_out, x = np.empty(n), np.empty(n), np.empty(m), np.empty(n), np.empty(self._rows_c.size)
        status = CK.observe_predict(*self._chain, q, qd, f_n, fp, has_prev, f_rate, w_in, has_w,
                                    qd_prev if observe else qd, tau_prev if observe else qd, observe,
                                    self.disturbance_gain, t, T, commands, self.substeps, kind, self._par, N_given,
                                    self._rows_c, q1, qd1, f_pred, w_out, x)
        if not status:
            return None
        self.fused_calls += 1
        w = w_out if status & 2 else w_hat
        if not status & 4:
            return meas, w, x
        return Measurement(t=t + d * T, q=q1, qd=qd1, f_n=f_pred), w, x

    def warm_up(self, gains: Gains) -> None:
        """Compile the one-pass path's kernels now (or load them from numba's cache: a cold
        compile takes several seconds), on a throw-away state of the arm at rest in contact."""
        n, m = self._n, self._m
        meas = Measurement(0.0, np.full(n, 0.5), np.zeros(n), np.full(m, -5.0))
        saved = self.fused_calls
        for d in (0, 1):
            self.observe_and_predict(gains, meas, meas.qd, np.zeros(n), [np.zeros(n)] * d, meas.f_n, np.zeros(n),
                                     None, self.tool_pass(meas.q))
        self.fused_calls = saved

    def step(self, gains: Gains, state: ControllerState, meas: Measurement, sent: Sequence[np.ndarray],
             f_n_prev: np.ndarray | None = None, w_hat: np.ndarray | None = None,
             freeze_adaptation: bool = False) -> StepResult:
        """The controller's step for the measurement predicted len(sent) periods ahead."""
        pred = self.predict(gains, meas, sent, len(sent), f_n_prev, state, w_hat)
        return self.ctrl.step(gains, state, pred, freeze_adaptation)


def measured_errors(ctrl: VSAController, meas: Measurement) -> tuple[np.ndarray, np.ndarray]:
    """e_p (n-m,) [m] and e_f (m,) [N] at the measurement itself (a compensated step's
    diagnostics hold them at the predicted t + d T)."""
    m = ctrl.dims.m
    x = ctrl.model.tool_pose(meas.q)[0]
    r = ctrl.surface.evaluate(x, np.zeros(ctrl.model.d), float(meas.t)).r
    t = float(meas.t)
    return r[m:] - ctrl.r_pd(t)[0], np.asarray(meas.f_n, dtype=float) - ctrl.f_nd(t)[0]


def trajectory_value(trajectory: CosineTrajectory, t: float) -> np.ndarray:
    """y(t) (p,) of a CosineTrajectory alone (its first output, without the derivatives)."""
    return trajectory.offset + trajectory.amplitude * np.cos(trajectory.omega * t + trajectory.phase)


def errors_at(ctrl: VSAController, x: np.ndarray, t: float, f_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """measured_errors from the tool position x (d,) [m] at the measurement (e.g. the one
    ``DelayCompensator.observe_and_predict`` returns) and its f_n (m,) [N] at t [s]:
    e_p = r_p(x, t) - r_pd(t) (34) (n-m,) [m], e_f = f_n - f_nd(t) (m,) [N]; closed forms of
    r_p for the shipped surfaces, the surface's own evaluate otherwise."""
    m, surf = ctrl.dims.m, ctrl.surface
    t = float(t)
    if type(surf) is RotatingPlane:
        phi = surf.phi_mean + surf.phi_amplitude * np.cos(surf.phi_omega * t)
        p = np.asarray(x, dtype=float) - surf.center
        r_p = np.array([np.cos(phi) * p[0] + np.sin(phi) * p[1]])      # second row of J_r (34)
    elif type(surf) is StaticPlanes:
        r_p = surf.J_r[m:] @ (np.asarray(x, dtype=float) - surf.origin)
    else:
        r_p = surf.evaluate(x, np.zeros(ctrl.model.d), t).r[m:]
    return r_p - trajectory_value(ctrl.r_pd, t), np.asarray(f_n, dtype=float) - trajectory_value(ctrl.f_nd, t)
