"""The fast path of VSAController: fused Pinocchio calls and one compiled kernel per step.

Yao, Chan and Wang, Automatica 30(9), 1994. Per control step the reference path
(VSAController.step_reference) evaluates each body's M_b, C_b, G_b and the kinematics
with Pinocchio and then runs ~300 small numpy operations. Here

- the model is evaluated only where the result differs: one model per body with
  rho_b != 0 (its |M_b|, |C_b|, |G_b| enter the bounds (10)), plus at most one model
  holding sum s_b (inertia of b) over the bodies with rho_b = 0 (the rest of the
  estimate, one evaluation because M, C, G are linear in the inertias), and the tool
  kinematics x, J, J'; all of it in one compiled pass over the joints
  (vsa_controller.chain_kernel, equal to Pinocchio's algorithms to 1e-12), or, for an
  arm that kernel does not read, by Pinocchio (a Jacobian time-variation pass for the
  kinematics);
- everything after that (sums and bounds (10), the surface (4)-(5), task space (6)-(7),
  the law (11)-(25), adaptation (15)-(17), saturation) is fast_kernel.vsa_step, compiled
  by numba and cached on disk;
- buffers are allocated once; the gains are packed once per Gains value (a Gains is
  frozen: new gains are a new value, as make_gains gives; its arrays are not to be
  changed in place). The controller's fields are copied when the fast path is built;
  assigning a field of the controller rebuilds it (VSAController.__setattr__).

The reference path stays the definition: any input the kernel does not answer (a fault:
non-finite measurement, singular J_q, non-finite torque; or arrays of the wrong shape)
is answered by VSAController.step_reference, so faults, holds and their diagnostics are
the reference's own. ``fallbacks`` counts those answers.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import chain_kernel as CK
from . import fast_kernel as K
from .gains import Gains
from .surfaces import RotatingPlane, StaticPlanes

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def pack_gains(gains: Gains) -> np.ndarray:
    """The gains as one vector in fast_kernel.unpack_gains' order."""
    parts = [gains.K_s, gains.epsilon, gains.D_f, gains.D_p, gains.Gamma, gains.Delta, gains.beta_hat_0,
             gains.beta_min, gains.beta_max, gains.K_e_hat, gains.delta_Ke, gains.mu_max,
             gains.joint_viscous_bound, gains.joint_coulomb_bound, gains.disturbance_bound,
             [gains.sigma, gains.contact_threshold, gains.switching == 'sat', gains.adaptation == 'adaptive',
              gains.projection, gains.K_e_hat_mode == 'from_K_f']]
    return np.ascontiguousarray(np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts]))


def pack_surface(surface) -> tuple[int, np.ndarray]:
    """(fast_kernel.SURFACE_* kind, parameters) for the kernel; SURFACE_GIVEN for any
    surface the kernel does not know (its evaluate is then called per step)."""
    if type(surface) is RotatingPlane:
        return K.SURFACE_ROTATING_PLANE, np.array([surface.phi_mean, surface.phi_amplitude, surface.phi_omega,
                                                   *surface.center], dtype=float)
    if type(surface) is StaticPlanes:
        return K.SURFACE_STATIC_PLANES, np.ascontiguousarray(np.r_[surface.J_r.ravel(), surface.origin], dtype=float)
    return K.SURFACE_GIVEN, np.zeros(0)


def pack_geometry(geo) -> np.ndarray:
    """A SurfaceGeometry as fast_kernel.given_geometry reads it."""
    return np.ascontiguousarray(np.concatenate([np.ravel(a) for a in (geo.r, geo.J_r, geo.v_t, geo.J_r_dot,
                                                                       geo.v_t_dot, geo.N)]), dtype=float)


def _vector(v, size: int) -> np.ndarray | None:
    """v as a C-contiguous float64 (size,) array (no copy when it already is one), or None."""
    try:
        a = np.ascontiguousarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return a if a.shape == (size,) else None


class FastStep:
    """Work data of the fast path for one VSAController (read-only model, own buffers).

    ``step``, ``force_from_wrench`` and ``hold_torque`` take what the controller's methods
    of the same names take; they return arrays (the controller wraps them) equal to the
    reference versions, or None where the reference must answer.
    """

    def __init__(self, ctrl) -> None:
        self.ctrl = ctrl
        rm = ctrl.model
        n, m, k = ctrl.dims.n, ctrl.dims.m, ctrl.dims.k
        self.n, self.m, self.k = n, m, k
        self.perm = np.ascontiguousarray(rm.pinocchio_index, dtype=np.int64)
        self._to_pin = None if np.all(self.perm == np.arange(n)) else np.argsort(self.perm)
        self.rows = np.ascontiguousarray(rm.workspace_rows, dtype=np.int64)
        self.tool = rm.tool_frame_id
        self.effort_limits = np.ascontiguousarray(ctrl.effort_limits, dtype=float)

        # The evaluated dynamics models: one per uncertain body, one for the certain rest.
        B = len(rm.body_names)
        models, s_coef, rho_coef = [], [], []
        for b in range(B):
            if rm.rho[b] != 0.0:
                models.append(rm.weighted_model(np.eye(B)[b]))
                s_coef.append(rm.s[b])
                rho_coef.append(rm.rho[b])
        rest = np.where(rm.rho == 0.0, rm.s, 0.0)
        if np.any(rest != 0.0):
            models.append(rm.weighted_model(rest))
            s_coef.append(1.0)
            rho_coef.append(0.0)
        self._dyn = [(mdl, mdl.createData()) for mdl in models]
        self.s_coef, self.rho_coef = np.array(s_coef, dtype=float), np.array(rho_coef, dtype=float)
        self._M_raw = np.zeros((len(models), n, n))
        self._C_raw = np.zeros((len(models), n, n))
        self._G_raw = np.zeros((len(models), n))
        self._R_last = np.eye(3)                 # the tool's rotation at the last pinocchio_terms
        # ^G alone (hold_torque) from one model of the whole estimate
        self._est = rm.weighted_model(rm.s)
        self._est_data = self._est.createData()
        self._kin = rm.weighted_model(np.zeros(B))
        self._kin_data = self._kin.createData()
        # the compiled pass over the joints, where it reads the arm (checked against
        # Pinocchio once here: an arm it would get wrong keeps Pinocchio)
        chain = CK.checked_pack(self._kin, models, self.tool)
        self._chain: tuple | None = None
        if chain is not None:
            out, views = chain.out_views()
            self._chain = (chain.ints(), chain.floats(), out)
            self._M_raw, self._C_raw, self._G_raw = views['M'], views['C'], views['G']
            self._x3, self._R_last, self._J6, self._dJ6 = views['x3'], views['Rf'], views['J6'], views['dJ6']
            self._H = np.zeros((4, 4))           # force_from_wrench's placement
            self._J6_scratch = np.zeros((6, n))  # (and the Jacobian that pass also writes, unread)

        self.surface_kind, self.surface_par = pack_surface(ctrl.surface)
        self.traj_p = np.ascontiguousarray([ctrl.r_pd.offset, ctrl.r_pd.amplitude, ctrl.r_pd.omega, ctrl.r_pd.phase])
        self.traj_f = np.ascontiguousarray([ctrl.f_nd.offset, ctrl.f_nd.amplitude, ctrl.f_nd.omega, ctrl.f_nd.phase])
        P = ctrl.parameterization
        self.basis = np.ascontiguousarray(P.basis, dtype=float)
        self.K_f0 = np.ascontiguousarray(P.K_f0, dtype=float)
        self._no_geo = np.zeros(0)
        self._placement = None                   # the tool's placement of the last pinocchio_terms
        self._gains: Gains | None = None
        self._g = np.zeros(0)
        # out: tau, next beta_hat, then the Diagnostics arrays in their field order, then 3 scalars
        sizes = [('tau', n), ('beta_hat', k), ('e_p', n - m), ('e_f', m), ('s', n), ('z', n), ('z_1_dot', n),
                 ('delta_r', n), ('r', n), ('r_dot', n), ('T_r', n), ('tau_raw', n), ('K_f_hat', m * m)]
        self.layout: dict[str, slice] = {}
        o = 0
        for name, size in sizes:
            self.layout[name] = slice(o, o + size)
            o += size
        self.n_out = o + K.N_OUTPUT_SCALARS
        p = n - m
        #: length of pack_gains' vector
        self.n_gains = n * n + 5 * n + 3 * m * m + m + p * p + k * k + 3 * k + 6
        self.fallbacks = 0

    # -- helpers ------------------------------------------------------------------------
    def _pin(self, v: np.ndarray) -> np.ndarray:
        return v if self._to_pin is None else v[self._to_pin]

    def _packed(self, gains: Gains) -> np.ndarray:
        if gains is not self._gains:
            self._g, self._gains = pack_gains(gains), gains
        return self._g

    # -- the step -----------------------------------------------------------------------
    def pinocchio_terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The model part of the step at (q, q') (n,) each (float64), our order: each
        evaluated model's M, C, G into the work buffers; returns the tool position (3,), its
        Jacobian and Jacobian time variation (6, n), LOCAL_WORLD_ALIGNED, Pinocchio's column
        order. By the compiled pass (chain_kernel) where it reads the arm, else Pinocchio's
        calls; the returned arrays are work buffers, valid until the next call."""
        qp, vp = self._pin(q), self._pin(qd)
        if self._chain is not None:
            ints, floats, out = self._chain
            CK.step_terms(ints, floats, qp, vp, out)
            return self._x3, self._J6, self._dJ6
        M_raw, C_raw, G_raw = self._M_raw, self._C_raw, self._G_raw
        for b, (mdl, dat) in enumerate(self._dyn):
            M_raw[b] = pin.crba(mdl, dat, qp)
            C_raw[b] = pin.computeCoriolisMatrix(mdl, dat, qp, vp)
            G_raw[b] = pin.computeGeneralizedGravity(mdl, dat, qp)
        kin, kd = self._kin, self._kin_data
        pin.computeJointJacobiansTimeVariation(kin, kd, qp, vp)    # also the Jacobians and placements
        # (C order, as the kernel was compiled for: a copy only if Pinocchio ever changes it)
        self._placement = placement = pin.updateFramePlacement(kin, kd, self.tool)
        self._R_last[...] = placement.rotation
        x3 = np.ascontiguousarray(placement.translation)
        J6 = np.ascontiguousarray(pin.getFrameJacobian(kin, kd, self.tool, _LWA))
        dJ6 = np.ascontiguousarray(pin.getFrameJacobianTimeVariation(kin, kd, self.tool, _LWA))
        return x3, J6, dJ6

    def step(self, gains: Gains, state, meas, freeze_adaptation: bool = False) -> np.ndarray | None:
        """VSAController.step as one vector laid out by ``layout`` (tau, next beta_hat, the
        Diagnostics arrays, then saturated, contact_lost, sigma_min), or None where the
        reference path must answer (a fault or arrays of the wrong shape)."""
        n, m, k = self.n, self.m, self.k
        q, qd, f_n = _vector(meas.q, n), _vector(meas.qd, n), _vector(meas.f_n, m)
        beta_hat = _vector(state.beta_hat, k)
        if q is None or qd is None or f_n is None or beta_hat is None:
            self.fallbacks += 1
            return None
        out = np.empty(self.n_out)
        return out if self.step_into(gains, q, qd, f_n, float(meas.t), beta_hat, bool(freeze_adaptation), out) \
            else None

    def step_into(self, gains: Gains, q: np.ndarray, qd: np.ndarray, f_n: np.ndarray, t: float,
                  beta_hat: np.ndarray, freeze: bool, out: np.ndarray) -> bool:
        """``step`` for arrays already checked (C-contiguous float64 of sizes n, n, m, k) into
        ``out`` (n_out,): True when the kernel answered, False on a fault (``out`` is then
        incomplete and the reference path must answer). The ROS-free runner's loop writes
        each step into its row of one preallocated table this way."""
        x3, J6, dJ6 = self.pinocchio_terms(q, qd)
        geo = self._no_geo
        if self.surface_kind == K.SURFACE_GIVEN:
            x, J, _, _ = self.ctrl.model.kinematics(q, qd)
            geo = pack_geometry(self.ctrl.surface.evaluate(x, J @ qd, t))
        return self.kernel_into(x3, J6, dJ6, geo, gains, q, qd, f_n, t, beta_hat, freeze, out)

    def compiled_step(self, x3: np.ndarray, J6: np.ndarray, dJ6: np.ndarray, geo: np.ndarray, gains: Gains,
                      q: np.ndarray, qd: np.ndarray, f_n: np.ndarray, t: float, beta_hat: np.ndarray,
                      freeze: bool) -> np.ndarray | None:
        """The kernel on pinocchio_terms' results (geo: pack_geometry for SURFACE_GIVEN,
        else empty); the vector of ``step``, or None on a fault."""
        out = np.empty(self.n_out)
        return out if self.kernel_into(x3, J6, dJ6, geo, gains, q, qd, f_n, t, beta_hat, freeze, out) else None

    def kernel_into(self, x3: np.ndarray, J6: np.ndarray, dJ6: np.ndarray, geo: np.ndarray, gains: Gains,
                    q: np.ndarray, qd: np.ndarray, f_n: np.ndarray, t: float, beta_hat: np.ndarray,
                    freeze: bool, out: np.ndarray) -> bool:
        """compiled_step into ``out``: True when the kernel answered, False on a fault."""
        status = K.vsa_step(self._M_raw, self._C_raw, self._G_raw, self.s_coef, self.rho_coef, J6, dJ6, x3,
                            self.perm, self.rows, self.surface_kind, self.surface_par, geo, self.traj_p,
                            self.traj_f, self.basis, self.K_f0, self._packed(gains), self.ctrl.T,
                            self.effort_limits, q, qd, f_n, t, beta_hat, freeze, out)
        if status != K.STATUS_OK:
            self.fallbacks += 1
            return False
        return True

    # -- the node's other per-period calls ----------------------------------------------
    def force_from_wrench(self, q: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray | None:
        """VSAController.force_from_wrench: one placement pass and a compiled solve of (9)
        (None: a surface the kernel does not know, or arrays of the wrong shape)."""
        qv, F = _vector(q, self.n), _vector(force_tool, 3)
        if qv is None or F is None or self.surface_kind == K.SURFACE_GIVEN:
            self.fallbacks += 1
            return None
        if self._chain is not None:         # the placement as the delay compensation's tool pass makes it
            ints, floats, _ = self._chain
            CK.tool_placement(ints, floats, np.ascontiguousarray(self._pin(qv)), self._J6_scratch, self._H)
            return self._normal_force(self._H, F, t)
        kin, kd = self._kin, self._kin_data
        pin.forwardKinematics(kin, kd, self._pin(qv))
        return self._normal_force(np.ascontiguousarray(pin.updateFramePlacement(kin, kd, self.tool).rotation), F, t)

    def force_at_last_placement(self, force_tool: np.ndarray, t: float) -> np.ndarray | None:
        """force_from_wrench at the q of the last pinocchio_terms call, from the tool
        placement that call computed (the same joint placements as forwardKinematics, so the
        same f_n; the tests hold it equal): one kinematics pass per step for both. None as
        force_from_wrench."""
        return self.force_from_rotation(self._R_last, force_tool, t)

    def force_from_rotation(self, R: np.ndarray, force_tool: np.ndarray, t: float) -> np.ndarray | None:
        """force_from_wrench from the tool's rotation R (a C-ordered float64 array whose
        first three rows and columns are the rotation: (3, 3), or a (4, 4) placement) instead
        of a kinematics pass of its own. None as force_from_wrench."""
        F = _vector(force_tool, 3)
        if F is None or self.surface_kind == K.SURFACE_GIVEN:
            self.fallbacks += 1
            return None
        return self._normal_force(R, F, t)

    def _normal_force(self, R: np.ndarray, F: np.ndarray, t: float) -> np.ndarray:
        """(9) by the compiled solve: f_n (m,) for the rotation R and the checked force F."""
        out = np.empty(self.m)
        K.normal_force(R, F, self.rows, self.surface_kind, self.surface_par, self.m, float(t), out)
        return out

    def hold_torque(self, q: np.ndarray, qd: np.ndarray, damping: float) -> np.ndarray | None:
        """VSAController.hold_torque: ^G from one evaluation of the estimated model (None:
        arrays of the wrong shape)."""
        qv, qdv = _vector(q, self.n), _vector(qd, self.n)
        if qv is None or qdv is None:
            self.fallbacks += 1
            return None
        G_raw = np.ascontiguousarray(pin.computeGeneralizedGravity(self._est, self._est_data, self._pin(qv)))
        out = np.empty(self.n)
        K.hold_torque(G_raw, self.perm, qdv, float(damping), self.effort_limits, out)
        return out

    def warm_up(self) -> None:
        """Compile the kernels now (or load them from numba's on-disk cache), so that the
        first control step costs what every other does. The values are irrelevant: a zero
        Jacobian ends the step at the singularity test, after the whole kernel is built."""
        n, saved = self.n, self.fallbacks
        q = np.zeros(n)
        self.hold_torque(q, q, 0.0)
        if self.surface_kind != K.SURFACE_GIVEN:
            self.force_from_wrench(q, np.zeros(3), 0.0)
        K.vsa_step(self._M_raw, self._C_raw, self._G_raw, self.s_coef, self.rho_coef, np.zeros((6, n)),
                   np.zeros((6, n)), np.zeros(3), self.perm, self.rows, self.surface_kind, self.surface_par,
                   self._no_geo, self.traj_p, self.traj_f, self.basis, self.K_f0, np.zeros(self.n_gains),
                   self.ctrl.T, self.effort_limits, q, q, np.zeros(self.m), 0.0, np.zeros(self.k), False,
                   np.empty(self.n_out))
        self.fallbacks = saved
