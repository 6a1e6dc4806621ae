"""The rigid-body terms of an arm of 1-DoF joints in one compiled pass (numba).

Yao, Chan and Wang, Automatica 30(9), 1994. A control step needs, at (q, q'), the model
terms of (1) per body (M_b, C_b, G_b of robot_model's docstring, for (10)) and the tool
kinematics x, J, J' of (6)-(7); the delay compensation needs M, C q' + G of one model
for its forward dynamics. Pinocchio computes them in about 3 us, but a dozen calls from
Python cost 15-25 us more in argument conversion and new arrays. Here one compiled pass
over the joints gives all of them for any tree of revolute and prismatic joints
(Pinocchio's joint order, parents before children, q_pin[i] the coordinate of joint i),
with Pinocchio's own definitions: the tests hold every output equal to Pinocchio's
(crba, computeCoriolisMatrix, computeGeneralizedGravity, getFrameJacobian and
getFrameJacobianTimeVariation in LOCAL_WORLD_ALIGNED, rnea, aba) to 1e-12 on random states
of the shipped arms and of random trees (test/test_chain_kernel.py). ``pack`` reads a
Pinocchio model into the arrays below; a model it cannot read (another joint type) gets
None and the caller keeps Pinocchio.

Spatial algebra as Pinocchio's, everything in the world frame at the world origin: a
motion is (v, w) (linear, angular), a force (f, n). Joint i (placement P_i in its parent,
axis a_i in its own frame) has the world placement oM_i = oM_parent P_i exp(S_i q_i) and
the world motion subspace S_i: (p_i x w_i, w_i) with w_i = R_i a_i (revolute), (R_i a_i,
0) (prismatic). Body velocity ov_i = ov_parent + S_i q'_i, and dS_i = ov_i x S_i. A
body of mass mu, centre of mass c and rotational inertia I_c (world) maps a motion to
(mu (v - c x w), I_c w + c x mu (v - c x w)). With J_i the columns S_j of the joints
supporting body i:

    M  = sum_i J_i^T I_i J_i,
    C  = sum_i J_i^T (I_i dJ_i + B_i J_i),
         B_i = 1/2 (ov_i x* I_i - I_i ov_i x) + 1/2 (h_i x-bar*),  h_i = I_i ov_i,

(the factorisation Pinocchio's computeCoriolisMatrix uses, Echeandia and Wensing 2021,
for which M' - 2C is skew; (h x-bar*) m = m x* h), and G = sum_i J_i^T I_i (-g, 0). The
tool frame (placement F in its joint tj) has x = p_f, J6 columns (v_j + w_j x p_f, w_j)
and J6' columns (dv_j + dw_j x p_f - v_f x w_j, dw_j) with v_f the tool origin's
velocity: exactly the time derivative of J6, which is what Pinocchio returns.

Written out in loops over 3-vectors, as fast_kernel is (no BLAS, tiny sizes).
"""
from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

jit = nb.njit(cache=True, error_model='numpy', nogil=True, no_rewrites=True)

REVOLUTE, PRISMATIC = 0, 1
"""Joint kinds of ``Chain.kind``."""


class Chain(NamedTuple):
    """An arm for the kernels: n joints in Pinocchio's order (joint i moves q_pin[i]).

    parent (n,) int64: the parent joint's index, -1 for the world; kind (n,) int64:
    REVOLUTE or PRISMATIC; axis (n, 3) in the joint's frame; place_R (n, 3, 3), place_p
    (n, 3): each joint's placement in its parent; tool (int): the tool frame's joint;
    tool_R (3, 3), tool_p (3,): its placement there; inertia (B, n, 13): per evaluated
    model b and joint i, mass, centre of mass (3) and rotational inertia about it (3 x 3,
    row-major) in the joint's frame; gravity (3,) [m/s^2]."""

    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    place_R: np.ndarray
    place_p: np.ndarray
    tool: int
    tool_R: np.ndarray
    tool_p: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray

    @property
    def n(self) -> int:
        return int(self.parent.shape[0])

    @property
    def models(self) -> int:
        """B, the evaluated models."""
        return int(self.inertia.shape[0])

    def ints(self) -> np.ndarray:
        """The integer part as ``step_terms`` reads it: n, B, tool, parent, kind."""
        return np.ascontiguousarray(np.r_[self.n, self.models, self.tool, self.parent, self.kind], dtype=np.int64)

    def floats(self) -> np.ndarray:
        """The float part as ``step_terms`` reads it: axis, place_R, place_p, tool_R, tool_p,
        gravity, inertia, each ravelled."""
        return np.ascontiguousarray(np.concatenate([np.ravel(a) for a in (
            self.axis, self.place_R, self.place_p, self.tool_R, self.tool_p, self.gravity, self.inertia)]),
            dtype=float)

    def out_views(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """A buffer for ``step_terms``' ``out`` and its named views: M, C (B, n, n), G (B, n),
        x3 (3,), Rf (3, 3), J6, dJ6 (6, n)."""
        n, B = self.n, self.models
        sizes = [('M', (B, n, n)), ('C', (B, n, n)), ('G', (B, n)), ('x3', (3,)), ('Rf', (3, 3)),
                 ('J6', (6, n)), ('dJ6', (6, n))]
        out = np.zeros(sum(int(np.prod(s)) for _, s in sizes))
        views, o = {}, 0
        for name, shape in sizes:
            size = int(np.prod(shape))
            views[name] = out[o:o + size].reshape(shape)
            o += size
        return out, views


def pack(kin, models, tool_frame_id: int) -> Chain | None:
    """The Chain of Pinocchio model ``kin`` (joints, tool frame ``tool_frame_id``, gravity)
    with the inertias of ``models`` (Pinocchio models of the same joints); None when a joint
    is not a 1-DoF revolute or prismatic joint Pinocchio moves about a constant axis."""
    import pinocchio as pin
    n = kin.njoints - 1
    if n < 1 or kin.nq != n or kin.nv != n:
        return None
    parent = np.empty(n, dtype=np.int64)
    kind = np.empty(n, dtype=np.int64)
    axis = np.zeros((n, 3))
    place_R, place_p = np.zeros((n, 3, 3)), np.zeros((n, 3))
    data = kin.createData()
    for i in range(1, kin.njoints):
        jm = kin.joints[i]
        if jm.nq != 1 or jm.nv != 1 or jm.idx_q != i - 1 or jm.idx_v != i - 1:
            return None
        S = []
        for q in (0.0, 0.7):                       # the axis must not move with q
            qv = np.zeros(n)
            qv[i - 1] = q
            pin.forwardKinematics(kin, data, qv)
            S.append(np.array(data.joints[i].S, dtype=float).reshape(6))
        if not np.array_equal(S[0], S[1]):
            return None
        lin, ang = S[0][:3], S[0][3:]
        if not lin.any() and abs(np.linalg.norm(ang) - 1.0) < 1e-12:
            kind[i - 1], axis[i - 1] = REVOLUTE, ang
        elif not ang.any() and abs(np.linalg.norm(lin) - 1.0) < 1e-12:
            kind[i - 1], axis[i - 1] = PRISMATIC, lin
        else:
            return None
        parent[i - 1] = kin.parents[i] - 1
        place_R[i - 1] = kin.jointPlacements[i].rotation
        place_p[i - 1] = kin.jointPlacements[i].translation
    frame = kin.frames[tool_frame_id]
    inertia = np.zeros((len(models), n, 13))
    for b, mdl in enumerate(models):
        for i in range(1, kin.njoints):
            Y = mdl.inertias[i]
            inertia[b, i - 1, 0] = Y.mass
            inertia[b, i - 1, 1:4] = Y.lever
            inertia[b, i - 1, 4:] = np.asarray(Y.inertia).ravel()
    if frame.parentJoint < 1:
        return None
    return Chain(parent, kind, axis, place_R, place_p, int(frame.parentJoint) - 1,
                 np.ascontiguousarray(frame.placement.rotation), np.ascontiguousarray(frame.placement.translation),
                 inertia, np.ascontiguousarray(np.asarray(kin.gravity.linear, dtype=float)))


def checked_pack(kin, models, tool_frame_id: int, tol: float = 1e-9) -> Chain | None:
    """``pack``, kept only where ``step_terms`` gives Pinocchio's terms (crba, the Coriolis
    matrix, the gravity of every model; the tool's placement, Jacobian and its time
    variation) to ``tol`` relative to the largest entry, at two fixed states away from zero:
    an arm this kernel would get wrong keeps Pinocchio."""
    import pinocchio as pin
    chain = pack(kin, models, tool_frame_id)
    if chain is None:
        return None
    n = chain.n
    ints, floats = chain.ints(), chain.floats()
    out, got = chain.out_views()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    kd = kin.createData()
    for seed in (0.31, -0.77):
        q = np.sin(seed * np.arange(1, n + 1) + 0.2)
        qd = np.cos(seed * np.arange(1, n + 1))
        step_terms(ints, floats, q, qd, out)
        want = {'M': [], 'C': [], 'G': []}
        for mdl in models:
            md = mdl.createData()
            M = pin.crba(mdl, md, q)
            want['M'].append(np.triu(M) + np.triu(M, 1).T)
            want['C'].append(pin.computeCoriolisMatrix(mdl, md, q, qd))
            want['G'].append(pin.computeGeneralizedGravity(mdl, md, q))
        pin.computeJointJacobiansTimeVariation(kin, kd, q, qd)
        placement = pin.updateFramePlacement(kin, kd, tool_frame_id)
        want.update(x3=placement.translation, Rf=placement.rotation,
                    J6=pin.getFrameJacobian(kin, kd, tool_frame_id, lwa),
                    dJ6=pin.getFrameJacobianTimeVariation(kin, kd, tool_frame_id, lwa))
        for name, b in want.items():
            b = np.asarray(b, dtype=float)
            if not np.all(np.abs(got[name] - b) <= tol * max(1.0, float(np.abs(b).max()))):
                return None
    return chain


# -- 3-vectors ---------------------------------------------------------------------------
@jit
def _cross(a, b, out):
    """out = a x b (out may not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit
def _cross_add(a, b, out, sign):
    """out += sign (a x b)."""
    out[0] += sign * (a[1] * b[2] - a[2] * b[1])
    out[1] += sign * (a[2] * b[0] - a[0] * b[2])
    out[2] += sign * (a[0] * b[1] - a[1] * b[0])


@jit
def _motion_cross(v, m, out):
    """out = v x m for motions (6,) (linear, angular)."""
    out[:] = 0.0
    _cross_add(v[3:], m[:3], out[:3], 1.0)
    _cross_add(v[:3], m[3:], out[:3], 1.0)
    _cross_add(v[3:], m[3:], out[3:], 1.0)


@jit
def _force_cross(v, f, out):
    """out = v x* f for a motion v and a force f (6,) (linear, angular)."""
    out[:] = 0.0
    _cross_add(v[3:], f[:3], out[:3], 1.0)
    _cross_add(v[3:], f[3:], out[3:], 1.0)
    _cross_add(v[:3], f[:3], out[3:], 1.0)


@jit
def _inertia_apply(mass, c, Ic, m, out):
    """out = I m: the world spatial inertia (mass, centre of mass c (3,), rotational inertia
    Ic (3, 3) about it, world axes) applied to the motion m (6,)."""
    f0 = mass * (m[0] - (c[1] * m[5] - c[2] * m[4]))          # mu (v - c x w)
    f1 = mass * (m[1] - (c[2] * m[3] - c[0] * m[5]))
    f2 = mass * (m[2] - (c[0] * m[4] - c[1] * m[3]))
    out[0], out[1], out[2] = f0, f1, f2
    out[3] = Ic[0, 0] * m[3] + Ic[0, 1] * m[4] + Ic[0, 2] * m[5] + (c[1] * f2 - c[2] * f1)
    out[4] = Ic[1, 0] * m[3] + Ic[1, 1] * m[4] + Ic[1, 2] * m[5] + (c[2] * f0 - c[0] * f2)
    out[5] = Ic[2, 0] * m[3] + Ic[2, 1] * m[4] + Ic[2, 2] * m[5] + (c[0] * f1 - c[1] * f0)


@jit
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


# -- the pass ----------------------------------------------------------------------------
@jit
def kinematics(parent, kind, axis, place_R, place_p, q, qd, R, p, S, dS, ov):
    """Forward kinematics and velocities: R (n, 3, 3), p (n, 3) the joints' world
    placements; S, dS (n, 6) each joint's world motion subspace and its time derivative;
    ov (n, 6) each body's world velocity (all outputs written)."""
    n = q.shape[0]
    Rj = np.empty((3, 3))
    Rl = np.empty((3, 3))
    pl = np.empty(3)
    w = np.empty(3)
    for i in range(n):
        a = axis[i]
        # the joint's own motion exp(S q): a rotation about a or a translation along it
        if kind[i] == REVOLUTE:
            c, s = np.cos(q[i]), np.sin(q[i])
            t = 1.0 - c
            Rj[0, 0] = c + t * a[0] * a[0]
            Rj[0, 1] = t * a[0] * a[1] - s * a[2]
            Rj[0, 2] = t * a[0] * a[2] + s * a[1]
            Rj[1, 0] = t * a[0] * a[1] + s * a[2]
            Rj[1, 1] = c + t * a[1] * a[1]
            Rj[1, 2] = t * a[1] * a[2] - s * a[0]
            Rj[2, 0] = t * a[0] * a[2] - s * a[1]
            Rj[2, 1] = t * a[1] * a[2] + s * a[0]
            Rj[2, 2] = c + t * a[2] * a[2]
            for r in range(3):
                for k in range(3):
                    Rl[r, k] = place_R[i, r, 0] * Rj[0, k] + place_R[i, r, 1] * Rj[1, k] + place_R[i, r, 2] * Rj[2, k]
                pl[r] = place_p[i, r]
        else:
            for r in range(3):
                for k in range(3):
                    Rl[r, k] = place_R[i, r, k]
                pl[r] = place_p[i, r] + q[i] * (place_R[i, r, 0] * a[0] + place_R[i, r, 1] * a[1]
                                                + place_R[i, r, 2] * a[2])
        j = parent[i]
        if j < 0:
            R[i] = Rl
            p[i] = pl
        else:
            for r in range(3):
                for k in range(3):
                    R[i, r, k] = R[j, r, 0] * Rl[0, k] + R[j, r, 1] * Rl[1, k] + R[j, r, 2] * Rl[2, k]
                p[i, r] = p[j, r] + R[j, r, 0] * pl[0] + R[j, r, 1] * pl[1] + R[j, r, 2] * pl[2]
        for r in range(3):
            w[r] = R[i, r, 0] * a[0] + R[i, r, 1] * a[1] + R[i, r, 2] * a[2]
        if kind[i] == REVOLUTE:
            _cross(p[i], w, S[i, :3])
            S[i, 3:] = w
        else:
            S[i, :3] = w
            S[i, 3:] = 0.0
        for r in range(6):
            ov[i, r] = (ov[j, r] if j >= 0 else 0.0) + S[i, r] * qd[i]
        _motion_cross(ov[i], S[i], dS[i])


@jit
def _supports(parent, j, i):
    """True when joint j supports body i (j is i or one of its ancestors)."""
    while i >= 0:
        if i == j:
            return True
        i = parent[i]
    return False


@jit
def _world_inertia(inertia_bi, R_i, p_i, c, Ic):
    """The body's mass, and its centre of mass c (3,) and rotational inertia Ic (3, 3) in
    world axes, from the joint-frame parameters (13,) and the joint's placement."""
    for r in range(3):
        c[r] = p_i[r] + R_i[r, 0] * inertia_bi[1] + R_i[r, 1] * inertia_bi[2] + R_i[r, 2] * inertia_bi[3]
    for r in range(3):
        t0 = R_i[r, 0] * inertia_bi[4] + R_i[r, 1] * inertia_bi[7] + R_i[r, 2] * inertia_bi[10]
        t1 = R_i[r, 0] * inertia_bi[5] + R_i[r, 1] * inertia_bi[8] + R_i[r, 2] * inertia_bi[11]
        t2 = R_i[r, 0] * inertia_bi[6] + R_i[r, 1] * inertia_bi[9] + R_i[r, 2] * inertia_bi[12]
        for k in range(3):
            Ic[r, k] = t0 * R_i[k, 0] + t1 * R_i[k, 1] + t2 * R_i[k, 2]
    return inertia_bi[0]


@jit
def body_terms(parent, inertia, gravity, R, p, S, dS, ov, M, C, G):
    """M (B, n, n), C (B, n, n), G (B, n) of each evaluated model (module docstring), from a
    ``kinematics`` pass; M full (both triangles)."""
    B, n = inertia.shape[0], S.shape[0]
    c = np.empty(3)
    Ic = np.empty((3, 3))
    IS = np.empty((n, 6))           # I_i S_k
    BS = np.empty((n, 6))           # (I_i dS_k + B_i S_k)
    h = np.empty(6)
    t1 = np.empty(6)
    t2 = np.empty(6)
    t3 = np.empty(6)
    ag = np.zeros(6)
    fg = np.empty(6)
    for a in range(3):
        ag[a] = -gravity[a]
    M[:] = 0.0
    C[:] = 0.0
    G[:] = 0.0
    for b in range(B):
        for i in range(n):
            mass = _world_inertia(inertia[b, i], R[i], p[i], c, Ic)
            if mass == 0.0 and Ic[0, 0] == 0.0 and Ic[1, 1] == 0.0 and Ic[2, 2] == 0.0:
                continue
            v = ov[i]
            _inertia_apply(mass, c, Ic, v, h)
            _inertia_apply(mass, c, Ic, ag, fg)
            for k in range(n):
                if not _supports(parent, k, i):
                    continue
                _inertia_apply(mass, c, Ic, S[k], IS[k])
                # I dS_k + 1/2 (v x* (I S_k)) - 1/2 I (v x S_k) + 1/2 (S_k x* h)
                _inertia_apply(mass, c, Ic, dS[k], BS[k])
                _force_cross(v, IS[k], t1)
                _motion_cross(v, S[k], t2)
                _inertia_apply(mass, c, Ic, t2, t3)
                for r in range(6):
                    BS[k, r] += 0.5 * (t1[r] - t3[r])
                _force_cross(S[k], h, t1)
                for r in range(6):
                    BS[k, r] += 0.5 * t1[r]
            for j in range(n):
                if not _supports(parent, j, i):
                    continue
                G[b, j] += _dot6(S[j], fg)
                for k in range(n):
                    if _supports(parent, k, i):
                        M[b, j, k] += _dot6(S[j], IS[k])
                        C[b, j, k] += _dot6(S[j], BS[k])


@jit
def tool_terms(parent, tool, tool_R, tool_p, R, p, S, dS, ov, x3, Rf, J6, dJ6):
    """The tool frame from a ``kinematics`` pass: x3 (3,), Rf (3, 3), J6 and J6' (6, n) in
    LOCAL_WORLD_ALIGNED (zero columns for joints that do not move it)."""
    n = S.shape[0]
    Rt, pt = R[tool], p[tool]
    for r in range(3):
        for k in range(3):
            Rf[r, k] = Rt[r, 0] * tool_R[0, k] + Rt[r, 1] * tool_R[1, k] + Rt[r, 2] * tool_R[2, k]
        x3[r] = pt[r] + Rt[r, 0] * tool_p[0] + Rt[r, 1] * tool_p[1] + Rt[r, 2] * tool_p[2]
    v_f = np.empty(3)
    v = ov[tool]
    for r in range(3):
        v_f[r] = v[r]
    _cross_add(v[3:], x3, v_f, 1.0)           # the tool origin's velocity
    col = np.empty(3)
    for j in range(n):
        if not _supports(parent, j, tool):
            J6[:, j] = 0.0
            dJ6[:, j] = 0.0
            continue
        _cross(S[j, 3:], x3, col)
        for r in range(3):
            J6[r, j] = S[j, r] + col[r]
            J6[3 + r, j] = S[j, 3 + r]
        _cross(dS[j, 3:], x3, col)
        _cross_add(v_f, S[j, 3:], col, -1.0)
        for r in range(3):
            dJ6[r, j] = dS[j, r] + col[r]
            dJ6[3 + r, j] = dS[j, 3 + r]


@jit
def _unpack(ints, floats):
    """The packed arm's arrays (``step_terms``' layout)."""
    n, B, tool = ints[0], ints[1], ints[2]
    parent, kind = ints[3:3 + n], ints[3 + n:3 + 2 * n]
    o = 0
    axis = floats[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    place_R = floats[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    place_p = floats[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    tool_R = floats[o:o + 9].reshape((3, 3))
    tool_p = floats[o + 9:o + 12]
    gravity = floats[o + 12:o + 15]
    o += 15
    inertia = floats[o:o + 13 * B * n].reshape((B, n, 13))
    return n, tool, parent, kind, axis, place_R, place_p, tool_R, tool_p, gravity, inertia


@jit
def step_terms(ints, floats, q, qd, out):
    """What a control step asks of the model at (q, q') (Pinocchio's order), from the packed
    arm (``Chain.ints``, ``Chain.floats``) into ``out`` (``Chain.out_views``' buffer): M, C,
    G per evaluated model, then the tool's x3, Rf, J6, J6' (``body_terms``, ``tool_terms``).
    Few arguments: a compiled call costs about 0.1 us per argument to dispatch."""
    n, tool, parent, kind, axis, place_R, place_p, tool_R, tool_p, gravity, inertia = _unpack(ints, floats)
    B = inertia.shape[0]
    o = 0
    M = out[o:o + B * n * n].reshape((B, n, n))
    o += B * n * n
    C = out[o:o + B * n * n].reshape((B, n, n))
    o += B * n * n
    G = out[o:o + B * n].reshape((B, n))
    o += B * n
    x3 = out[o:o + 3]
    Rf = out[o + 3:o + 12].reshape((3, 3))
    o += 12
    J6 = out[o:o + 6 * n].reshape((6, n))
    dJ6 = out[o + 6 * n:o + 12 * n].reshape((6, n))
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    S = np.empty((n, 6))
    dS = np.empty((n, 6))
    ov = np.empty((n, 6))
    kinematics(parent, kind, axis, place_R, place_p, q, qd, R, p, S, dS, ov)
    body_terms(parent, inertia, gravity, R, p, S, dS, ov, M, C, G)
    tool_terms(parent, tool, tool_R, tool_p, R, p, S, dS, ov, x3, Rf, J6, dJ6)


# -- the delay compensation's model calls (vsa_controller.delay) --------------------------
@jit
def tool_placement(ints, floats, q, J6, H):
    """The tool at q (Pinocchio's order): J6 (6, n) in LOCAL_WORLD_ALIGNED and its
    homogeneous placement H (4, 4) (world from tool)."""
    n, tool, parent, kind, axis, place_R, place_p, tool_R, tool_p, gravity, inertia = _unpack(ints, floats)
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    S = np.empty((n, 6))
    dS = np.empty((n, 6))
    ov = np.empty((n, 6))
    zero = np.zeros(n)
    kinematics(parent, kind, axis, place_R, place_p, q, zero, R, p, S, dS, ov)
    x3 = np.empty(3)
    Rf = np.empty((3, 3))
    dJ6 = np.empty((6, n))
    tool_terms(parent, tool, tool_R, tool_p, R, p, S, dS, ov, x3, Rf, J6, dJ6)
    H[:] = 0.0
    H[:3, :3] = Rf
    H[:3, 3] = x3
    H[3, 3] = 1.0


@jit
def _dynamics(n, tool, parent, kind, axis, place_R, place_p, gravity, inertia, q, qd, M, nle, J6,
              R, p, S, dS, ov, C, G):
    """M (n, n) and nle = C q' + G (n,) of the first packed model at (q, q'), and the tool's
    J6 (6, n) (LOCAL_WORLD_ALIGNED); the rest are work buffers (C (1, n, n), G (1, n))."""
    kinematics(parent, kind, axis, place_R, place_p, q, qd, R, p, S, dS, ov)
    body_terms(parent, inertia[:1], gravity, R, p, S, dS, ov, M.reshape((1, n, n)), C, G)
    for i in range(n):
        acc = G[0, i]
        for k in range(n):
            acc += C[0, i, k] * qd[k]
        nle[i] = acc


@jit
def _model_at(ints, floats, q, qd):
    """(M (n, n), C q' + G (n,)) of the first packed model at (q, q')."""
    n, tool, parent, kind, axis, place_R, place_p, tool_R, tool_p, gravity, inertia = _unpack(ints, floats)
    M = np.empty((n, n))
    nle = np.empty(n)
    _dynamics(n, tool, parent, kind, axis, place_R, place_p, gravity, inertia, q, qd, M, nle, np.empty((6, n)),
              np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
              np.empty((1, n, n)), np.empty((1, n)))
    return M, nle


@jit
def rnea(ints, floats, q, qd, qdd, out):
    """M q'' + C q' + G (n,) of the first packed model (Pinocchio's rnea) into out."""
    M, nle = _model_at(ints, floats, q, qd)
    n = q.shape[0]
    for i in range(n):
        acc = nle[i]
        for k in range(n):
            acc += M[i, k] * qdd[k]
        out[i] = acc


@jit
def _solve_spd(M, b, x):
    """x = M^-1 b for a symmetric positive definite M (n, n) by Cholesky (M is overwritten
    by its factor); NaN everywhere when M is not positive definite."""
    n = b.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            x[:] = np.nan
            return
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= M[i, k] * M[j, k]
            M[i, j] = acc / d
    for i in range(n):                      # L y = b
        acc = b[i]
        for k in range(i):
            acc -= M[i, k] * x[k]
        x[i] = acc / M[i, i]
    for i in range(n - 1, -1, -1):          # L^T x = y
        acc = x[i]
        for k in range(i + 1, n):
            acc -= M[k, i] * x[k]
        x[i] = acc / M[i, i]


@jit
def aba(ints, floats, q, qd, tau, out):
    """The forward dynamics q'' = M^-1 (tau - C q' - G) (n,) of the first packed model
    (what Pinocchio's aba gives, to rounding) into out."""
    M, nle = _model_at(ints, floats, q, qd)
    n = q.shape[0]
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = tau[i] - nle[i]
    _solve_spd(M, rhs, out)


@jit
def _work(n, B):
    """Work buffers of a pass with B models: R, p, S, dS, ov (``kinematics``), C, G
    (``body_terms``), M, nle (``_dynamics``), J6, dJ6, x3, Rf (``tool_terms``)."""
    return (np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
            np.empty((B, n, n)), np.empty((B, n)), np.empty((n, n)), np.empty(n), np.empty((6, n)),
            np.empty((6, n)), np.empty(3), np.empty((3, 3)))


@jit
def integrate(ints, floats, q, qd, N, rows, sent, w, f_n, f_rate, T, substeps):
    """DelayCompensator.integrate_reference in one compiled call, in place on q, q' (n,)
    (Pinocchio's order): for each command (sent (d, n) [N m], oldest first, held one period
    T [s]) ``substeps`` constant-acceleration sub-steps of h = T / substeps,

        f = min(f_n + s f_n', 0)  at the sub-step's middle s (the contact only pushes, (8)),
        u = (tau - w) - B f,  B = J(q)^T N (n, m) at the sub-step's start (9),
        q'' = M_u^-1 (u - C_u q' - G_u)  (1), the first packed model,
        q+ = q + h q' + h^2/2 q'',  q'+ = q' + h q'',

    N (d_w, m) the normals, rows (d_w,) the workspace axes, w (n,) [N m] the lumped torque,
    f_n, f_n' (m,) [N], [N/s]. NaN propagates as in numpy's minimum."""
    n, tool, parent, kind, axis, place_R, place_p, tool_R, tool_p, gravity, inertia = _unpack(ints, floats)
    m = f_n.shape[0]
    R, p, S, dS, ov, C, G, M, nle, J6, dJ6, x3, Rf = _work(n, inertia.shape[0])
    f = np.empty(m)
    rhs = np.empty(n)
    qdd = np.empty(n)
    h = T / substeps
    c = 0.5 * h * h
    s_start = 0.0
    for period in range(sent.shape[0]):
        for _ in range(substeps):
            _dynamics(n, tool, parent, kind, axis, place_R, place_p, gravity, inertia, q, qd, M, nle, J6,
                      R, p, S, dS, ov, C, G)
            tool_terms(parent, tool, tool_R, tool_p, R, p, S, dS, ov, x3, Rf, J6, dJ6)
            s = s_start + 0.5 * h
            for j in range(m):
                x = f_n[j] + s * f_rate[j]
                f[j] = x if (x < 0.0 or x != x) else 0.0
            for i in range(n):
                acc = 0.0
                for j in range(m):
                    Bij = 0.0
                    for r in range(rows.shape[0]):
                        Bij += J6[rows[r], i] * N[r, j]
                    acc += Bij * f[j]
                rhs[i] = (sent[period, i] - w[i]) - acc - nle[i]
            _solve_spd(M, rhs, qdd)
            for i in range(n):
                q[i] = q[i] + h * qd[i] + c * qdd[i]
                qd[i] = qd[i] + h * qdd[i]
            s_start += h


NORMALS_GIVEN, NORMALS_ROTATING_PLANE = 0, 1
"""``observe_predict``'s normals: given (N_given[0] at the last period's middle,
N_given[1] at the horizon's middle: static planes, or any surface's own evaluation), or
the rotating plane's (33) closed form N (2, 1) = (-sin phi, cos phi) of (34) with par =
(phi_mean, phi_amplitude, phi_omega, ...)."""


@jit
def _normals(kind, par, N_given, which, t, N):
    """N (d, m), the unit normals at t, into N (DelayCompensator._normals)."""
    if kind == NORMALS_ROTATING_PLANE:
        phi = par[0] + par[1] * np.cos(par[2] * t)
        N[0, 0] = -np.sin(phi)
        N[1, 0] = np.cos(phi)
    else:
        N[:, :] = N_given[which]


@jit
def _finite(v):
    for i in range(v.shape[0]):
        if not np.isfinite(v[i]):
            return False
    return True


@jit
def observe_predict(ints, floats, q, qd, f_n, f_prev, has_prev, f_rate, w_hat, has_w, qd_prev, tau_prev, observe,
                    gain, t, T, sent, substeps, kind, par, N_given, rows, q1, qd1, f_pred, w_out, x_out):
    """DelayCompensator.observe_and_predict in one compiled call (module docstring of
    vsa_controller.delay; the same operations as ``observe`` then ``predict``).

    0 when it does not answer: q, q' (n,), f_n (m,) or, where given, f_prev (m,) and w_hat
    (n,) not all finite. Otherwise, with ``observe`` (the previous q' and command known):
    q''_bar = (q' - qd_prev) / T, w = tau_prev - J^T N f_bar - (M q''_bar + C q' + G) at
    the period's middle (f_bar the mean of f_n and f_prev, f_n alone without has_prev),
    filtered w_hat + gain (w - w_hat) (w itself without has_w) into w_out unless it is not
    finite; then, for d = len(sent) > 0, the force trend f_n' ((f_n - f_prev) / T with
    has_prev into f_rate, else f_rate as given), f_pred = min(f_n + d T f_n', 0), and the
    horizon (``integrate``) from (q, q') into q1, qd1 with the normals at its middle and
    the lumped torque w_out / w_hat, or without either the gravity correction
    ^G - G_u (the second packed model's G less the first's; zero with one model).
    x_out (d,) the tool position at q. Returns 1 + 2 (w_out holds a new estimate) + 4 (q1,
    qd1, f_pred hold the prediction)."""
    n, tool, parent, kind_j, axis, place_R, place_p, tool_R, tool_p, gravity, inertia = _unpack(ints, floats)
    m = f_n.shape[0]
    if not (_finite(q) and _finite(qd) and _finite(f_n)):
        return 0
    if (has_w and not _finite(w_hat)) or (has_prev and not _finite(f_prev)):
        return 0
    R, p, S, dS, ov, C, G, M, nle, J6, dJ6, x3, Rf = _work(n, inertia.shape[0])
    N = np.empty((rows.shape[0], m))
    status = 1
    # the measurement's own pass: the tool (J, x) and the model at (q, q')
    _dynamics(n, tool, parent, kind_j, axis, place_R, place_p, gravity, inertia, q, qd, M, nle, J6, R, p, S, dS,
              ov, C[:1], G[:1])
    tool_terms(parent, tool, tool_R, tool_p, R, p, S, dS, ov, x3, Rf, J6, dJ6)
    for r in range(rows.shape[0]):
        x_out[r] = x3[rows[r]]
    have_w = has_w
    if has_w:
        w_out[:] = w_hat
    if observe:
        _normals(kind, par, N_given, 0, t - 0.5 * T, N)
        w_new = np.empty(n)
        ok = True
        for i in range(n):
            acc = nle[i]
            for k in range(n):
                acc += M[i, k] * ((qd[k] - qd_prev[k]) / T)       # + M q''_bar (rnea)
            bf = 0.0
            for j in range(m):
                Bij = 0.0
                for r in range(rows.shape[0]):
                    Bij += J6[rows[r], i] * N[r, j]
                bf += Bij * (0.5 * (f_n[j] + f_prev[j]) if has_prev else f_n[j])
            w_new[i] = tau_prev[i] - bf - acc
            ok = ok and np.isfinite(w_new[i])
        if ok:
            for i in range(n):
                w_out[i] = w_hat[i] + gain * (w_new[i] - w_hat[i]) if has_w else w_new[i]
            have_w = True
            status += 2
    d = sent.shape[0]
    if d == 0:
        return status
    for j in range(m):
        if has_prev:
            f_rate[j] = (f_n[j] - f_prev[j]) / T
        v = f_n[j] + d * T * f_rate[j]
        f_pred[j] = v if (v < 0.0 or v != v) else 0.0
    w = np.zeros(n)
    if have_w:
        w[:] = w_out
    elif inertia.shape[0] > 1:            # the gravity correction ^G - G_u at q
        body_terms(parent, inertia, gravity, R, p, S, dS, ov, np.empty((inertia.shape[0], n, n)), C, G)
        for i in range(n):
            w[i] = G[1, i] - G[0, i]
    q1[:] = q
    qd1[:] = qd
    _normals(kind, par, N_given, 1, t + 0.5 * d * T, N)
    integrate(ints, floats, q1, qd1, N, rows, sent, w, f_n, f_rate, T, substeps)
    return status + 4
