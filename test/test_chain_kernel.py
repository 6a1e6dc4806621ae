"""The compiled pass over the joints (vsa_controller.chain_kernel) gives Pinocchio's terms.

Against Pinocchio's own algorithms, to 1e-12 relative to each output's size, on seeded
random states of random trees of 1-DoF joints (every revolute and prismatic joint type
Pinocchio builds from a URDF: about x, y, z or an unaligned axis; chains and branches;
random placements, masses, centres of mass and inertias; the tool on any joint) and of the
shipped arms: M (crba), C (computeCoriolisMatrix, the factorisation with M' - 2C skew),
G (computeGeneralizedGravity) of several inertia sets at once; the tool's placement,
Jacobian and its time variation (LOCAL_WORLD_ALIGNED); rnea; aba; and the delay
compensation's horizon (``integrate``) against a loop over Pinocchio's aba. Arms the kernel
does not read (a helical or an unbounded joint) get None from ``pack``; a pack that
disagrees with Pinocchio gets None from ``checked_pack``; the controller's fast path and
delay compensation then keep Pinocchio. ROS-free.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_core_spatial import params as spatial_params

from vsa_controller import chain_kernel as CK
from vsa_controller.config import build
from vsa_controller.delay import DelayCompensator

TOL = 1e-12
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
JOINTS = [pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ, pin.JointModelPX, pin.JointModelPY,
          pin.JointModelPZ, 'revolute_unaligned', 'prismatic_unaligned']


def _close(got, want, what: str) -> None:
    want = np.asarray(want, dtype=float).reshape(np.shape(got))      # (Pinocchio squeezes n = 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL * max(1.0, float(np.abs(want).max())), err_msg=what)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def random_tree(rng: np.random.Generator, n: int, branching: bool) -> tuple[pin.Model, int]:
    """A Pinocchio model of n random 1-DoF joints (a chain, or a tree when ``branching``, in
    depth-first order: Pinocchio's algorithms assume each subtree's joints are contiguous)
    with random inertias, and the id of a tool frame on a random joint."""
    model = pin.Model()
    model.gravity = pin.Motion(np.r_[rng.uniform(-10, 10, 3), 0.0, 0.0, 0.0])
    path = [0]                 # the last joint and its ancestors: a new joint hangs on one of them
    for i in range(1, n + 1):  # (depth-first order, as Pinocchio's URDF parser builds trees)
        parent = path[int(rng.integers(0, len(path)))] if branching else i - 1
        path = path[:path.index(parent) + 1] + [i]
        kind = JOINTS[int(rng.integers(len(JOINTS)))]
        if kind == 'revolute_unaligned':
            joint = pin.JointModelRevoluteUnaligned(_unit(rng))
        elif kind == 'prismatic_unaligned':
            joint = pin.JointModelPrismaticUnaligned(_unit(rng))
        else:
            joint = kind()
        placement = pin.SE3(pin.exp3(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.5, 0.5, 3))
        jid = model.addJoint(parent, joint, placement, f'j{i}')
        A = rng.standard_normal((3, 3))
        inertia = pin.Inertia(float(rng.uniform(0.1, 3.0)), rng.uniform(-0.3, 0.3, 3), A @ A.T + 0.01 * np.eye(3))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    on = int(rng.integers(1, n + 1))
    tool = model.addFrame(pin.Frame('tool', on, pin.SE3(pin.exp3(rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3)),
                                    pin.FrameType.OP_FRAME))
    return model, tool


def scaled(model: pin.Model, rng: np.random.Generator) -> pin.Model:
    """The same joints with other inertias (an evaluated model of FastStep's kind)."""
    other = model.copy()
    for j in range(1, other.njoints):
        other.inertias[j] = pin.Inertia.FromDynamicParameters(model.inertias[j].toDynamicParameters()
                                                              * rng.uniform(0.0, 2.0))
    return other


def assert_terms_equal(kin: pin.Model, models: list[pin.Model], tool: int, q: np.ndarray, qd: np.ndarray,
                       chain: CK.Chain) -> None:
    out, got = chain.out_views()
    CK.step_terms(chain.ints(), chain.floats(), q, qd, out)
    for b, mdl in enumerate(models):
        d = mdl.createData()
        M = pin.crba(mdl, d, q)
        _close(got['M'][b], np.triu(M) + np.triu(M, 1).T, f'M of model {b}')
        _close(got['C'][b], pin.computeCoriolisMatrix(mdl, d, q, qd), f'C of model {b}')
        _close(got['G'][b], pin.computeGeneralizedGravity(mdl, d, q), f'G of model {b}')
    kd = kin.createData()
    pin.computeJointJacobiansTimeVariation(kin, kd, q, qd)
    placement = pin.updateFramePlacement(kin, kd, tool)
    _close(got['x3'], placement.translation, 'x')
    _close(got['Rf'], placement.rotation, 'R')
    _close(got['J6'], pin.getFrameJacobian(kin, kd, tool, LWA), 'J6')
    _close(got['dJ6'], pin.getFrameJacobianTimeVariation(kin, kd, tool, LWA), 'dJ6')


@pytest.mark.parametrize('n, branching', [(1, False), (2, False), (4, False), (6, False), (5, True), (7, True)])
def test_step_terms_are_pinocchios_on_random_trees(n, branching):
    rng = np.random.default_rng(10 * n + branching)
    for _ in range(6):
        kin, tool = random_tree(rng, n, branching)
        models = [kin, scaled(kin, rng), scaled(kin, rng)]
        chain = CK.pack(kin, models, tool)
        assert chain is not None
        for _ in range(8):
            assert_terms_equal(kin, models, tool, rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n), chain)


def test_the_dynamics_calls_are_pinocchios_on_random_trees():
    rng = np.random.default_rng(3)
    for trial in range(12):
        n = 1 + trial % 6
        kin, tool = random_tree(rng, n, branching=trial % 2 == 1)
        chain = CK.pack(kin, [kin], tool)
        ints, floats = chain.ints(), chain.floats()
        data = kin.createData()
        for _ in range(6):
            q, qd, qdd, tau = (rng.uniform(-3, 3, n) for _ in range(4))
            out = np.empty(n)
            CK.rnea(ints, floats, q, qd, qdd, out)
            _close(out, pin.rnea(kin, data, q, qd, qdd), 'rnea')
            CK.aba(ints, floats, q, qd, tau, out)
            _close(out, pin.aba(kin, data, q, qd, tau), 'aba')
            J6, H = np.empty((6, n)), np.empty((4, 4))
            CK.tool_placement(ints, floats, q, J6, H)
            _close(J6, pin.computeFrameJacobian(kin, data, q, tool, LWA), 'J6')
            _close(H, data.oMf[tool].homogeneous, 'H')


def reference_horizon(kin, tool, q, qd, N, rows, sent, w, f_n, f_rate, T, substeps):
    """The horizon of DelayCompensator.integrate_reference, on Pinocchio's calls."""
    data = kin.createData()
    h, s = T / substeps, 0.0
    for tau in sent:
        for _ in range(substeps):
            J6 = pin.computeFrameJacobian(kin, data, q, tool, LWA)
            f = np.minimum(f_n + (s + 0.5 * h) * f_rate, 0.0)
            qdd = pin.aba(kin, data, q, qd, (tau - w) - J6[rows].T @ N @ f)
            q, qd = q + h * qd + (0.5 * h * h) * qdd, qd + h * qdd
            s += h
    return q, qd


@pytest.mark.parametrize('m', [1, 2])
def test_integrate_is_the_reference_horizon(m):
    rng = np.random.default_rng(40 + m)
    for trial in range(10):
        n = 3 + trial % 3
        kin, tool = random_tree(rng, n, branching=trial % 2 == 0)
        chain = CK.pack(kin, [kin], tool)
        rows = np.array([0, 1, 2][:2 + (trial % 2)], dtype=np.int64)
        N = rng.standard_normal((rows.size, m))
        for d in (1, 2, 3):
            q, qd = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
            sent, w = rng.uniform(-5, 5, (d, n)), rng.uniform(-1, 1, n)
            f_n, f_rate = -rng.uniform(0, 20, m), rng.uniform(-3000, 3000, m)     # (some leave contact)
            for substeps in (1, 2):
                want = reference_horizon(kin, tool, q, qd, N, rows, sent, w, f_n, f_rate, 0.0025, substeps)
                q1, qd1 = q.copy(), qd.copy()
                CK.integrate(chain.ints(), chain.floats(), q1, qd1, N, rows, sent, w, f_n, f_rate, 0.0025, substeps)
                _close(q1, want[0], 'q')
                _close(qd1, want[1], 'qd')


def test_arms_the_kernel_does_not_read_keep_pinocchio():
    helical = pin.Model()
    jid = helical.addJoint(0, pin.JointModelHZ(0.1), pin.SE3.Identity(), 'screw')
    helical.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    tool = helical.addFrame(pin.Frame('tool', jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert CK.pack(helical, [helical], tool) is None, 'S = (pitch a, a): neither revolute nor prismatic'
    unbounded = pin.Model()
    jid = unbounded.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), 'wheel')
    tool = unbounded.addFrame(pin.Frame('tool', jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert CK.pack(unbounded, [unbounded], tool) is None, 'nq = 2'
    rng = np.random.default_rng(7)
    kin, tool = random_tree(rng, 3, False)
    assert CK.checked_pack(kin, [kin], tool) is not None
    other = kin.copy()
    other.gravity = pin.Motion(np.r_[0.0, 0.0, 5.0, 0.0, 0.0, 0.0])     # gravity the pack does not have
    assert CK.checked_pack(kin, [other], tool) is None


@pytest.mark.parametrize('params', [{}, spatial_params('diagonal')], ids=['paper_arm', 'three_joint_arm'])
def test_the_shipped_arms_take_the_compiled_pass(params):
    ctrl = build(params)[0]
    fast = ctrl.fast_path()
    assert fast is not None and fast._chain is not None
    assert DelayCompensator(ctrl)._chain is not None
    models = [mdl for mdl, _ in fast._dyn]
    chain = CK.pack(fast._kin, models, fast.tool)
    rng = np.random.default_rng(1)
    for _ in range(20):
        n = ctrl.dims.n
        assert_terms_equal(fast._kin, models, fast.tool, rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), chain)
