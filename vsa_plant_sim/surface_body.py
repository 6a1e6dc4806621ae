"""The rotating surface as a PyBullet body: drawn always, collided with on request.

A multibody with a fixed base on the rotation axis (world z through ``center``) and one
revolute joint about z whose angle is set to phi(t) of (33), with velocity phi'(t), before
every physics step. The joint's child link frame has x = t_hat and y = n_hat (see
:mod:`vsa_plant_sim.surface`); the link is a box of ``size`` = (length, thickness, depth)
whose +y face is the plane. Its centre of mass sits on the axis, so gravity exerts no
torque on it, and it is heavy so that contact barely moves it within one step.

For the PyBullet contact model the box has a collision shape with Bullet's soft contact
(``contactStiffness`` = k_e, ``contactDamping`` = d) and ``lateralFriction`` = mu (the
tool's own friction is set to 1, as Bullet multiplies the two). Contact is on the tool's
collision shape, a sphere of radius R around the tool origin, so the face is put at
r_f = r_fe - R: the penetration is then r_fe - r_f of the tool origin, as in (8).
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from .config import SurfaceConfig
from .surface import RotatingPlane

SURFACE_MASS = 1.0e3
"""[kg] heavy against the arm (a few kg), so contact impulses barely turn it between resets."""
SURFACE_INERTIA = 1.0e3
"""[kg m^2] about each axis, for the same reason."""


class SurfaceBody:
    """The surface body in PyBullet client ``client``; ``face_offset`` R [m] moves the
    collision face from r_fe to r_fe - R (R = 0 for the analytic model, drawn at r_fe)."""

    def __init__(self, client: int, cfg: SurfaceConfig, plane: RotatingPlane, *,
                 collide: bool, face_offset: float = 0.0) -> None:
        self.client, self.plane = client, plane
        half = 0.5 * np.asarray(cfg.size)
        centre = [0.0, plane.r_fe - face_offset - half[1], 0.0]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), visualFramePosition=centre,
                                  rgbaColor=[0.3, 0.7, 0.4, 0.6], physicsClientId=client)
        col = (p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(),
                                      collisionFramePosition=centre, physicsClientId=client)
               if collide else -1)
        c = plane.c.tolist()
        self.body = p.createMultiBody(
            baseMass=0.0, basePosition=c, linkMasses=[SURFACE_MASS],
            linkCollisionShapeIndices=[col], linkVisualShapeIndices=[vis],
            linkPositions=[[0.0, 0.0, 0.0]], linkOrientations=[[0.0, 0.0, 0.0, 1.0]],
            linkInertialFramePositions=[[0.0, 0.0, 0.0]],
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]],
            linkParentIndices=[0], linkJointTypes=[p.JOINT_REVOLUTE], linkJointAxis=[[0.0, 0.0, 1.0]],
            physicsClientId=client)
        self.link = 0
        p.changeDynamics(self.body, self.link, localInertiaDiagonal=[SURFACE_INERTIA] * 3,
                         linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                         physicsClientId=client)
        p.setJointMotorControl2(self.body, self.link, p.VELOCITY_CONTROL, force=0.0,
                                physicsClientId=client)
        if collide:
            p.changeDynamics(self.body, self.link, contactStiffness=cfg.k_e, contactDamping=cfg.damping,
                             lateralFriction=cfg.mu, restitution=0.0, rollingFriction=0.0,
                             spinningFriction=0.0, physicsClientId=client)

    def move_to(self, t: float) -> None:
        """Set the surface to phi(t), turning at phi'(t)."""
        self.set_angle(self.plane.phi(t), self.plane.phi_dot(t))

    def set_angle(self, phi: float, phi_dot: float) -> None:
        """Set the surface to the angle phi [rad], turning at phi' [rad/s]."""
        p.resetJointState(self.body, self.link, phi, phi_dot, physicsClientId=self.client)

    def contact_on_surface(self, arm: int, tool_link: int) -> tuple[np.ndarray, np.ndarray]:
        """Force F (3,) [N] the tool exerted on the surface in the last physics step, world
        frame, and the force-weighted contact point (3,) [m] (zeros when not touching)."""
        force, moment_sum, weight = np.zeros(3), np.zeros(3), 0.0
        for cp in p.getContactPoints(bodyA=arm, bodyB=self.body, linkIndexA=tool_link,
                                     linkIndexB=self.link, physicsClientId=self.client):
            # cp[7]: normal on B pointing to A; cp[9] its force; (cp[10], cp[11]) and
            # (cp[12], cp[13]) the friction forces along two lateral directions. All act on A,
            # the arm (test_plant_contact checks the friction opposes the arm's sliding).
            on_arm = (cp[9] * np.asarray(cp[7]) + cp[10] * np.asarray(cp[11])
                      + cp[12] * np.asarray(cp[13]))
            force -= on_arm
            moment_sum += cp[9] * np.asarray(cp[5])
            weight += cp[9]
        point = moment_sum / weight if weight > 0.0 else np.zeros(3)
        return force, point
