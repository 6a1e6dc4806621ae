"""The simulated plant: the arm URDF in PyBullet pressing on the rotating compliant surface.

The arm obeys (1) of the paper (Yao, Chan, Wang 1994),

    M(q) q'' + C(q, q') q' + G(q) + J(q)^T F + f~(t) = tau,

with the true URDF parameters (optionally scaled per link), the contact force F of (8),
(35) (:mod:`vsa_plant_sim.contact`) or of Bullet's soft contact
(:mod:`vsa_plant_sim.surface_body`), and f~ from :mod:`vsa_plant_sim.effects`.

Time is explicit: :meth:`World.step` holds the effort tau (n,) [N m] (clipped to the
URDF effort limits) over one control period T = K h, K physics steps of h. In the
analytic model F is evaluated at the tool-frame origin before every physics step and
applied there (-F on the arm, world frame).

Sign convention of the wrench: ``Observation.force`` is the force the end effector
exerts ON the surface, F, expressed in the 'tool' link frame (the wrist force/torque
frame); ``Observation.torque`` its moment about the tool origin (zero for the analytic
point contact). With n_hat the surface normal pointing to the free side,
f_n = n_hat . F_world <= 0 in contact, as in the paper. ``Truth`` holds the values an
evaluation needs, never the controller: r_f, r_p of (34), the true f_n and
f_t = t_hat . F_world [N], phi [rad] and the tool position x (3,) [m].

With ``contact_model='pybullet'`` the force is what Bullet's solver applied in the last
physics step, so right after a reset (no step yet) it reads zero.
"""
from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass

import numpy as np
import pybullet as p

from vsa_shared.paths import resolve

from .config import WorldConfig
from .contact import analytic_contact, contact_components
from .effects import JointDisturbance, SensorNoise, per_joint
from .ik import solve_position_ik
from .surface import E_Z, RotatingPlane
from .surface_body import SurfaceBody

_log = logging.getLogger(__name__)
SPATIAL_AXIS_TOL = 1e-6
"""A joint whose world axis leaves e_z by more than this (sin of the angle) makes the arm
spatial; PyBullet's link frames are single precision (~1e-8)."""


@dataclass(frozen=True)
class Truth:
    """Ground truth at time t: r_f, r_p [m] of (34), f_n, f_t [N] of (35), phi [rad],
    ``position`` x (3,) [m] of the tool origin; ``spatial`` adds z to :meth:`names`."""

    r_f: float
    r_p: float
    f_n: float
    f_t: float
    phi: float
    position: np.ndarray
    spatial: bool

    def names(self) -> list[str]:
        return ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y'] + (['z'] if self.spatial else [])

    def values(self) -> list[float]:
        xyz = [float(v) for v in self.position[:3 if self.spatial else 2]]
        return [self.r_f, self.r_p, self.f_n, self.f_t, self.phi] + xyz


@dataclass(frozen=True)
class Observation:
    """What the sensors read at time ``t`` [s]: joint positions ``q`` (n,) [rad], velocities
    ``qd`` (n,) [rad/s] (with noise), the wrench ``force`` (3,) [N] and ``torque`` (3,)
    [N m] in the tool frame (with noise), and the ``truth``."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    truth: Truth


@dataclass(frozen=True)
class StepInfo:
    """``tau_applied`` (n,) [N m]: the effort held over the step after the limits;
    ``saturated`` (n,) bool: where the command exceeded them."""

    tau_applied: np.ndarray
    saturated: np.ndarray


def _connect(gui: bool) -> int:
    if gui and (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
        client = p.connect(p.GUI)
        p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
        p.resetDebugVisualizerCamera(cameraDistance=1.2, cameraYaw=0.0, cameraPitch=-89.0,
                                     cameraTargetPosition=[-0.1, 0.1, 0.0], physicsClientId=client)
        return client
    if gui:
        _log.warning('gui requested but no display found; running PyBullet headless (DIRECT)')
    return p.connect(p.DIRECT)


class World:
    """One PyBullet client owning the arm and the surface; see the module docstring.

    Attributes read by users: ``joint_names`` (n movable joints, URDF order, the order of
    every joint array here), ``link_names`` (PyBullet links, the order of
    ``inertia_scale``), ``effort_limits`` (n,) [N m], ``n``, ``spatial``, ``plane``
    (:class:`~vsa_plant_sim.surface.RotatingPlane`), ``q0`` (n,) and ``x0`` (3,) the
    initial state, ``tau`` (n,) the effort applied over the last step, ``client`` and
    ``body`` (PyBullet ids, for tests and benchmarks).
    """

    def __init__(self, config: WorldConfig) -> None:
        self.config = cfg = config
        self.client = _connect(cfg.gui)
        try:
            self._build(cfg)
        except BaseException:
            p.disconnect(physicsClientId=self.client)
            raise
        self.reset()

    # --- construction ----------------------------------------------------------------
    def _build(self, cfg: WorldConfig) -> None:
        c = self.client
        p.setRealTimeSimulation(0, physicsClientId=c)
        p.setTimeStep(cfg.physics_step, physicsClientId=c)
        p.setGravity(*cfg.gravity, physicsClientId=c)
        self.body = p.loadURDF(str(resolve(cfg.robot_description_file)), useFixedBase=True,
                               flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        infos = [p.getJointInfo(self.body, j, physicsClientId=c)
                 for j in range(p.getNumJoints(self.body, physicsClientId=c))]
        self.link_names = [i[12].decode() for i in infos]
        movable = [i for i in infos if i[2] != p.JOINT_FIXED]
        if any(i[2] not in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC) for i in movable):
            raise ValueError(f'robot_description_file {cfg.robot_description_file!r}: only revolute '
                             'and prismatic joints are supported')
        self._idx = [i[0] for i in movable]
        self.joint_names = [i[1].decode() for i in movable]
        self.n = n = len(self._idx)
        self.effort_limits = np.array([i[10] if i[10] > 0 else np.inf for i in movable])
        if cfg.tool_frame not in self.link_names:
            raise ValueError(f'tool_frame {cfg.tool_frame!r} is not a link of '
                             f'{cfg.robot_description_file!r} (links: {self.link_names})')
        self.tool = self.link_names.index(cfg.tool_frame)
        # the tool frame in the tool's centre-of-mass frame: PyBullet reports link frames
        # (getLinkState [4], [5]) in single precision, the centre-of-mass frame ([0], [1]) in double
        dyn = p.getDynamicsInfo(self.body, self.tool, physicsClientId=c)
        R_inertial = np.array(p.getMatrixFromQuaternion(dyn[4])).reshape(3, 3)
        self._R_com_tool = R_inertial.T
        self._p_com_tool = -R_inertial.T @ np.asarray(dyn[3])
        scale = per_joint('inertia_scale', cfg.inertia_scale, len(self.link_names))
        for link, s in enumerate(scale):
            dyn = p.getDynamicsInfo(self.body, link, physicsClientId=c)
            p.changeDynamics(self.body, link, mass=dyn[0] * s,
                             localInertiaDiagonal=[v * s for v in dyn[2]],
                             linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             physicsClientId=c)
        p.setJointMotorControlArray(self.body, self._idx, p.VELOCITY_CONTROL, forces=[0.0] * n,
                                    physicsClientId=c)
        if len(cfg.initial.q_guess) != n:
            raise ValueError(f'initial.q_guess must have {n} values (one per joint '
                             f'{self.joint_names}), got {list(cfg.initial.q_guess)!r}')
        self.plane = RotatingPlane.from_config(cfg.surface)
        collide = cfg.contact_model == 'pybullet'
        radius = self._setup_tool_collision(collide)
        self.surface = SurfaceBody(c, cfg.surface, self.plane, collide=collide, face_offset=radius)
        self.disturbance = JointDisturbance(cfg, n)
        self.noise = SensorNoise(cfg.noise, n)
        self.spatial = self._is_spatial()

    def _setup_tool_collision(self, collide: bool) -> float:
        """Collisions: only the tool may touch the surface. Returns the tool sphere radius R."""
        c = self.client
        for link in range(len(self.link_names)):
            p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=c)
        p.setCollisionFilterGroupMask(self.body, -1, 0, 0, physicsClientId=c)
        if not collide:
            return 0.0
        shapes = p.getCollisionShapeData(self.body, self.tool, physicsClientId=c)
        if not shapes or shapes[0][2] != p.GEOM_SPHERE:
            raise ValueError(f"contact_model 'pybullet' needs a sphere collision shape on tool_frame "
                             f'{self.config.tool_frame!r}')
        p.setCollisionFilterGroupMask(self.body, self.tool, 1, 1, physicsClientId=c)
        p.changeDynamics(self.body, self.tool, lateralFriction=1.0, restitution=0.0,
                         rollingFriction=0.0, spinningFriction=0.0, physicsClientId=c)
        return float(shapes[0][3][0])

    def _is_spatial(self) -> bool:
        for j in self._idx:
            axis = np.asarray(p.getJointInfo(self.body, j, physicsClientId=self.client)[13])
            R = self._rotation(j)
            if np.linalg.norm(np.cross(R @ axis, E_Z)) > SPATIAL_AXIS_TOL:
                return True
        return False

    # --- state -----------------------------------------------------------------------
    @property
    def control_period(self) -> float:
        """T [s]."""
        return self.config.control_period

    @property
    def t(self) -> float:
        """Simulated time [s], an integer number of physics steps."""
        return self._steps * self.config.physics_step

    def _set_q(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        qd = np.zeros(self.n) if qd is None else qd
        for j, qj, vj in zip(self._idx, q, qd):
            p.resetJointState(self.body, j, float(qj), float(vj), physicsClientId=self.client)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True q (n,) [rad] and q' (n,) [rad/s]."""
        states = p.getJointStates(self.body, self._idx, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _joint_velocities(self) -> np.ndarray:
        """True q' (n,) [rad/s] alone (the physics loop's friction needs nothing else)."""
        return np.array([s[1] for s in p.getJointStates(self.body, self._idx, physicsClientId=self.client)])

    def _rotation(self, link: int) -> np.ndarray:
        orn = p.getLinkState(self.body, link, computeForwardKinematics=1, physicsClientId=self.client)[5]
        return np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)

    def tool_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tool origin x (3,) [m], its velocity x' (3,) [m/s], tool frame rotation R (3, 3)."""
        x, xd, R_com = self._tool_point()
        return x, np.array(xd), R_com @ self._R_com_tool

    def _tool_point(self) -> tuple[np.ndarray, list[float], np.ndarray]:
        """x (3,), x' (as 3 numbers) of the tool origin and the rotation of the tool's
        centre-of-mass frame (3, 3), from one getLinkState (the physics loop needs no more).
        x' = v_com + w x (x - com), written out (the same products as cross3)."""
        s = p.getLinkState(self.body, self.tool, computeLinkVelocity=1, computeForwardKinematics=1,
                           physicsClientId=self.client)
        com, R_com = np.asarray(s[0]), np.array(p.getMatrixFromQuaternion(s[1])).reshape(3, 3)
        x = com + R_com @ self._p_com_tool
        (d0, d1, d2), (v0, v1, v2), (w0, w1, w2) = (x - com).tolist(), s[6], s[7]
        return x, [v0 + (w1 * d2 - w2 * d1), v1 + (w2 * d0 - w0 * d2), v2 + (w0 * d1 - w1 * d0)], R_com

    def tool_jacobian(self, q: np.ndarray | None = None) -> np.ndarray:
        """J (3, n) = dx/dq of the tool origin at q (default: the current q)."""
        q = self.joint_state()[0] if q is None else np.asarray(q, dtype=float)
        zeros = [0.0] * self.n
        # PyBullet 3.2.7 takes the point in the link's URDF frame (its docs say the centre
        # of mass frame; test_plant_world checks this against Pinocchio): the origin is the tool.
        lin, _ = p.calculateJacobian(self.body, self.tool, [0.0, 0.0, 0.0], q.tolist(), zeros, zeros,
                                     physicsClientId=self.client)
        return np.asarray(lin)

    def _fk(self, q: np.ndarray) -> np.ndarray:
        self._set_q(q)
        return self.tool_state()[0]

    def reset(self) -> None:
        """Back to t = 0: q by inverse kinematics to the task point (initial.r_f, initial.r_p)
        at phi(0), zero velocity, zero held effort, noise re-seeded."""
        init = self.config.initial
        self._steps = 0
        self.x0 = self.plane.point(init.r_f, init.r_p, 0.0, init.z)
        self.q0 = solve_position_ik(self._fk, self.tool_jacobian, self.x0, np.array(init.q_guess))
        self._set_q(self.q0)
        self.surface.move_to(0.0)
        self.noise.reset()
        self.tau = np.zeros(self.n)

    # --- stepping --------------------------------------------------------------------
    def step(self, tau: np.ndarray) -> StepInfo:
        """Advance one control period holding ``tau`` (n,) [N m] (clipped to the effort limits)."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise ValueError(f'tau must be {self.n} finite values (joints {self.joint_names}), got {tau!r}')
        applied = np.clip(tau, -self.effort_limits, self.effort_limits)
        self.tau = applied
        cfg, c, body, idx = self.config, self.client, self.body, self._idx
        analytic = cfg.contact_model == 'analytic'
        disturbed = self.disturbance.active
        forces = applied.tolist()
        for _ in range(cfg.physics_steps_per_control):
            t = self._steps * cfg.physics_step             # self.t
            if not analytic:
                self.surface.move_to(t)
            if disturbed:
                forces = (applied - self.disturbance(t, self._joint_velocities())).tolist()
            p.setJointMotorControlArray(body, idx, p.TORQUE_CONTROL, forces=forces, physicsClientId=c)
            if analytic:
                x, xd, _ = self._tool_point()
                F_x, F_y, F_z, _, _ = self._contact_components(x, xd, t)
                if F_x or F_y or F_z:
                    p.applyExternalForce(body, self.tool, [-F_x, -F_y, -F_z], x.tolist(), p.WORLD_FRAME,
                                         physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
            self._steps += 1
        self.surface.move_to(self.t)
        return StepInfo(tau_applied=applied, saturated=np.abs(tau) > self.effort_limits)

    def set_surface_stiffness(self, k_e: float) -> None:
        """Change the true surface stiffness k_e [N/m] from now on (fault injection: a
        stiffness jump the controller is not told of)."""
        surface = dataclasses.replace(self.config.surface, k_e=float(k_e))
        self.config = dataclasses.replace(self.config, surface=surface)

    def _analytic(self, x: np.ndarray, xd, t: float):
        s = self.config.surface
        return analytic_contact(self.plane, x, xd, t, k_e=s.k_e, mu=s.mu, damping=s.damping,
                                v_eps=s.friction_velocity_eps)

    def _contact_components(self, x: np.ndarray, xd, t: float) -> tuple[float, float, float, float, float]:
        s = self.config.surface
        return contact_components(self.plane, x, xd, t, k_e=s.k_e, mu=s.mu, damping=s.damping,
                                  v_eps=s.friction_velocity_eps)

    def contact_force(self) -> tuple[np.ndarray, np.ndarray]:
        """True F (3,) [N] the tool exerts on the surface (world frame) and its moment (3,)
        [N m] about the tool origin, at the current state (pybullet model: the last step's)."""
        x, xd, _ = self._tool_point()
        return self._contact_force_at(x, xd)

    def _contact_force_at(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """contact_force for the tool origin's current x (3,), x' (3,)."""
        if self.config.contact_model == 'analytic':
            return self._analytic(x, xd, self.t).force, np.zeros(3)
        F, point = self.surface.contact_on_surface(self.body, self.tool)
        return F, (np.cross(point - x, F) if F.any() else np.zeros(3))

    def observe(self) -> Observation:
        """Sensor readings and ground truth at the current time (see the module docstring)."""
        t = self.t
        q, qd = self.joint_state()
        x, xd, R_com = self._tool_point()
        R = R_com @ self._R_com_tool
        F, moment = self._contact_force_at(x, xd)
        phi = self.plane.phi(t)
        r_f, r_p = self.plane.task_coordinates(x, t)
        truth = Truth(r_f=r_f, r_p=r_p, f_n=float(self.plane.normal(phi) @ F),
                      f_t=float(self.plane.tangent(phi) @ F), phi=float(phi), position=x,
                      spatial=self.spatial)
        return Observation(t=t, q=q, qd=self.noise.qd(qd), force=self.noise.force(R.T @ F),
                           torque=R.T @ moment, truth=truth)

    # --- lifetime --------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
