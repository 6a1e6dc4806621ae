"""What the RViz view shows, as pure geometry: the surface at phi(t), the measured and desired
normal force at the tool, the tool path and the arm's links (no rclpy; the visualizer node
turns these into visualization_msgs/Marker, :func:`render_markers` into a PNG).

Symbols (world frame ``world``, the plant's (33)-(34)): c (3,) [m] a point on the surface's
rotation axis (z = 0), phi [rad] the surface angle, n_hat = (-sin phi, cos phi, 0) the normal
to the free side, t_hat = (cos phi, sin phi, 0) the tangent, r_fe [m] the undeformed surface
r_f = n_hat . (x - c) = r_fe, x (3,) [m] the tool point, f_n [N] the normal force the tool
exerts on the surface (<= 0 in contact), f_nd [N] its desired value.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

KINDS = ('LINE_STRIP', 'LINE_LIST', 'ARROW', 'SPHERE_LIST', 'CUBE')
"""visualization_msgs/Marker types used here (the node maps them to the message constants)."""


@dataclass(frozen=True)
class MarkerSpec:
    """One marker in ``world``: ``kind`` of :data:`KINDS`; ``points`` (k, 3) [m] (for ARROW the
    tail and the tip; for CUBE unused); ``scale`` (3,) [m] as visualization_msgs reads it
    (LINE_*: x = line width; ARROW with points: shaft diameter, head diameter, head length;
    SPHERE_LIST and CUBE: size); ``color`` (r, g, b, a) in 0..1; CUBE: ``position`` (3,) [m]
    and ``yaw`` [rad] about world z."""

    ns: str
    kind: str
    points: np.ndarray
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'kind: {self.kind!r} must be one of {KINDS}')


@dataclass(frozen=True)
class SurfaceGeometry:
    """The plant's surface: ``center`` (2,) [m] of the rotation axis, ``r_fe`` [m] the
    undeformed face, ``r_p_range`` (2,) [m] the stretch of it drawn, ``depth`` [m] of the
    material slab drawn behind the face, ``height`` [m] of the slab (along z); phi_mean,
    phi_amplitude [rad], phi_omega [rad/s] of (33), for :meth:`phi` where no ground truth is."""

    center: tuple[float, float]
    r_fe: float
    r_p_range: tuple[float, float] = (-0.05, 0.35)
    depth: float = 0.02
    height: float = 0.01
    phi_mean: float = 0.0
    phi_amplitude: float = 0.0
    phi_omega: float = 0.0

    def phi(self, t: float) -> float:
        """phi(t) [rad] of (33)."""
        return self.phi_mean + self.phi_amplitude * np.cos(self.phi_omega * t)

    @classmethod
    def from_params(cls, params: Mapping[str, Any], **kw: Any) -> SurfaceGeometry:
        """From a node's flat parameters (``surface.center``, ``surface.r_fe``, ``surface.phi_*``):
        the plant's, or the controller's (which has no r_fe: 0 is drawn). ValueError naming a
        missing or bad field."""
        try:
            c = [float(v) for v in params['surface.center']]
            phi = {k: float(params[f'surface.{k}']) for k in ('phi_mean', 'phi_amplitude', 'phi_omega')}
        except KeyError as err:
            raise ValueError(f'surface: parameter {err} missing') from None
        if len(c) != 2 or not np.all(np.isfinite(c)):
            raise ValueError(f'surface.center: {params["surface.center"]!r} must be 2 finite numbers')
        return cls((c[0], c[1]), float(params.get('surface.r_fe', 0.0)), **phi, **kw)


def normal(phi: float) -> np.ndarray:
    """n_hat (3,) of (34)."""
    return np.array([-np.sin(phi), np.cos(phi), 0.0])


def tangent(phi: float) -> np.ndarray:
    """t_hat (3,) of (34)."""
    return np.array([np.cos(phi), np.sin(phi), 0.0])


def surface_line(geom: SurfaceGeometry, phi: float, z: float = 0.0) -> np.ndarray:
    """(2, 3) [m] end points of the undeformed face r_f = r_fe at angle ``phi`` and height z:
    c + r_fe n_hat + r_p t_hat for r_p at the ends of ``r_p_range``."""
    c = np.array([geom.center[0], geom.center[1], z])
    return np.array([c + geom.r_fe * normal(phi) + r_p * tangent(phi) for r_p in geom.r_p_range])


def surface_slab(geom: SurfaceGeometry, phi: float,
                 z: float = 0.0) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """The material behind the face as a box: centre (3,) [m], yaw [rad] (= phi: its x axis
    along t_hat) and size (along t_hat, along n_hat, along z) [m]."""
    lo, hi = geom.r_p_range
    c = np.array([geom.center[0], geom.center[1], z])
    centre = c + (geom.r_fe - geom.depth / 2) * normal(phi) + 0.5 * (lo + hi) * tangent(phi)
    return centre, float(phi), (hi - lo, geom.depth, geom.height)


def force_arrow(x: np.ndarray, f: float, phi: float, force_scale: float) -> np.ndarray:
    """(2, 3) [m] tail and tip of the arrow of the normal force f n_hat [N] the tool at ``x``
    exerts, ``force_scale`` [m/N] long per newton (a pressing force, f < 0, points into the
    surface)."""
    x = np.asarray(x, dtype=float)
    return np.array([x, x + force_scale * f * normal(phi)])


class ArmKinematics:
    """Joint origins and tool point of a URDF arm by forward kinematics (Pinocchio).

    ``joints``: the n joint names, the order of q; ``tool_frame``: the frame whose origin is
    the contact point. :meth:`points` (q) -> (n + 1, 3) [m]: each joint's origin from the
    base outwards, then the tool origin; :meth:`frame_rotation` (q, frame) -> R (3, 3), a URDF
    frame (default the tool's) in the world."""

    def __init__(self, urdf_path: str | Path, joints: Sequence[str], tool_frame: str = 'tool') -> None:
        import pinocchio as pin
        self._pin = pin
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        unknown = [j for j in joints if j not in names]
        if unknown or len(joints) != self.model.nq:
            raise ValueError(f'joints: {list(joints)!r} must name each of the URDF joints {names!r} once')
        if not self.model.existFrame(tool_frame):
            raise ValueError(f'tool_frame: {tool_frame!r} is not a frame of {urdf_path}')
        self._ids = [self.model.getJointId(j) for j in joints]
        self._order = sorted(range(len(joints)), key=lambda i: self.model.joints[self._ids[i]].idx_q)
        self._idx_q = np.array([self.model.joints[i].idx_q for i in self._ids])
        self._tool = self.model.getFrameId(tool_frame)

    def points(self, q: np.ndarray) -> np.ndarray:
        q_pin = np.zeros(self.model.nq)
        q_pin[self._idx_q] = np.asarray(q, dtype=float)
        self._pin.framesForwardKinematics(self.model, self.data, q_pin)
        chain = [self.data.oMi[self._ids[i]].translation for i in self._order]
        return np.array([*chain, self.data.oMf[self._tool].translation])

    def has_frame(self, frame: str) -> bool:
        return bool(self.model.existFrame(frame))

    def frame_rotation(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        self.points(q)
        return self.data.oMf[self._tool if frame is None else self.model.getFrameId(frame)].rotation.copy()


def normal_force(R_tool: np.ndarray, force_tool: np.ndarray, phi: float) -> float:
    """f_n = n_hat . (R_tool F) [N]: the normal component of the force F (3,) [N] the tool exerts
    on the surface, measured in the tool frame (the wrench), R_tool (3, 3) the tool frame in
    the world."""
    return float(normal(phi) @ (np.asarray(R_tool, dtype=float) @ np.asarray(force_tool, dtype=float)))


COLORS = {'surface': (0.55, 0.55, 0.6, 0.6), 'face': (0.1, 0.1, 0.1, 1.0), 'f_n': (0.85, 0.1, 0.1, 1.0),
          'f_nd': (0.1, 0.7, 0.2, 0.9), 'path': (0.2, 0.4, 0.9, 0.8), 'links': (0.95, 0.6, 0.1, 1.0),
          'joints': (0.2, 0.2, 0.2, 1.0)}


def scene(geom: SurfaceGeometry, phi: float, arm_points: np.ndarray, f_n: float | None, f_nd: float | None,
          path: np.ndarray, force_scale: float = 0.004, line_width: float = 0.004) -> list[MarkerSpec]:
    """Every marker of one frame: the surface slab (CUBE) and face (LINE_STRIP) at ``phi``, the
    links (LINE_LIST between consecutive ``arm_points`` (n + 1, 3), the last the tool) and
    joints (SPHERE_LIST), the measured ``f_n`` and desired ``f_nd`` normal force (ARROWs at the
    tool, None: not drawn), the tool ``path`` (k, 3) (LINE_STRIP, drawn from 2 points)."""
    pts = np.asarray(arm_points, dtype=float)
    centre, yaw, size = surface_slab(geom, phi)
    out = [MarkerSpec('surface', 'CUBE', np.zeros((0, 3)), size, COLORS['surface'], centre, yaw),
           MarkerSpec('surface_face', 'LINE_STRIP', surface_line(geom, phi), (line_width, 0, 0), COLORS['face']),
           MarkerSpec('links', 'LINE_LIST', np.repeat(pts, 2, axis=0)[1:-1], (2 * line_width, 0, 0), COLORS['links']),
           MarkerSpec('joints', 'SPHERE_LIST', pts, (0.02, 0.02, 0.02), COLORS['joints'])]
    for ns, f in (('f_nd', f_nd), ('f_n', f_n)):
        if f is not None and np.isfinite(f):
            out.append(MarkerSpec(ns, 'ARROW', force_arrow(pts[-1], f, phi, force_scale),
                                  (0.006, 0.014, 0.012) if ns == 'f_n' else (0.012, 0.02, 0.012), COLORS[ns]))
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) >= 2:
        out.append(MarkerSpec('tool_path', 'LINE_STRIP', path, (line_width / 2, 0, 0), COLORS['path']))
    return out


LABELS = {'surface': 'surface material at phi(t)', 'surface_face': 'surface r_f = r_fe',
          'links': 'links (forward kinematics)', 'joints': 'joints and tool', 'f_n': 'measured f_n',
          'f_nd': 'desired f_nd', 'tool_path': 'tool path'}


LW_PER_M = 600.0
"""[pt/m] matplotlib line width per metre of a marker's line width (scale.x), so widths keep
their proportions."""


def render_markers(markers: Sequence[MarkerSpec], path: str | Path, title: str = '',
                   extent: tuple[float, float, float, float] | None = None) -> Path:
    """Draw ``markers`` seen from above (world x right, y up) into the PNG ``path``, with the
    same geometry RViz draws; ``extent`` (x_min, x_max, y_min, y_max) [m] or fitted to the
    markers."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrow, Polygon
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=120)
    every = []
    for m in markers:
        color, label = m.color[:3], LABELS.get(m.ns, m.ns)
        alpha = m.color[3]
        if m.kind == 'CUBE':
            c, s = np.cos(m.yaw), np.sin(m.yaw)
            R = np.array([[c, -s], [s, c]])
            half = 0.5 * np.array(m.scale[:2])
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half @ R.T + m.position[:2]
            ax.add_patch(Polygon(corners, closed=True, color=color, alpha=alpha, label=label, lw=0))
            every.append(corners)
        elif m.kind == 'LINE_STRIP':
            ax.plot(m.points[:, 0], m.points[:, 1], color=color, alpha=alpha, label=label, lw=LW_PER_M * m.scale[0])
            every.append(m.points[:, :2])
        elif m.kind == 'LINE_LIST':
            for i in range(0, len(m.points) - 1, 2):
                ax.plot(m.points[i:i + 2, 0], m.points[i:i + 2, 1], color=color, alpha=alpha, lw=LW_PER_M * m.scale[0],
                        solid_capstyle='round', label=label if i == 0 else None)
            every.append(m.points[:, :2])
        elif m.kind == 'SPHERE_LIST':
            ax.scatter(m.points[:, 0], m.points[:, 1], s=40, color=color, alpha=alpha, zorder=5, label=label)
            every.append(m.points[:, :2])
        elif m.kind == 'ARROW':
            tail, tip = m.points[0, :2], m.points[1, :2]
            d = tip - tail
            if np.linalg.norm(d) > 0:
                ax.add_patch(FancyArrow(*tail, *d, width=m.scale[0], head_width=m.scale[1],
                                        head_length=min(m.scale[2], 0.9 * np.linalg.norm(d)),
                                        length_includes_head=True, color=color, alpha=alpha, label=label, zorder=6))
            every.append(m.points[:, :2])
    pts = np.vstack(every) if every else np.zeros((1, 2))
    if extent is None:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.05 * max(hi - lo) + 0.01
        extent = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect('equal')
    ax.set_xlabel('world x [m]')
    ax.set_ylabel('world y [m]')
    ax.grid(True, lw=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(loc='best', fontsize=7)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
