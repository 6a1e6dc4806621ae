"""`ros2 param dump` / `--params-file` round trip through the parameter services (what the
ros2 CLI uses): a dump of a running controller lists every parameter, and a node started
from that dump has the same values. Integers work where a double is expected."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
import yaml

pytestmark = pytest.mark.ros


def start(args: list[str], log) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'vsa_controller.node', '--ros-args', *args], stdout=log,
                            stderr=subprocess.STDOUT, env=os.environ.copy())


def dump(ros_context, timeout: float = 30.0) -> dict:
    """{name: value} of /vsa_controller, as `ros2 param dump` gets them (list, then get)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    node = rclpy.create_node('dump_client', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        client = AsyncParameterClient(node, 'vsa_controller')
        assert client.wait_for_services(timeout_sec=timeout)

        def call(future):
            end = time.monotonic() + timeout
            while not future.done() and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
            assert future.done()
            return future.result()
        names = list(call(client.list_parameters()).result.names)
        values = call(client.get_parameters(names)).values
        assert len(values) == len(names), 'every parameter has a value (an unset one empties the whole get)'
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}
    finally:
        ex.shutdown()
        node.destroy_node()


def as_params_file(values: dict) -> dict:
    """The dump in `ros2 param dump` form: nested by the dots of the names."""
    root: dict = {}
    for name, value in values.items():
        *path, leaf = name.split('.')
        d = root
        for key in path:
            d = d.setdefault(key, {})
        d[leaf] = value
    return {'/vsa_controller': {'ros__parameters': root}}


def wait_ready(proc, log_path, timeout=60.0):
    end = time.monotonic() + timeout
    while 'vsa_controller ready' not in log_path.read_text() and time.monotonic() < end:
        assert proc.poll() is None, log_path.read_text()
        time.sleep(0.05)


def stop(proc):
    proc.terminate()
    proc.wait(timeout=30.0)


def test_a_dump_lists_every_parameter_and_starts_the_node_unchanged(tmp_path, ros_context):
    from vsa_shared.paths import resolve
    params = resolve('config/paper_case1.yaml')
    log1 = tmp_path / 'first.log'
    with open(log1, 'w') as out:
        first = start(['--params-file', str(params), '-p', 'K_s:=[120, 90]', '-p', 'hold_damping:=3'], out)
    try:
        wait_ready(first, log1)
        values = dump(ros_context)
    finally:
        stop(first)
    assert values['K_s'] == [120, 90] and values['hold_damping'] == 3     # integers accepted
    assert values['effort_limits'] == [100.0, 60.0] and values['supervisor.max_e_p'] == 0.005
    assert 'gate.force_range' in values and 'loop_delay' in values and values['sample_time'] == 0.0025
    dump_file = tmp_path / 'dump.yaml'
    dump_file.write_text(yaml.safe_dump(as_params_file(values)))
    log2 = tmp_path / 'second.log'
    with open(log2, 'w') as out:
        second = start(['--params-file', str(dump_file)], out)
    try:
        wait_ready(second, log2)
        again = dump(ros_context)
    finally:
        stop(second)
    assert again == values


def test_a_bad_start_up_value_is_one_line_not_a_traceback(tmp_path):
    for bad, field in ((['-p', 'K_s:=[50]'], 'K_s'), (['-p', 'mode:=fast'], 'mode'),
                       (['-p', 'wrench_timeout:=1e300'], 'wrench_timeout'), (['-p', 'K_s:=hello'], 'K_s')):
        done = subprocess.run([sys.executable, '-m', 'vsa_controller.node', '--ros-args', *bad],
                              capture_output=True, text=True, timeout=60, env=os.environ.copy())
        assert done.returncode == 1, (bad, done.stderr[-2000:])
        assert 'Traceback' not in done.stderr and field in done.stderr, (bad, done.stderr[-2000:])
