"""launch/vsa.launch.py: read as source (the launch library is not installed here), and run
against a minimal recording stand-in of the few launch / launch_ros names it uses, to check
which nodes it starts with which parameters; setup.py installs it.

The stand-in records constructor arguments only; that the real API takes them is checked
by the source test against the names and keywords of the Jazzy launch / launch_ros API.
"""
from __future__ import annotations

import ast
import importlib.util
import runpy
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml
import setuptools

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'vsa.launch.py'
ARGUMENTS = {'params', 'params_file', 'mode', 'duration', 'record', 'gui', 'markers', 'namespace'}
JAZZY_API = {
    'launch': {'LaunchDescription'},
    'launch.actions': {'DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler'},
    'launch.event_handlers': {'OnProcessExit'},
    'launch.events': {'Shutdown'},
    'launch.substitutions': {'LaunchConfiguration', 'PathJoinSubstitution'},
    'launch_ros.actions': {'Node'},
    'launch_ros.substitutions': {'FindPackageShare'},
}
"""The names the launch file may import, where the Jazzy API defines them."""
NODE_KEYWORDS = {'package', 'executable', 'name', 'namespace', 'output', 'parameters', 'arguments', 'remappings'}


def setup_kwargs(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The keyword arguments setup.py passes to setuptools.setup (run from the repository root)."""
    seen: dict[str, Any] = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kw: seen.update(kw))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / 'setup.py'))
    return seen


def console_scripts(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    return {name.strip(): target.strip() for name, _, target in
            (line.partition('=') for line in setup_kwargs(monkeypatch)['entry_points']['console_scripts'])}


def test_setup_installs_the_launch_file_under_share_launch(monkeypatch: pytest.MonkeyPatch) -> None:
    data_files = dict(setup_kwargs(monkeypatch)['data_files'])
    assert data_files['share/vsa_control/launch'] == ['launch/vsa.launch.py']
    assert 'share/vsa_control/config' in data_files  # beside the params files it reads


def test_the_launch_file_uses_only_the_jazzy_api_and_shipped_executables(monkeypatch: pytest.MonkeyPatch) -> None:
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module.split('.')[0] in ('launch', 'launch_ros'):
            assert {a.name for a in node.names} <= JAZZY_API[node.module], node.module
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)]
    nodes = [c for c in calls if c.func.id == 'Node']
    executables = set()
    for call in nodes:
        keywords = {k.arg: k.value for k in call.keywords}
        assert set(keywords) <= NODE_KEYWORDS and not call.args
        executables.add(ast.literal_eval(keywords['executable']))
        assert ast.literal_eval(keywords['name']) == ast.literal_eval(keywords['executable'])
    scripts = console_scripts(monkeypatch)
    assert executables == {'vsa_plant_sim', 'vsa_controller', 'vsa_recorder', 'vsa_visualizer'}
    assert executables <= set(scripts)
    assert scripts['vsa_recorder'] == 'vsa_tools.recorder:main'


# --- a recording stand-in of the launch API, enough to run the launch file's own logic ---

class _Recorded:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return context[self.args[0]]


class _PathJoin(_Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return '/'.join(p if isinstance(p, str) else p.perform(context) for p in self.args[0])


class _FindPackageShare(_Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return str(ROOT)  # the source tree holds config/ like an installed share directory


def _stand_in() -> dict[str, types.ModuleType]:
    names = {'LaunchConfiguration': _LaunchConfiguration, 'PathJoinSubstitution': _PathJoin,
             'FindPackageShare': _FindPackageShare}
    modules = {}
    for module, members in JAZZY_API.items():
        mod = types.ModuleType(module)
        for member in members:
            setattr(mod, member, names.get(member) or type(member, (_Recorded,), {}))
        modules[module] = mod
    modules['launch_ros'] = types.ModuleType('launch_ros')
    return modules


@pytest.fixture
def launch_file(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    for name, module in _stand_in().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('vsa_launch_file', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(launch_file: types.ModuleType, **given: str) -> tuple[dict[str, Any], list[Any]]:
    description = launch_file.generate_launch_description()
    declared = [a for a in description.args[0] if type(a).__name__ == 'DeclareLaunchArgument']
    context = {a.args[0]: a.kwargs['default_value'] for a in declared}
    assert set(context) == ARGUMENTS and all(a.kwargs['description'] for a in declared)
    context.update(given)
    opaque = [a for a in description.args[0] if type(a).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    actions = opaque[0].kwargs['function'](context)
    nodes = {a.kwargs['name']: a.kwargs for a in actions if type(a).__name__ == 'Node'}
    return nodes, actions


def section(params_file: Path, node: str) -> dict:
    """The node's ros__parameters of a params file (what the launch file passes as a dict)."""
    return yaml.safe_load(Path(params_file).read_text())[node]['ros__parameters']


def test_default_run_is_paper_case1_with_plant_and_controller(launch_file: types.ModuleType) -> None:
    nodes, actions = _run(launch_file)
    assert set(nodes) == {'vsa_plant_sim', 'vsa_controller'}
    shipped = ROOT / 'config' / 'paper_case1.yaml'
    assert nodes['vsa_plant_sim']['parameters'] == [section(shipped, 'vsa_plant_sim'), {'gui': False}]
    assert nodes['vsa_controller']['parameters'] == [section(shipped, 'vsa_controller'), {}]
    assert nodes['vsa_plant_sim']['namespace'] == '' and nodes['vsa_plant_sim']['remappings'] == []
    handlers = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    exit_handler = handlers[0].args[0]
    plant = next(a for a in actions if type(a).__name__ == 'Node' and a.kwargs['name'] == 'vsa_plant_sim')
    assert exit_handler.kwargs['target_action'] is plant  # the launch ends with the plant


def test_arguments_override_like_vsa_launch(launch_file: types.ModuleType, tmp_path: Path) -> None:
    nodes, _ = _run(launch_file, params='realtime_case1', mode='lockstep', duration='4', gui='true',
                    record=str(tmp_path / 'run'))
    shipped = ROOT / 'config' / 'realtime_case1.yaml'
    assert nodes['vsa_plant_sim']['parameters'] == [
        section(shipped, 'vsa_plant_sim'), {'gui': True, 'mode': 'lockstep', 'duration': 4.0,
                                            'wait_for_observers': 1.0}]
    assert nodes['vsa_controller']['parameters'] == [section(shipped, 'vsa_controller'),
                                                     {'mode': 'lockstep', 'wait_for_state_subscribers': 1.0}]
    assert nodes['vsa_recorder']['parameters'] == [
        {'output': str(tmp_path / 'run.npz'), 'scenario': 'realtime_case1', 'params_file': str(shipped)}]
    nodes, _ = _run(launch_file, namespace='/arm1', markers='true')
    assert {n['namespace'] for n in nodes.values()} == {'arm1'} and 'vsa_visualizer' in nodes
    assert nodes['vsa_controller']['remappings'] == [('/clock', '/arm1/clock')]
    assert nodes['vsa_plant_sim']['parameters'][1]['wait_for_observers'] == 1.0


def test_params_file_wins_and_bad_values_are_refused(launch_file: types.ModuleType, tmp_path: Path) -> None:
    own = tmp_path / 'mine.yaml'
    own.write_text((ROOT / 'config' / 'paper_case2.yaml').read_text())
    nodes, _ = _run(launch_file, params_file=str(own))
    assert nodes['vsa_controller']['parameters'][0] == section(own, 'vsa_controller')
    with pytest.raises(ValueError, match='params'):
        _run(launch_file, params='no_such_case')
    with pytest.raises(ValueError, match='mode'):
        _run(launch_file, mode='fast')
    with pytest.raises(ValueError, match='duration'):
        _run(launch_file, duration='four')
    with pytest.raises(ValueError, match='gui'):
        _run(launch_file, gui='yes')
