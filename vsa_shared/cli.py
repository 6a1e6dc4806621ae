"""``--help`` for the ROS node executables, answered before rclpy starts anything.

A node's ``main(args=None)`` calls :func:`print_help_and_exit_if_asked` first: with ``-h``
or ``--help`` among the arguments it prints a usage text (the node's description, the ROS
arguments it takes after ``--ros-args``, where its parameters are listed and which params
files ship with the package) and exits 0; otherwise it returns and the node starts.
Standard library only (no rclpy, no ROS graph contact).
"""
from __future__ import annotations

import sys
from collections.abc import Sequence

from .paths import PACKAGE, shipped_params

HELP_FLAGS = ('-h', '--help')

ROS_ARGUMENTS = """\
ROS arguments (after --ros-args; end them with --):
  --params-file FILE    parameters from a params YAML (a section named after the node, or /**)
  -p NAME:=VALUE        set one parameter (YAML value: -p 'K_s:=[50.0, 50.0]')
  -r FROM:=TO           remap a name, e.g. -r __ns:=/arm1 or -r __node:=other_name
  --log-level LEVEL     debug | info | warn | error | fatal"""


def wants_help(argv: Sequence[str]) -> bool:
    """True when ``-h`` or ``--help`` is one of the arguments (inside the ROS section too:
    rcl has no help of its own, and ``-p``/``-r`` values are single ``NAME:=VALUE`` words)."""
    return any(a in HELP_FLAGS for a in argv)


def usage(prog: str, doc: str, parameters: str) -> str:
    """The help text of node executable ``prog``: the first paragraph of ``doc`` (the node
    module's docstring), the ROS arguments, ``parameters`` (where the node's parameters are
    listed) and the shipped params names."""
    summary = (doc or '').strip().split('\n\n')[0]
    names = ', '.join(shipped_params()) or '(none found)'
    return (f'usage: {prog} [-h] [--ros-args [ROS arguments] [--]]\n'
            f'       ros2 run {PACKAGE} {prog} --ros-args --params-file FILE\n\n'
            f'{summary}\n\n{ROS_ARGUMENTS}\n\n'
            f'Parameters: {parameters}\n'
            f'Shipped params files (share/{PACKAGE}/config/<name>.yaml): {names}\n')


def print_help_and_exit_if_asked(argv: Sequence[str] | None, prog: str, doc: str, parameters: str) -> None:
    """With ``-h``/``--help`` in ``argv`` (the full argument vector as ``rclpy.init`` takes it,
    argv[0] the program; None: ``sys.argv``) print :func:`usage` to stdout and exit 0;
    otherwise return. ``parameters``: where the node's parameters are listed, in words."""
    if wants_help(sys.argv if argv is None else argv):
        sys.stdout.write(usage(prog, doc, parameters))
        sys.stdout.flush()
        raise SystemExit(0)
