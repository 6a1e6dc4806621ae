"""package.xml names what the code imports, and the licence it names is the one shipped.

Every ROS package imported anywhere in the package, its launch files or its tests is an
``exec_depend`` (``test_depend`` for test-only ones); every third-party Python module maps
to its rosdep key, or, where rosdep has no key we can rely on, is installed by pip from
requirements.txt and named in a package.xml comment. A new import that fits neither fails
here with what to add.
"""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = {'vsa_controller', 'vsa_plant_sim', 'vsa_tools', 'vsa_shared'}
ROS = {'rclpy', 'ament_index_python', 'launch', 'launch_ros'}
"""ROS packages imported as Python modules of the same name (plus every *_msgs / *_srvs /
*_interfaces package)."""
ROSDEP = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
          'pinocchio': 'pinocchio', 'scipy': 'python3-scipy', 'pytest': 'python3-pytest',
          'hypothesis': 'python3-hypothesis'}
"""Python modules with a rosdep key (checked against rosdep's python.yaml and the Jazzy
distribution: pinocchio is a released ROS package)."""
PIP_ONLY = {'pybullet': 'pybullet', 'numba': 'numba', 'ruff': 'ruff', 'rosbags': 'rosbags', 'mcap': 'mcap',
            'dask': 'dask', 'distributed': 'distributed'}
"""Python modules installed by pip from requirements.txt (module -> distribution name)."""


def _is_ros(name: str) -> bool:
    return name in ROS or name.endswith(('_msgs', '_srvs', '_interfaces'))


def imported_top_levels(paths: list[Path]) -> dict[str, set[str]]:
    """Top-level module name -> the files importing it (absolute imports only)."""
    out: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and not node.level and node.module
                     else [])
            for name in names:
                out.setdefault(name.split('.')[0], set()).add(str(path.relative_to(ROOT)))
    return out


def _sources(*dirs: str) -> list[Path]:
    return sorted(p for d in dirs for p in (ROOT / d).rglob('*.py')) if dirs else []


def _package() -> tuple[dict[str, set[str]], str]:
    root = ET.parse(ROOT / 'package.xml').getroot()
    deps: dict[str, set[str]] = {}
    for el in root:
        if isinstance(el.tag, str) and el.tag.endswith('depend'):
            deps.setdefault(el.tag, set()).add((el.text or '').strip())
    comments = ' '.join(re.findall(r'<!--(.*?)-->', (ROOT / 'package.xml').read_text(), flags=re.S))
    return deps, comments


def _third_party(imports: dict[str, set[str]]) -> dict[str, set[str]]:
    local = ({p.stem for p in (ROOT / 'test').glob('*.py')} | {p.stem for p in (ROOT / 'benchmarks').glob('*.py')}
             | {'conftest', 'setuptools'})      # (a benchmark may import another one)
    return {m: f for m, f in imports.items()
            if m not in OURS and m not in local and m not in sys.stdlib_module_names and m != '__future__'}


def test_every_import_is_a_declared_dependency() -> None:
    deps, comments = _package()
    run = deps.get('exec_depend', set()) | deps.get('depend', set())
    test = run | deps.get('test_depend', set())
    requirements = (ROOT / 'requirements.txt').read_text().lower()
    problems = []
    for label, files, allowed in (('exec_depend', _sources(*OURS, 'launch'), run),
                                  ('test_depend', _sources('test', 'benchmarks'), test)):
        for module, where in sorted(_third_party(imported_top_levels(files)).items()):
            key = module if _is_ros(module) else ROSDEP.get(module)
            if key is not None:
                if key not in allowed:
                    problems.append(f'<{label}>{key}</{label}> missing (imported by {sorted(where)})')
            elif module in PIP_ONLY:
                dist = PIP_ONLY[module]
                if f'{dist}==' not in requirements or dist not in comments.lower():
                    problems.append(f'{module}: pin {dist} in requirements.txt and name it in a package.xml comment')
            else:
                problems.append(f'{module} (imported by {sorted(where)}): add its rosdep key to package.xml, '
                                'or pin it in requirements.txt and name it in a comment; then classify it here')
    assert not problems, '\n'.join(problems)


def test_the_checks_see_the_imports() -> None:
    imports = _third_party(imported_top_levels(_sources(*OURS)))
    assert {'rclpy', 'numpy', 'sensor_msgs', 'pybullet'} <= set(imports)
    assert _is_ros('rcl_interfaces') and _is_ros('std_srvs') and not _is_ros('numpy')


def test_pytest_plugins_of_pytest_ini_are_test_dependencies() -> None:
    deps, _ = _package()
    if re.search(r'^\s*timeout\s*=', (ROOT / 'pytest.ini').read_text(), flags=re.M):
        assert 'python3-pytest-timeout' in deps.get('test_depend', set())


def test_the_licence_named_is_the_licence_shipped() -> None:
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.findtext('license') == 'Apache-2.0'
    setup = (ROOT / 'setup.py').read_text()
    assert "license='Apache-2.0'" in setup
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION' in text
    assert text.count('\n') > 190  # the full text with its appendix, not a pointer to it
    changelog = (ROOT / 'CHANGELOG.rst').read_text()
    version = root.findtext('version')
    assert f'{version} (' in changelog and 'Changelog for package vsa_control' in changelog
    assert f"version='{version}'" in setup
