"""Visualizer node ``vsa_visualizer``: the run in RViz (frame ``world``).

Publishes ``robot_description`` (std_msgs/String, reliable, transient local: a late RViz or
robot_state_publisher gets it; the URDF text) and, at ``rate`` Hz, ``~/markers``
(visualization_msgs/MarkerArray) from the newest messages only (decimated, one FK per frame):
the surface at phi(t) (CUBE of material and LINE_STRIP of its face), the measured f_n and
desired f_nd normal force as ARROWs at the tool, the tool path (LINE_STRIP of the last
``path_length`` frames) and the links (LINE_LIST, joints as SPHERE_LIST) from the model's
forward kinematics of ``joint_states``. Geometry: :mod:`vsa_tools.markers`.

Subscribes (best effort, newest only: a slow viewer never slows the loop) ``joint_states``,
``vsa_plant_sim/ground_truth`` (phi; without it phi(t) of (33) at the joint state's stamp),
``ft_sensor/wrench`` (the measured f_n = n_hat . R F, F the force the tool exerts on the
surface as the plant publishes it, R its frame_id's rotation, a URDF frame; without it the
controller's f_n0) and ``vsa_controller/state``
(f_nd = f_n0 - e_f0). Like the recorder, it reads joint_states, ground_truth and the wrench:
the launcher counts both among the observers the lockstep plant waits for. Names relative.

Parameters: ``params_file`` (the scenario: URDF, joints, tool frame and surface from its
vsa_plant_sim section, else its vsa_controller section), ``rate`` [Hz], ``path_length``,
``force_scale`` [m/N], ``publish_robot_description`` (false when robot_state_publisher
publishes it).

    python -m vsa_tools.visualizer --ros-args -p params_file:=config/paper_case1.yaml
"""
from __future__ import annotations

import sys
from collections import deque
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import Point, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from vsa_shared.paths import resolve
from vsa_shared.signals import StopFlag

from .fast_run import load_params
from .markers import ArmKinematics, MarkerSpec, SurfaceGeometry, normal_force, scene

NODE_NAME = 'vsa_visualizer'
READY = 'vsa_visualizer ready'
FRAME = 'world'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
TYPES = {k: getattr(Marker, k) for k in ('LINE_STRIP', 'LINE_LIST', 'ARROW', 'SPHERE_LIST', 'CUBE')}
PARAMS = (('params_file', 'package://vsa_control/config/paper_case1.yaml',
           'scenario params file: URDF, joints, tool frame, surface geometry'),
          ('rate', 30.0, 'marker frames per second [Hz], > 0'),
          ('path_length', 300, 'frames of tool path kept, >= 2'),
          ('force_scale', 0.004, 'arrow length per newton of normal force [m/N], > 0'),
          ('publish_robot_description', True, 'publish the URDF on robot_description'))


def to_marker(spec: MarkerSpec, marker_id: int) -> Marker:
    """visualization_msgs/Marker of a :class:`~vsa_tools.markers.MarkerSpec` in ``world``."""
    m = Marker(ns=spec.ns, id=marker_id, type=TYPES[spec.kind], action=Marker.ADD)
    m.header.frame_id = FRAME
    m.pose.orientation.w = 1.0
    if spec.kind == 'CUBE':
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in spec.position)
        m.pose.orientation.z, m.pose.orientation.w = float(np.sin(spec.yaw / 2)), float(np.cos(spec.yaw / 2))
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
    m.color = ColorRGBA(r=spec.color[0], g=spec.color[1], b=spec.color[2], a=spec.color[3])
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in spec.points]
    return m


VALID = {'rate': lambda v: v > 0 and np.isfinite(v), 'path_length': lambda v: v >= 2,
         'force_scale': lambda v: v > 0 and np.isfinite(v)}


def _check(name: str, value: Any) -> None:
    """ValueError naming the parameter when ``value`` is out of its range."""
    if name in VALID and not VALID[name](value):
        text = next(t for n, _, t in PARAMS if n == name)
        raise ValueError(f'{name}: {value!r} is out of range ({text})')


class VisualizerNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._setup()
        except BaseException:   # a bad parameter: release the node
            self.destroy_node()
            raise

    def _setup(self) -> None:
        v = {name: self.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True)).value
             for name, default, text in PARAMS}
        for name, value in v.items():
            _check(name, value)
        params = load_params(v['params_file'])
        section = params.get('vsa_plant_sim') or params.get('vsa_controller') or {}
        try:
            urdf = resolve(section['robot_description_file'])
            self.joints = list(section['joints'])
            tool = section.get('tool_frame', 'tool')
        except KeyError as err:
            raise ValueError(f'params_file: {v["params_file"]!r} has no {err} for vsa_plant_sim or '
                             'vsa_controller') from None
        self.arm = ArmKinematics(urdf, self.joints, tool)
        self.geom = SurfaceGeometry.from_params(section)
        self.force_scale = float(v['force_scale'])
        self.path: deque[np.ndarray] = deque(maxlen=int(v['path_length']))
        self._js: JointState | None = None
        self._phi: float | None = None
        self._f: tuple[float, float] | None = None      # the controller's f_n, f_nd [N]
        self._wrench: tuple[str, np.ndarray] | None = None   # frame_id, F (3,) [N] in it
        self._drawn_stamp: tuple[int, int] | None = None
        self.frames = 0
        if v['publish_robot_description']:
            self._pub_urdf = self.create_publisher(String, 'robot_description', LATCHED)
            self._pub_urdf.publish(String(data=urdf.read_text()))
        self._pub = self.create_publisher(MarkerArray, '~/markers', 10)
        self.create_subscription(JointState, 'joint_states', self._on_js, NEWEST)
        self.create_subscription(JointState, 'vsa_plant_sim/ground_truth', self._on_truth, NEWEST)
        self.create_subscription(JointState, 'vsa_controller/state', self._on_state, NEWEST)
        self.create_subscription(WrenchStamped, 'ft_sensor/wrench', self._on_wrench, NEWEST)
        self.create_timer(1.0 / float(v['rate']), self._draw)
        self.get_logger().info(f'{READY}: {urdf.name}, markers on {self.resolve_topic_name("~/markers")} '
                               f'at {v["rate"]:g} Hz')

    def _on_js(self, msg: JointState) -> None:
        self._js = msg

    def _on_truth(self, msg: JointState) -> None:
        if 'phi' in msg.name:
            self._phi = float(msg.position[list(msg.name).index('phi')])

    def _on_wrench(self, msg: WrenchStamped) -> None:
        if not self.arm.has_frame(msg.header.frame_id):
            self.get_logger().warning(f'wrench frame {msg.header.frame_id!r} is not a URDF frame: not drawn',
                                      throttle_duration_sec=10.0)
            return
        f = msg.wrench.force
        self._wrench = (msg.header.frame_id, np.array([f.x, f.y, f.z]))

    def _on_state(self, msg: JointState) -> None:
        names = list(msg.name)
        if 'f_n0' in names and 'e_f0' in names:
            f_n, e_f = msg.position[names.index('f_n0')], msg.position[names.index('e_f0')]
            self._f = (float(f_n), float(f_n - e_f))

    def markers(self) -> list[MarkerSpec] | None:
        """The markers of the newest joint state (None before one that names every joint)."""
        js = self._js
        if js is None:
            return None
        names = list(js.name)
        try:
            q = np.array([js.position[names.index(j)] for j in self.joints])
        except (ValueError, IndexError):
            return None
        stamp = (js.header.stamp.sec, js.header.stamp.nanosec)
        pts = self.arm.points(q)
        if stamp != self._drawn_stamp:
            self.path.append(pts[-1])
            self._drawn_stamp = stamp
        phi = self._phi if self._phi is not None else self.geom.phi(stamp[0] + 1e-9 * stamp[1])
        f_n, f_nd = self._f if self._f is not None else (None, None)
        if self._wrench is not None:   # measured: straight from the sensor
            f_n = normal_force(self.arm.frame_rotation(q, self._wrench[0]), self._wrench[1], phi)
        return scene(self.geom, phi, pts, f_n, f_nd, np.array(self.path), self.force_scale)

    def _draw(self) -> None:
        specs = self.markers()
        if specs is None:
            return
        self._pub.publish(MarkerArray(markers=[to_marker(s, i) for i, s in enumerate(specs)]))
        self.frames += 1


def main(args: list[str] | None = None) -> int:
    """Entry point (``vsa_visualizer --ros-args -p params_file:=...``)."""
    if args is None and any(a in ('-h', '--help') for a in sys.argv[1:]):
        print(__doc__)
        return 0
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node, code = None, 0
    executor = SingleThreadedExecutor()
    try:
        with StopFlag() as stop:
            node = VisualizerNode()
            executor.add_node(node)
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as err:
        print(f'[{NODE_NAME}] {err}', file=sys.stderr)
        code = 1
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
