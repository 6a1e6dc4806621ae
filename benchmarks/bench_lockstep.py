"""Lockstep speed through both nodes over DDS, side by side with the ROS-free runner.

Runs the paper's case 1 in lockstep (plant and controller as processes, no recorder) for
``--duration`` sim seconds ``--runs`` times and prints the plant's own measure of the loop
(sim seconds per wall second from state 0 to the end), then the fast runner (the same core
and world in one process) on the same scenario, and the ratio. No asserts.

    .venv/bin/python benchmarks/bench_lockstep.py [--runs 3] [--duration 10]
"""
from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsa_tools.fast_run import run_scenario  # noqa: E402
from vsa_tools.launch import run  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--params', default='paper_case1')
    a = ap.parse_args(argv)
    speeds = []
    for i in range(a.runs):
        out = Path(tempfile.mkdtemp(prefix='vsa_bench_lockstep_'))
        res = run(a.params, mode='lockstep', duration=a.duration, output_dir=out, timeout=600)
        plant_log = (out / 'vsa_plant_sim.log').read_text()
        m = re.search(r'\(([\d.]+) s wall since state 0: ([\d.]+)x real time\)', plant_log)
        ctrl = re.search(r'compute time per step: median ([\d.]+) ms.*?answer \(arrival to commands out\): median '
                         r'([\d.]+) ms, p99 ([\d.]+) ms', (out / 'vsa_controller.log').read_text())
        if res.returncode or not m:
            print(f'run {i}: {res.message}')
            continue
        speeds.append(float(m.group(2)))
        print(f'run {i}: {a.duration:g} s sim in {float(m.group(1)):.2f} s wall = {float(m.group(2)):.2f}x real time'
              + (f'; controller compute median {ctrl.group(1)} ms, answer median {ctrl.group(2)} ms, '
                 f'p99 {ctrl.group(3)} ms' if ctrl else ''), flush=True)
    params = f'package://vsa_control/config/{a.params}.yaml'
    run_scenario(params, 0.05)         # warm-up: numba's on-disk cache, PyBullet, imports (the nodes did theirs)
    t0 = time.perf_counter()
    run_scenario(params, a.duration)
    fast = a.duration / (time.perf_counter() - t0)
    if speeds:
        print(f'lockstep through both nodes: median {np.median(speeds):.2f}x real time over {len(speeds)} runs; '
              f'ROS-free runner in the same run: {fast:.1f}x ({fast / np.median(speeds):.1f} times the nodes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
