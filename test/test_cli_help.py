"""``--help`` on every executable answers without starting anything, and a wrong params
name or path is one line of error, not a traceback."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import vsa_tools.launch as launch
from vsa_shared.cli import print_help_and_exit_if_asked, usage, wants_help
from vsa_shared.paths import shipped_params
from vsa_tools import fast_run, report

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.stem for p in (ROOT / 'config').glob('*.yaml'))
NODE_DOC = """Example node: one line of summary.

Second paragraph, not part of the help."""


def test_shipped_params_names_every_config_file() -> None:
    assert 'realtime_case1' in SHIPPED and 'paper_case1' in SHIPPED
    assert set(SHIPPED) <= set(shipped_params())


@pytest.mark.parametrize('argv', [['prog', '--help'], ['prog', '-h'], ['prog', '--ros-args', '-p', 'a:=1', '--help'],
                                  ['prog', '--ros-args', '-r', '__ns:=/arm1', '--', '-h']])
def test_node_help_prints_usage_and_exits_0(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        print_help_and_exit_if_asked(argv, 'vsa_example', NODE_DOC, 'the table "Parameters" of the README')
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: vsa_example ') and 'ros2 run vsa_control vsa_example' in out
    assert 'Example node: one line of summary.' in out and 'Second paragraph' not in out
    for word in ('--ros-args', '--params-file', '-p NAME:=VALUE', '-r FROM:=TO',
                 'Parameters: the table "Parameters" of the README'):
        assert word in out
    assert all(name in out for name in SHIPPED)


@pytest.mark.parametrize('argv', [['prog'], ['prog', '--ros-args', '--params-file', 'x.yaml'],
                                  ['prog', '--ros-args', '-p', 'name:=--help-is-a-value'], []])
def test_node_help_returns_without_a_help_flag(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert print_help_and_exit_if_asked(argv, 'vsa_example', NODE_DOC, 'p') is None
    assert capsys.readouterr().out == ''


def test_node_help_reads_sys_argv_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'argv', ['vsa_example', '--help'])
    assert wants_help(sys.argv)
    with pytest.raises(SystemExit):
        print_help_and_exit_if_asked(None, 'vsa_example', NODE_DOC, 'p')
    monkeypatch.setattr(sys, 'argv', ['vsa_example'])
    print_help_and_exit_if_asked(None, 'vsa_example', NODE_DOC, 'p')


def test_usage_of_an_empty_docstring_still_names_the_ros_arguments() -> None:
    assert '--ros-args' in usage('vsa_example', '', 'p')


@pytest.mark.parametrize('main', [launch.main, report.main, fast_run.main])
def test_tool_help_exits_0(main, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError('--help started a run')
    for module, name in ((launch, 'run'), (fast_run, 'timed_run'), (report, 'report')):
        monkeypatch.setattr(module, name, no_run)
    with pytest.raises(SystemExit) as exit_:
        main(['--help'])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith('usage: ')


def test_launch_help_lists_every_shipped_params_name(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        launch.main(['--help'])
    out = capsys.readouterr().out
    missing = [name for name in SHIPPED if name not in out]
    assert not missing, out


@pytest.mark.parametrize('params', ['no_such_case', 'missing/dir/case.yaml', str(ROOT / 'config')])
def test_launch_wrong_params_is_one_line(params: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert launch.main(['--params', params, '--duration', '0.1']) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1 and 'Traceback' not in err, err
    assert err.startswith('vsa_launch: error: params:') and repr(params) in err
    assert all(name in err for name in SHIPPED)


def test_report_missing_recording_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = [str(tmp_path / f'case{c}.npz') for c in (1, 2, 3)]
    assert report.main([*missing, '--out', str(tmp_path / 'out')]) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1 and err.startswith('vsa_report: error: ') and 'case1.npz' in err
    assert not (tmp_path / 'out').exists()


def test_launch_executable_wrong_params_gives_no_traceback(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE='1')
    res = subprocess.run([sys.executable, '-m', 'vsa_tools.launch', '--params', 'no_such_case'], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == ''
    assert res.stderr.strip().count('\n') == 0 and 'Traceback' not in res.stderr, res.stderr


@pytest.mark.parametrize('module', ['vsa_controller.node', 'vsa_plant_sim.node', 'vsa_tools.recorder'])
def test_node_executable_help_starts_no_node(module: str, tmp_path: Path) -> None:
    """The node mains call print_help_and_exit_if_asked before rclpy.init (a node that
    started instead would spin until the timeout)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE='1')
    res = subprocess.run([sys.executable, '-m', module, '--help'], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=30)
    assert res.returncode == 0, res.stdout + res.stderr
    # (pybullet prints its build time to stdout on import, so the usage need not come first)
    assert 'usage: ' in res.stdout and '--ros-args' in res.stdout and 'Parameters: ' in res.stdout
