"""Independent models of the arm for the plant tests: Pinocchio, a closed form, and a
Cartesian hold/slide law.

None of this goes through vsa_plant_sim: the closed form reads the URDF with ElementTree,
Pinocchio builds its own model (merging the fixed tool link into link2, which PyBullet
keeps as a link of its own).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from vsa_shared.paths import resolve

TWO_LINK = 'package://vsa_control/urdf/two_link_arm.urdf'
THREE_JOINT = 'package://vsa_control/urdf/three_joint_arm.urdf'


class PinocchioArm:
    """Pinocchio model of a URDF arm with gravity ``g`` (3,) [m/s^2]."""

    def __init__(self, uri: str, g=(0.0, 0.0, -9.81), tool: str = 'tool') -> None:
        self.model = pin.buildModelFromUrdf(str(resolve(uri)))
        self.model.gravity = pin.Motion(np.r_[np.asarray(g, float), 0.0, 0.0, 0.0])
        self.data = self.model.createData()
        self.tool = self.model.getFrameId(tool)

    def M(self, q):
        M = pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def rnea(self, q, qd, qdd):
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(qd, float),
                        np.asarray(qdd, float)).copy()

    def G(self, q):
        z = np.zeros(self.model.nv)
        return self.rnea(q, z, z)

    def aba(self, q, qd, tau):
        return pin.aba(self.model, self.data, np.asarray(q, float), np.asarray(qd, float),
                       np.asarray(tau, float)).copy()

    def tool_pose(self, q):
        """Tool origin (3,) and rotation (3, 3) in the world."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        oMf = self.data.oMf[self.tool]
        return oMf.translation.copy(), oMf.rotation.copy()

    def J(self, q):
        """Translational Jacobian (3, n) of the tool origin, world axes."""
        q = np.asarray(q, float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.tool, pin.LOCAL_WORLD_ALIGNED)[:3].copy()


@dataclass(frozen=True)
class TwoLinkParameters:
    """Closed-form parameters of the planar two-link arm, link 2 with the tool merged:
    lengths l1 [m], masses m1, m2 [kg], centre-of-mass distances c1, c2 [m] along the links,
    inertias I1, I2 [kg m^2] about z at the centres of mass."""

    l1: float
    m1: float
    c1: float
    I1: float
    m2: float
    c2: float
    I2: float

    @classmethod
    def from_urdf(cls, uri: str = TWO_LINK, tool_scale: float = 1.0) -> TwoLinkParameters:
        """``tool_scale`` multiplies the tool's mass and inertia (as World's inertia_scale)."""
        root = ET.parse(resolve(uri)).getroot()

        def inertial(link):
            el = root.find(f"link[@name='{link}']/inertial")
            return (float(el.find('mass').get('value')), float(el.find('origin').get('xyz').split()[0]),
                    float(el.find('inertia').get('izz')))

        def joint_x(joint):
            return float(root.find(f"joint[@name='{joint}']/origin").get('xyz').split()[0])

        m1, c1, I1 = inertial('link1')
        m2, c2, I2 = inertial('link2')
        mt, ct, It = inertial('tool')
        mt, It = tool_scale * mt, tool_scale * It
        ct += joint_x('tool_joint')
        m = m2 + mt
        c = (m2 * c2 + mt * ct) / m
        I_c = I2 + m2 * (c2 - c) ** 2 + It + mt * (ct - c) ** 2  # link 2 and tool about their joint centre c
        return cls(l1=joint_x('joint2'), m1=m1, c1=c1, I1=I1, m2=m, c2=c, I2=I_c)

    def M(self, q):
        a = self.l1 * self.m2 * self.c2 * np.cos(q[1])
        m22 = self.I2 + self.m2 * self.c2 ** 2
        m11 = self.I1 + self.m1 * self.c1 ** 2 + m22 + self.m2 * self.l1 ** 2 + 2 * a
        return np.array([[m11, m22 + a], [m22 + a, m22]])

    def tau(self, q, qd, qdd, g):
        """M q'' + C q' + G for gravity g (3,) [m/s^2] (only its x, y parts act)."""
        h = self.m2 * self.l1 * self.c2 * np.sin(q[1])
        c = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
        gx, gy = g[0], g[1]
        s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        g2 = -self.m2 * self.c2 * (-s12 * gx + c12 * gy)
        g1 = -(self.m1 * self.c1 + self.m2 * self.l1) * (-s1 * gx + c1 * gy) + g2
        return self.M(q) @ qdd + c + np.array([g1, g2])


def cartesian_law(arm: PinocchioArm, q, xd, f_target, v_target, K_v: float = 300.0):
    """tau (n,) = J^T F + G(q) for F = f_target (3,) + K_v (v_target - x') [N]: at rest the arm
    pushes on the surface with f_target (the force the end effector exerts on it, as in (1))."""
    F = np.asarray(f_target, float) + K_v * (np.asarray(v_target, float) - xd)
    return arm.J(q).T @ F + arm.G(q)
