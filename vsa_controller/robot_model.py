"""Joint-space robot model (1) from a URDF, with estimated inertial parameters.

Yao, Chan and Wang, "Variable structure adaptive motion and force control of robot
manipulators", Automatica 30(9), 1994. This module gives the terms of (1),

    M(q) q'' + C(q, q') q' + G(q) + J(q)^T F + f~(t) = tau,

as the controller *believes* them (the estimates ^M, ^C, ^G), the elementwise bounds on
their errors that (10) needs, and the end-effector kinematics x(q), J(q), J'(q, q').

Inertial model and its uncertainty (the derivation behind delta_M, delta_C, delta_G).
M, C and G are linear in the inertial parameters of the links. Pinocchio merges every
URDF link into the joint that moves it, so we split the URDF into *bodies* (one per link
that has an inertia) and build, for each body b, the model M_b, C_b, G_b of that body
alone. With the URDF's nominal values as the reference, the truth and the estimate are

    M = sum_b lambda_b M_b,        ^M = sum_b s_b M_b,        |lambda_b - s_b| <= rho_b,

where ``s_b`` is the configured estimate (``inertia_scale``) and ``rho_b`` the configured
uncertainty (``inertia_uncertainty``), both per body in units of the nominal inertia
(mass, first moment and rotational inertia of the body scale together). Then, elementwise,

    |M - ^M| <= sum_b rho_b |M_b| = delta_M,  and likewise delta_C (for the given q') and
    delta_G.

A tool or payload that the estimate leaves out entirely is the case s_b = 0, rho_b >= 1.
C is Pinocchio's Coriolis matrix, for which M' - 2C is skew-symmetric.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

_AXES = {'x': 0, 'y': 1, 'z': 2}


@dataclass(frozen=True)
class JointSpaceTerms:
    """The estimated joint-space model at one state, with its error bounds (10).

    n joints, d workspace coordinates (2 for a planar arm, 3 for a spatial one).
    M, delta_M: (n, n) [kg m^2]; C, delta_C: (n, n) [kg m^2/s]; G, delta_G: (n,) [N m];
    x: (d,) [m] tool position; J, J_dot: (d, n) [m], [m/s]; R_tool: (3, 3) rotation of the
    tool frame in the world.
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    delta_M: np.ndarray
    delta_C: np.ndarray
    delta_G: np.ndarray
    x: np.ndarray
    J: np.ndarray
    J_dot: np.ndarray
    R_tool: np.ndarray


class RobotModel:
    """A URDF arm as the controller models it (read-only after construction).

    urdf_path: the URDF file. joints: the n actuated joint names, in the order every
    array uses. tool_frame: the frame whose origin is the contact point x(q).
    gravity: (3,) [m/s^2] in the world frame. workspace_axes: which world axes x has,
    e.g. 'xy' for a planar arm, 'xyz' for a spatial one (d = len, must equal n: the arm
    is nonredundant). inertia_scale, inertia_uncertainty: per-body s_b and rho_b (see the
    module docstring), keyed by URDF link name; bodies not named get s_b = 1, rho_b = 0.
    """

    def __init__(self, urdf_path: str, joints: Sequence[str], tool_frame: str = 'tool',
                 gravity: Sequence[float] = (0.0, 0.0, -9.81), workspace_axes: str = 'xy',
                 inertia_scale: Mapping[str, float] | None = None,
                 inertia_uncertainty: Mapping[str, float] | None = None):
        full = pin.buildModelFromUrdf(str(urdf_path))
        self.joint_names = tuple(joints)
        self.n = len(self.joint_names)
        model_joints = [full.names[i] for i in range(1, full.njoints)]
        unknown = [j for j in self.joint_names if j not in model_joints]
        if unknown or len(set(self.joint_names)) != self.n:
            raise ValueError(f'joints: {list(joints)!r} must name each of the URDF joints '
                             f'{model_joints!r} once (unknown: {unknown!r})')
        if full.nq != self.n or full.nv != self.n:
            raise ValueError(f'joints: the URDF has {full.nv} degrees of freedom but {self.n} '
                             'joints were given; every movable joint must be listed')
        if any(full.joints[i].nq != 1 for i in range(1, full.njoints)):
            raise ValueError('robot_description: only 1-DoF (revolute/prismatic) joints are supported')
        # Pinocchio orders q by its own joint order; perm maps ours onto it.
        idx_q = {full.names[i]: full.joints[i].idx_q for i in range(1, full.njoints)}
        self._perm = np.array([idx_q[j] for j in self.joint_names])
        self._identity_order = bool(np.all(self._perm == np.arange(self.n)))
        self._ix = np.ix_(self._perm, self._perm)
        self._lower = np.tril_indices(self.n, -1)
        if not all(a in _AXES for a in workspace_axes) or len(workspace_axes) != self.n:
            raise ValueError(f'workspace_axes: {workspace_axes!r} must be {self.n} of x, y, z '
                             'for a nonredundant arm with this many joints')
        self.workspace_axes = workspace_axes
        self.d = len(workspace_axes)
        self._rows = np.array([_AXES[a] for a in workspace_axes])
        if not full.existFrame(tool_frame):
            raise ValueError(f'tool_frame: {tool_frame!r} is not a frame of the URDF')
        self.tool_frame = tool_frame
        self._tool_id = full.getFrameId(tool_frame)
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f'gravity: {gravity!r} must be 3 finite numbers')
        full.gravity = pin.Motion(np.r_[g, 0.0, 0.0, 0.0])

        self.effort_limits = full.effortLimit[self._perm].copy()
        self.velocity_limits = full.velocityLimit[self._perm].copy()

        bodies = _split_bodies(full)
        self._bodies = bodies
        self.body_names = tuple(name for name, _, _ in bodies)
        scale = dict(inertia_scale or {})
        rho = dict(inertia_uncertainty or {})
        for label, table in (('inertia_scale', scale), ('inertia_uncertainty', rho)):
            bad = [k for k in table if k not in self.body_names]
            if bad:
                raise ValueError(f'{label}: {bad!r} are not bodies of the URDF {list(self.body_names)!r}')
            for k, v in table.items():
                if not np.isfinite(v) or v < 0:
                    raise ValueError(f'{label}[{k}]: {v!r} must be finite and >= 0')
        self.s = np.array([float(scale.get(b, 1.0)) for b in self.body_names])
        self.rho = np.array([float(rho.get(b, 0.0)) for b in self.body_names])

        # One model per body (that body's inertia only), and one for kinematics.
        self._models = []
        for _, joint_id, params in bodies:
            mb = copy.deepcopy(full)
            for j in range(full.njoints):
                mb.inertias[j] = pin.Inertia.Zero()
            mb.inertias[joint_id] = pin.Inertia.FromDynamicParameters(params)
            self._models.append(mb)
        self._datas = [mb.createData() for mb in self._models]
        self._kin = full
        self._kin_data = full.createData()

    # -- what a fused evaluation (fast_step) needs ----------------------------------------
    @property
    def pinocchio_index(self) -> np.ndarray:
        """(n,) Pinocchio's index of each of our joints (q_pin[pinocchio_index] = q)."""
        return self._perm.copy()

    @property
    def workspace_rows(self) -> np.ndarray:
        """(d,) the world axes (0, 1, 2 = x, y, z) of the workspace coordinates."""
        return self._rows.copy()

    @property
    def tool_frame_id(self) -> int:
        """Pinocchio's id of the tool frame."""
        return self._tool_id

    def weighted_model(self, weights: Sequence[float]) -> pin.Model:
        """A new Pinocchio model of the arm whose inertia is sum_b w_b (inertia of body b).

        M, C and G are linear in the inertial parameters, so its terms are sum_b w_b
        (M_b, C_b, G_b) to rounding: weights = s gives the estimate in one evaluation,
        a unit vector one body's terms. weights: (len(body_names),) >= 0.
        """
        w = np.asarray(weights, dtype=float)
        if w.shape != (len(self._bodies),) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f'weights: {weights!r} must be {len(self._bodies)} finite values >= 0')
        params = np.zeros((self._kin.njoints, 10))
        for w_b, (_, joint_id, p) in zip(w, self._bodies):
            params[joint_id] += w_b * p
        mw = copy.deepcopy(self._kin)
        for j in range(mw.njoints):
            # FromDynamicParameters divides by the mass: a massless joint gets Zero()
            mw.inertias[j] = (pin.Inertia.FromDynamicParameters(params[j]) if params[j, 0] > 0.0
                              else pin.Inertia.Zero())
        return mw

    # -- conversions between our joint order and Pinocchio's --------------------------
    def _to_pin(self, v: np.ndarray) -> np.ndarray:
        if self._identity_order:
            return np.asarray(v, dtype=float)
        out = np.empty(self.n)
        out[self._perm] = v
        return out

    def _mat_from_pin(self, A: np.ndarray) -> np.ndarray:
        return A.copy() if self._identity_order else A[self._ix]

    def body_terms(self, q: np.ndarray, qd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(M_b, C_b, G_b) of each body alone at (q, q'), in our joint order."""
        qp, vp = self._to_pin(q), self._to_pin(qd)
        out = []
        for mb, db in zip(self._models, self._datas):
            Mb = pin.crba(mb, db, qp).copy()
            Mb[self._lower] = Mb.T[self._lower]       # crba fills the upper triangle: mirror it
            Mb = Mb if self._identity_order else Mb[self._ix]
            Cb = self._mat_from_pin(pin.computeCoriolisMatrix(mb, db, qp, vp))
            Gb = pin.computeGeneralizedGravity(mb, db, qp)[self._perm]
            out.append((Mb, Cb, Gb))
        return out

    def dynamics(self, q: np.ndarray, qd: np.ndarray, scale: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, C, G of (1) for per-body scales ``scale`` (default: the estimate s_b)."""
        lam = self.s if scale is None else np.asarray(scale, dtype=float)
        terms = self.body_terms(q, qd)
        M = sum(w * Mb for w, (Mb, _, _) in zip(lam, terms))
        C = sum(w * Cb for w, (_, Cb, _) in zip(lam, terms))
        G = sum(w * Gb for w, (_, _, Gb) in zip(lam, terms))
        return M, C, G

    def kinematics(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """x(q) (d,), J(q) (d, n), J'(q, q') (d, n) and the tool rotation (3, 3)."""
        m, dk = self._kin, self._kin_data
        qp, vp = self._to_pin(q), self._to_pin(qd)
        pin.computeJointJacobians(m, dk, qp)
        pin.computeJointJacobiansTimeVariation(m, dk, qp, vp)
        pin.updateFramePlacements(m, dk)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J6 = pin.getFrameJacobian(m, dk, self._tool_id, frame)
        dJ6 = pin.getFrameJacobianTimeVariation(m, dk, self._tool_id, frame)
        oMf = dk.oMf[self._tool_id]
        x = oMf.translation[self._rows].copy()
        J = J6[:3][self._rows][:, self._perm]
        J_dot = dJ6[:3][self._rows][:, self._perm]
        return x, J, J_dot, oMf.rotation.copy()

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x(q) (d,) [m] and the tool frame's rotation in the world (3, 3)."""
        pin.framesForwardKinematics(self._kin, self._kin_data, self._to_pin(q))
        oMf = self._kin_data.oMf[self._tool_id]
        return oMf.translation[self._rows].copy(), oMf.rotation.copy()

    def frame_id(self, frame: str) -> int:
        """Pinocchio's id of a URDF frame (ValueError naming it when the URDF has none)."""
        if not self._kin.existFrame(frame):
            raise ValueError(f'frame {frame!r} is not a frame of the URDF')
        return self._kin.getFrameId(frame)

    def rotation_to_tool(self, q: np.ndarray, frame_id: int) -> np.ndarray:
        """R (3, 3) taking a vector given in the frame ``frame_id`` to the tool frame at q:
        R_tool^T R_frame (a wrench measured at a sensor frame up the chain, as the force)."""
        pin.framesForwardKinematics(self._kin, self._kin_data, self._to_pin(q))
        return self._kin_data.oMf[self._tool_id].rotation.T @ self._kin_data.oMf[frame_id].rotation

    def workspace_part(self, v_world: np.ndarray) -> np.ndarray:
        """The workspace components (d,) of a world vector (3,)."""
        return np.asarray(v_world, dtype=float)[self._rows]

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> JointSpaceTerms:
        """The estimated model, its error bounds and the kinematics at (q, q')."""
        terms = self.body_terms(q, qd)
        M = np.zeros((self.n, self.n))
        C = np.zeros((self.n, self.n))
        G = np.zeros(self.n)
        dM = np.zeros((self.n, self.n))
        dC = np.zeros((self.n, self.n))
        dG = np.zeros(self.n)
        for s_b, rho_b, (Mb, Cb, Gb) in zip(self.s, self.rho, terms):
            M += s_b * Mb
            C += s_b * Cb
            G += s_b * Gb
            if rho_b:
                dM += rho_b * np.abs(Mb)
                dC += rho_b * np.abs(Cb)
                dG += rho_b * np.abs(Gb)
        x, J, J_dot, R = self.kinematics(q, qd)
        return JointSpaceTerms(M=M, C=C, G=G, delta_M=dM, delta_C=dC, delta_G=dG,
                               x=x, J=J, J_dot=J_dot, R_tool=R)


def _split_bodies(model: pin.Model) -> list[tuple[str, int, np.ndarray]]:
    """Each URDF link with an inertia as (name, supporting joint id, 10 dynamic parameters
    in that joint's frame). Pinocchio keeps a merged-in fixed link's own inertia on the
    FIXED_JOINT frame that attaches it; the moving link's own part is the remainder."""
    merged: dict[int, list[tuple[str, np.ndarray]]] = {}
    for k, f in enumerate(model.frames):
        if f.type == pin.FrameType.FIXED_JOINT and f.inertia.mass > 0.0:
            nxt = model.frames[k + 1] if k + 1 < len(model.frames) else None
            name = nxt.name if nxt is not None and nxt.type == pin.FrameType.BODY else f.name
            params = f.placement.act(f.inertia).toDynamicParameters()
            merged.setdefault(f.parentJoint, []).append((name, params))
    bodies = []
    for j in range(1, model.njoints):
        own = model.inertias[j].toDynamicParameters().copy()
        for _, p in merged.get(j, []):
            own -= p
        body_frame = next((f.name for f in model.frames
                           if f.type == pin.FrameType.BODY and f.parentJoint == j), model.names[j])
        bodies.append((body_frame, j, own))
        bodies.extend((name, j, p) for name, p in merged.get(j, []))
    return bodies
