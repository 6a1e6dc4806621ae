"""The plant, the controller and (optionally) the recorder of vsa_control, for a colcon install.

    ros2 launch vsa_control vsa.launch.py                                  # paper case 1, lockstep, until Ctrl-C
    ros2 launch vsa_control vsa.launch.py params:=paper_case2 duration:=4.0
    ros2 launch vsa_control vsa.launch.py params:=realtime_case1 record:=runs/rt.npz
    ros2 launch vsa_control vsa.launch.py params_file:=my_params.yaml mode:=realtime

The same nodes and parameters as ``vsa_launch``: each node reads its own section of one
params file (``share/vsa_control/config/<params>.yaml``, or ``params_file``), and the
arguments override single parameters the way ``vsa_launch``'s options do. All nodes start
at once: the plant waits (``start_timeout``) until the controller, and with ``record`` the
recorder, are matched before its first step. When the plant ends (``duration`` simulated
seconds reached, or it fails) the launch shuts the other nodes down.
"""
from pathlib import Path

import yaml

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'vsa_control'
MODES = ('lockstep', 'realtime')

ARGUMENTS = (
    ('params', 'paper_case1', 'shipped params name: share/vsa_control/config/<params>.yaml '
                              '(paper_case1, paper_case2, paper_case3, realtime_case1)'),
    ('params_file', '', 'a params file path; when set it is used instead of params'),
    ('mode', '', "plant loop: lockstep | realtime (empty: the params file's)"),
    ('duration', '', 'simulated seconds, then the plant ends and the launch shuts down (empty: the params '
                     "file's; 0 = until Ctrl-C)"),
    ('record', '', 'path of a recording (.npz and .csv) written by the recorder (empty: no recorder)'),
    ('gui', 'false', 'show the PyBullet GUI (needs a display)'),
    ('markers', 'false', 'also start vsa_visualizer (robot_description and RViz markers)'),
    ('namespace', '', 'run the whole loop under this namespace (its sim clock too: <namespace>/clock), so '
                      'several loops share one graph'),
)


def _nodes(context, *args, **kwargs):
    """The node actions, built once the arguments are known (overrides only where given)."""
    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    name = arg('params') if arg('params').endswith('.yaml') else arg('params') + '.yaml'
    shipped = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', name])
    params_file = arg('params_file') or shipped.perform(context)
    if not Path(params_file).is_file():
        raise ValueError(f'params: {params_file!r} is not a file (params: a name of share/{PACKAGE}/config, '
                         'or params_file: a path)')
    params_file = str(Path(params_file).resolve())
    mode, duration, record, gui = arg('mode'), arg('duration'), arg('record'), arg('gui').lower()
    markers, ns = arg('markers').lower(), arg('namespace').strip('/')
    if markers not in ('true', 'false'):
        raise ValueError(f"markers: {markers!r} must be true or false")
    if mode and mode not in MODES:
        raise ValueError(f"mode: {mode!r} must be one of {', '.join(MODES)} (or empty)")
    if gui not in ('true', 'false'):
        raise ValueError(f"gui: {gui!r} must be true or false")

    plant_overrides = {'gui': gui == 'true'}
    if mode:
        plant_overrides['mode'] = mode
    if duration:
        try:
            plant_overrides['duration'] = float(duration)
        except ValueError:
            raise ValueError(f'duration: {duration!r} must be a number of simulated seconds >= 0') from None
    controller_overrides = {'mode': mode} if mode else {}
    observers = int(bool(record)) + int(markers == 'true')
    if observers:      # the lockstep plant also waits for the recorder and the visualizer
        plant_overrides['wait_for_observers'] = float(observers)
        controller_overrides['wait_for_state_subscribers'] = float(observers)
    # each node gets its own section as a dictionary, so a namespaced node finds it too
    sections = {str(k).rsplit('/', 1)[-1]: (v or {}).get('ros__parameters', {})
                for k, v in (yaml.safe_load(Path(params_file).read_text()) or {}).items()}
    remap = [('/clock', f'/{ns}/clock')] if ns else []

    plant = Node(package=PACKAGE, executable='vsa_plant_sim', name='vsa_plant_sim', output='screen',
                 parameters=[sections.get('vsa_plant_sim', {}), plant_overrides], namespace=ns, remappings=remap)
    controller = Node(package=PACKAGE, executable='vsa_controller', name='vsa_controller', output='screen',
                      parameters=[sections.get('vsa_controller', {}), controller_overrides], namespace=ns,
                      remappings=remap)
    actions = [controller, plant]
    if record:
        record = str(Path(record).expanduser().resolve().with_suffix('.npz'))
        actions.append(Node(package=PACKAGE, executable='vsa_recorder', name='vsa_recorder', output='screen',
                            parameters=[{'output': record, 'scenario': Path(params_file).stem,
                                         'params_file': params_file}], namespace=ns, remappings=remap))
    if markers == 'true':
        actions.append(Node(package=PACKAGE, executable='vsa_visualizer', name='vsa_visualizer', output='screen',
                            parameters=[{'params_file': params_file}], namespace=ns, remappings=remap))
    actions.append(RegisterEventHandler(OnProcessExit(
        target_action=plant, on_exit=[EmitEvent(event=Shutdown(reason='vsa_plant_sim ended'))])))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
