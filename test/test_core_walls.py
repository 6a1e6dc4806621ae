"""The house's walls: the math knows no ROS and no PyBullet; the sides never import each other."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROS = {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'rosgraph_msgs', 'std_srvs', 'diagnostic_msgs'}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split('.')[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split('.')[0])
    return roots


def modules(package: str, nodes: bool):
    for p in sorted((ROOT / package).rglob('*.py')):
        if (p.name.startswith('node') or p.name == '__main__.py') == nodes:
            yield p


@pytest.mark.parametrize('path', list(modules('vsa_controller', nodes=False)), ids=lambda p: p.name)
def test_controller_core_imports_neither_ros_nor_the_plant(path):
    bad = imported_roots(path) & (ROS | {'pybullet', 'vsa_plant_sim', 'vsa_tools'})
    assert not bad, f'{path.name} imports {bad}'


@pytest.mark.parametrize('path', list(modules('vsa_plant_sim', nodes=False)), ids=lambda p: p.name)
def test_plant_world_imports_no_ros_and_not_the_controller(path):
    bad = imported_roots(path) & (ROS | {'vsa_controller', 'vsa_tools'})
    assert not bad, f'{path.name} imports {bad}'


def test_importing_the_core_loads_no_ros_or_pybullet():
    code = ('import sys, vsa_controller.config, vsa_controller.controller, vsa_controller.laws; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            f'{sorted(ROS | {"pybullet"})!r}))')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'
