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
import math
import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pybullet as p

from vsa_shared.paths import resolve

from .config import WorldConfig
from .contact import analytic_contact, contact_constants, plane_contact
from .effects import JointDisturbance, SensorNoise, per_joint
from .ik import solve_position_ik
from .surface import E_Z, RotatingPlane
from .surface_body import SurfaceBody
from .time_terms import TimeTerms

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


class Reading(NamedTuple):
    """:meth:`World.read`: what :class:`Observation` holds, as plain numbers. ``t`` [s];
    ``q``, ``qd`` (n numbers) [rad], [rad/s] as measured (qd with noise); ``force``,
    ``torque`` (3 numbers) [N], [N m] in the tool frame, measured (force with noise);
    ``truth`` (r_f, r_p, f_n, f_t, phi) as in :class:`Truth`; ``position`` the tool origin
    x (3 numbers) [m]."""

    t: float
    q: list
    qd: list
    force: list
    torque: list
    truth: tuple
    position: list


@dataclass(frozen=True)
class StepInfo:
    """``tau_applied`` (n,) [N m]: the effort held over the step after the limits;
    ``saturated`` (n,) bool: where the command exceeded them."""

    tau_applied: np.ndarray
    saturated: np.ndarray


IDLE_CLIENTS_MAX = 4
"""Headless PyBullet clients a process keeps for its next Worlds (connecting costs about
12 ms, about as much as 100 control periods of the paper case)."""


class _Arm(NamedTuple):
    """The arm a closed World left loaded in its idle client: ``key`` (the resolved URDF
    path and the inertia_scale it was loaded with), ``body`` id and each link's
    ``original`` (mass [kg], local inertia diagonal [kg m^2]) as loaded. Only a World of the
    same key takes it: PyBullet's calculateMassMatrix and calculateInverseDynamics keep the
    masses a body had at their first call, so a body rescaled afterwards would answer them
    with the old ones."""

    key: tuple
    body: int
    original: tuple[tuple[float, tuple[float, ...]], ...]


_idle_clients: list[tuple[int, int, _Arm | None]] = []   # (process id, client, arm kept) of closed Worlds


def _release(client: int, arm: _Arm | None) -> None:
    """Disconnect a closed World's headless client, or keep it for the next World of this
    process: with ``arm`` (the World's only body) still loaded, since loading the URDF again
    is most of a World's set-up (the next World of that URDF sets every property of it
    again), else emptied (resetSimulation: no bodies, the engine's defaults)."""
    if len(_idle_clients) < IDLE_CLIENTS_MAX and p.getConnectionInfo(client)['connectionMethod'] == p.DIRECT:
        if arm is None:
            p.resetSimulation(physicsClientId=client)
        _idle_clients.append((os.getpid(), client, arm))
    else:
        p.disconnect(physicsClientId=client)


def _connect(gui: bool, key: tuple) -> tuple[int, _Arm | None]:
    """A PyBullet client: the GUI when asked for and a display exists, else headless
    (DIRECT), an idle one of this process when there is one (a forked child never takes
    its parent's), preferably one holding the arm of ``key`` (then returned with it; an
    idle client holding another arm is emptied)."""
    if not gui:
        mine = [entry for entry in _idle_clients if entry[0] == os.getpid()]
        match = next((e for e in reversed(mine) if e[2] is not None and e[2].key == key), None)
        for entry in ([match] if match else []) + [e for e in reversed(mine) if e is not match]:
            _idle_clients.remove(entry)
            _, client, arm = entry
            if not p.isConnected(client):
                continue
            if arm is not None and arm.key != key:
                p.resetSimulation(physicsClientId=client)
                arm = None
            return client, arm
        _idle_clients[:] = [e for e in _idle_clients if e[0] == os.getpid()]
    if gui and (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
        client = p.connect(p.GUI)
        p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
        p.resetDebugVisualizerCamera(cameraDistance=1.2, cameraYaw=0.0, cameraPitch=-89.0,
                                     cameraTargetPosition=[-0.1, 0.1, 0.0], physicsClientId=client)
        return client, None
    if gui:
        _log.warning('gui requested but no display found; running PyBullet headless (DIRECT)')
    return p.connect(p.DIRECT), None


class World:
    """One PyBullet client owning the arm and the surface; see the module docstring.

    Attributes read by users: ``joint_names`` (n movable joints, URDF order, the order of
    every joint array here), ``link_names`` (PyBullet links, the order of
    ``inertia_scale``), ``effort_limits`` (n,) [N m], ``n``, ``spatial``, ``plane``
    (:class:`~vsa_plant_sim.surface.RotatingPlane`), ``q0`` (n,) and ``x0`` (3,) the
    initial state, ``tau`` (n,) the effort applied over the last step, ``client`` and
    ``body`` (PyBullet ids, for tests and benchmarks).

    The arm's joint and tool link states are read from PyBullet once per physics state
    (``observe`` and the first physics step of the next ``step`` share one reading): a
    change made to the arm through ``client`` and ``body`` behind the World's back is not
    seen before the next physics step.
    """

    def __init__(self, config: WorldConfig) -> None:
        self.config = cfg = config
        key = (str(resolve(cfg.robot_description_file)), tuple(cfg.inertia_scale))
        self.client, kept = _connect(cfg.gui, key)
        try:
            self._build(cfg, key, kept)
        except BaseException:
            p.disconnect(physicsClientId=self.client)
            raise
        self.reset()

    # --- construction ----------------------------------------------------------------
    def _build(self, cfg: WorldConfig, key: tuple, kept: _Arm | None) -> None:
        c = self.client
        p.setRealTimeSimulation(0, physicsClientId=c)
        p.setTimeStep(cfg.physics_step, physicsClientId=c)
        p.setGravity(*cfg.gravity, physicsClientId=c)
        if kept is None:
            self.body = p.loadURDF(key[0], useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                                   physicsClientId=c)
            original = tuple((d[0], tuple(d[2])) for d in (p.getDynamicsInfo(self.body, link, physicsClientId=c)
                                                            for link in range(-1, p.getNumJoints(self.body,
                                                                                                 physicsClientId=c))))
            kept = _Arm(key, self.body, original)
        self.body, self._arm = kept.body, kept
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
        # R_com p_com_tool with one non-zero entry p_a is the column R_com[:, a] times p_a,
        # whatever order a matrix product sums in (the other products are exact zeros); the
        # tool frame is the centre-of-mass frame when R_com_tool is the identity
        axes = np.flatnonzero(self._p_com_tool)
        self._p_axis = (int(axes[0]), float(self._p_com_tool[axes[0]])) if axes.size == 1 else None
        self._tool_is_com_frame = bool(np.array_equal(self._R_com_tool, np.eye(3)))
        scale = per_joint('inertia_scale', cfg.inertia_scale, len(self.link_names))
        for link, s in enumerate(scale):        # (original[0] is the base, link -1)
            mass, inertia = self._arm.original[link + 1]
            p.changeDynamics(self.body, link, mass=mass * s, localInertiaDiagonal=[v * s for v in inertia],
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
        # the surface body: for Bullet's contact, to be seen, or on request (the analytic
        # contact never touches it, and stepping it costs about as much as stepping the arm)
        self.surface: SurfaceBody | None = (SurfaceBody(c, cfg.surface, self.plane, collide=collide,
                                                        face_offset=radius)
                                            if collide or cfg.gui or cfg.surface_body else None)
        self.disturbance = JointDisturbance(cfg, n)
        self.noise = SensorNoise(cfg.noise, n)
        self.spatial = self._is_spatial()
        # what every physics step needs, as plain numbers
        self._h, self._K = cfg.physics_step, cfg.physics_steps_per_control
        self._analytic_model = cfg.contact_model == 'analytic'
        self._terms = TimeTerms(self.plane, self._h, self.disturbance)
        self._contact = self._contact_constants()
        self._tau_lo = (-self.effort_limits).tolist()
        self._tau_hi = self.effort_limits.tolist()
        self._c3 = self.plane.c
        self._version = 0                         # + 1 at every change of the arm's state
        self._joints_read: tuple[int, tuple] = (-1, ())
        self._link_read: tuple[int, tuple] = (-1, ())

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
        return self._steps * self._h

    def _set_q(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        qd = np.zeros(self.n) if qd is None else qd
        for j, qj, vj in zip(self._idx, q, qd):
            p.resetJointState(self.body, j, float(qj), float(vj), physicsClientId=self.client)
        self._version += 1

    def _joint_states(self) -> tuple:
        """PyBullet's getJointStates of the movable joints, read once per physics state."""
        version, states = self._joints_read
        if version != self._version:
            states = p.getJointStates(self.body, self._idx, physicsClientId=self.client)
            self._joints_read = (self._version, states)
        return states

    def _link_state(self) -> tuple:
        """PyBullet's getLinkState of the tool (velocity, forward kinematics), read once per
        physics state."""
        version, state = self._link_read
        if version != self._version:
            state = p.getLinkState(self.body, self.tool, 1, 1, physicsClientId=self.client)
            self._link_read = (self._version, state)
        return state

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True q (n,) [rad] and q' (n,) [rad/s]."""
        states = self._joint_states()
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _rotation(self, link: int) -> np.ndarray:
        orn = p.getLinkState(self.body, link, computeForwardKinematics=1, physicsClientId=self.client)[5]
        return np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)

    def tool_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tool origin x (3,) [m], its velocity x' (3,) [m/s], tool frame rotation R (3, 3)."""
        s = self._link_state()
        x, xd = self._tool_origin(s)
        return np.array(x), np.array(xd), self._tool_rotation(s)

    def _tool_origin(self, s: tuple) -> tuple[list[float], list[float]]:
        """x, x' (3 numbers each) of the tool origin from the tool's link state ``s``:
        x = com + R_com p_com_tool, x' = v_com + w x (x - com), written out (the same
        products as cross3)."""
        com = s[0]
        if self._p_axis is None:
            y = (np.array(p.getMatrixFromQuaternion(s[1])).reshape(3, 3) @ self._p_com_tool).tolist()
        else:
            a, p_a = self._p_axis
            R = p.getMatrixFromQuaternion(s[1])           # row-major
            y = (R[a] * p_a, R[3 + a] * p_a, R[6 + a] * p_a)
        x0, x1, x2 = com[0] + y[0], com[1] + y[1], com[2] + y[2]
        d0, d1, d2 = x0 - com[0], x1 - com[1], x2 - com[2]
        (v0, v1, v2), (w0, w1, w2) = s[6], s[7]
        return [x0, x1, x2], [v0 + (w1 * d2 - w2 * d1), v1 + (w2 * d0 - w0 * d2), v2 + (w0 * d1 - w1 * d0)]

    def _tool_rotation(self, s: tuple) -> np.ndarray:
        """R (3, 3) of the tool frame from the tool's link state ``s``: R_com R_com_tool."""
        R_com = np.array(p.getMatrixFromQuaternion(s[1])).reshape(3, 3)
        return R_com if self._tool_is_com_frame else R_com @ self._R_com_tool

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
        if self.surface is not None:
            self.surface.move_to(0.0)
        self.noise.reset()
        self.tau = np.zeros(self.n)

    # --- stepping --------------------------------------------------------------------
    def step(self, tau: np.ndarray) -> StepInfo:
        """Advance one control period holding ``tau`` (n,) [N m] (clipped to the effort limits).

        Before each of the K physics steps at t_i: the surface is set to phi(t_i) (PyBullet
        contact), the held effort minus f~(t_i, q') goes to the joints, and (analytic contact)
        -F of (8), (35) is applied at the tool origin. Plain numbers throughout, the time-only
        terms from :class:`~vsa_plant_sim.time_terms.TimeTerms`."""
        u = np.asarray(tau, dtype=float)
        tau_l = u.tolist() if u.shape == (self.n,) else None
        if tau_l is None or not all(map(math.isfinite, tau_l)):
            raise ValueError(f'tau must be {self.n} finite values (joints {self.joint_names}), got {u!r}')
        applied_l = [min(max(v, lo), hi) for v, lo, hi in zip(tau_l, self._tau_lo, self._tau_hi)]
        applied = self.tau = np.array(applied_l)
        saturated = np.array([abs(v) > hi for v, hi in zip(tau_l, self._tau_hi)])
        c, body, idx, tool, contact = self.client, self.body, self._idx, self.tool, self._contact
        analytic, disturbance = self._analytic_model, self.disturbance
        disturbed = disturbance.active
        K, i0 = self._K, self._steps
        j0 = i0 - self._terms.cover(i0, K + 1)                 # physics step i0 + k is at j0 + k
        phis, rates, periodic = self._terms.phi, self._terms.phi_dot, self._terms.periodic
        forces, subtract, origin = applied_l, disturbance.subtract_from_states, self._tool_origin
        # PyBullet's functions looked up once per period, physicsClientId passed positionally
        get_joints, get_link, set_effort = p.getJointStates, p.getLinkState, p.setJointMotorControlArray
        push, integrate, torque_control, world_frame = p.applyExternalForce, p.stepSimulation, p.TORQUE_CONTROL, \
            p.WORLD_FRAME
        # the state at the period's start may have been read already (observe, read)
        states = self._joint_states() if disturbed else ()
        link = self._link_state() if analytic else ()
        for j in range(j0, j0 + K):
            if not analytic:                                    # (the pybullet model has the body)
                self.surface.set_angle(phis[j], rates[j])
            if disturbed:
                if j != j0:
                    states = get_joints(body, idx, c)
                forces = subtract(applied_l, states, periodic[j])
            set_effort(body, idx, torque_control, forces=forces, physicsClientId=c)
            if analytic:
                x, xd = origin(link if j == j0 else get_link(body, tool, 1, 1, c))
                F_x, F_y, F_z, _, _ = plane_contact(contact, phis[j], rates[j], x, xd)
                if F_x or F_y or F_z:
                    push(body, tool, [-F_x, -F_y, -F_z], x, world_frame, c)
            integrate(c)
        self._steps += K
        self._version += K                                     # the readings above are stale now
        if self.surface is not None:
            self.surface.set_angle(phis[j0 + K], rates[j0 + K])
        return StepInfo(tau_applied=applied, saturated=saturated)

    def set_surface_stiffness(self, k_e: float) -> None:
        """Change the true surface stiffness k_e [N/m] from now on (fault injection: a
        stiffness jump the controller is not told of)."""
        surface = dataclasses.replace(self.config.surface, k_e=float(k_e))
        self.config = dataclasses.replace(self.config, surface=surface)
        self._contact = self._contact_constants()

    def _contact_constants(self) -> tuple[float, ...]:
        s = self.config.surface
        return contact_constants(self.plane, k_e=s.k_e, mu=s.mu, damping=s.damping, v_eps=s.friction_velocity_eps)

    def _analytic(self, x: np.ndarray, xd, t: float):
        s = self.config.surface
        return analytic_contact(self.plane, x, xd, t, k_e=s.k_e, mu=s.mu, damping=s.damping,
                                v_eps=s.friction_velocity_eps)

    def contact_force(self) -> tuple[np.ndarray, np.ndarray]:
        """True F (3,) [N] the tool exerts on the surface (world frame) and its moment (3,)
        [N m] about the tool origin, at the current state (pybullet model: the last step's)."""
        x, xd = self._tool_origin(self._link_state())
        return self._contact_force_at(np.array(x), xd)

    def _contact_force_at(self, x: np.ndarray, xd) -> tuple[np.ndarray, np.ndarray]:
        """contact_force for the tool origin's current x (3,), x' (3 numbers)."""
        if self._analytic_model:
            return self._analytic(x, xd, self.t).force, np.zeros(3)
        F, point = self.surface.contact_on_surface(self.body, self.tool)
        return F, (np.cross(point - x, F) if F.any() else np.zeros(3))

    def read(self) -> Reading:
        """The sensor readings and ground truth at the current time as plain numbers (what
        :meth:`observe` wraps into arrays; the fast runner and the plant node's hot path read
        this). The tool-frame force is R^T F and the task coordinates n_hat . d, t_hat . d
        summed term by term in index order, the same numbers every time."""
        i = self._steps
        t = i * self._h                                         # self.t
        j = i - self._terms.cover(i, 1)
        phi = self._terms.phi[j]
        states = self._joint_states()
        q, qd = [s[0] for s in states], [s[1] for s in states]
        s = self._link_state()
        x, xd = self._tool_origin(s)
        if self._analytic_model:
            F_x, F_y, F_z, _, _ = plane_contact(self._contact, phi, self._terms.phi_dot[j], x, xd)
            M = (0.0, 0.0, 0.0)
        else:
            F_a, M_a = self._contact_force_at(np.array(x), xd)
            (F_x, F_y, F_z), M = F_a.tolist(), M_a.tolist()
        R = p.getMatrixFromQuaternion(s[1]) if self._tool_is_com_frame else self._tool_rotation(s).ravel().tolist()
        # R^T v for a row-major R: column i of R dotted with v
        force = [R[i] * F_x + R[3 + i] * F_y + R[6 + i] * F_z for i in range(3)]
        torque = [R[i] * M[0] + R[3 + i] * M[1] + R[6 + i] * M[2] for i in range(3)]
        sin_phi, cos_phi = math.sin(phi), math.cos(phi)
        c = self._c3
        d0, d1, d2 = x[0] - c[0], x[1] - c[1], x[2] - c[2]
        # n_hat = (-sin phi, cos phi, 0), t_hat = (cos phi, sin phi, 0)
        truth = (-sin_phi * d0 + cos_phi * d1 + 0.0 * d2, cos_phi * d0 + sin_phi * d1 + 0.0 * d2,
                 -sin_phi * F_x + cos_phi * F_y + 0.0 * F_z, cos_phi * F_x + sin_phi * F_y + 0.0 * F_z, phi)
        return Reading(t, q, self.noise.qd_values(qd), self.noise.force_values(force), torque, truth, x)

    def observe(self) -> Observation:
        """Sensor readings and ground truth at the current time (see the module docstring):
        :meth:`read` as arrays and a :class:`Truth`."""
        r = self.read()
        r_f, r_p, f_n, f_t, phi = r.truth
        truth = Truth(r_f=r_f, r_p=r_p, f_n=f_n, f_t=f_t, phi=phi, position=np.array(r.position),
                      spatial=self.spatial)
        return Observation(t=r.t, q=np.array(r.q), qd=np.array(r.qd), force=np.array(r.force),
                           torque=np.array(r.torque), truth=truth)

    # --- lifetime --------------------------------------------------------------------
    def close(self) -> None:
        """Release the PyBullet client (idempotent): a GUI client is disconnected, a headless
        one emptied and kept for the process's next World (:data:`IDLE_CLIENTS_MAX`)."""
        if self.client >= 0:
            _release(self.client, self._arm if self.surface is None else None)
            self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
