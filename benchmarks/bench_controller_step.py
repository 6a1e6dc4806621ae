"""Cost of one VSA control step and of its parts, measured side by side in one run.

Prints the median and p99 wall time of: the model evaluation (per-body M, C, G and their
bounds, kinematics), the task-space transform, and the whole step, and each as a share of
the paper's 2.5 ms sample. No asserts: the machines are shared and noisy.

    .venv/bin/python benchmarks/bench_controller_step.py [--steps N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.task_space import ModelErrorBounds, task_space


def timeit(fn, steps: int) -> np.ndarray:
    out = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--steps', type=int, default=2000)
    args = ap.parse_args()
    ctrl, gains = build({})
    rng = np.random.default_rng(0)
    qs = np.array([0.67, -2.1]) + 0.1 * rng.standard_normal((args.steps, 2))
    qds = 0.2 * rng.standard_normal((args.steps, 2))
    state = ctrl.initial_state(gains)
    b = ModelErrorBounds(gains.joint_viscous_bound, gains.joint_coulomb_bound, gains.disturbance_bound, gains.mu_max)

    def evaluate(i):
        return ctrl.model.evaluate(qs[i], qds[i])

    js = [evaluate(i) for i in range(args.steps)]

    def transform(i):
        geo = ctrl.surface.evaluate(js[i].x, js[i].J @ qds[i], 0.001 * i)
        return task_space(js[i], geo, qds[i], b)

    def step(i):
        return ctrl.step(gains, state, Measurement(0.001 * i, qs[i], qds[i], np.array([-6.0])))

    T = ctrl.T
    rows = [('model evaluate (M, C, G, bounds, J, J\')', timeit(evaluate, args.steps)),
            ('surface + task space (6)-(7), (10)', timeit(transform, args.steps)),
            ('whole step (law, adaptation, saturation)', timeit(step, args.steps))]
    print(f'VSA step cost over {args.steps} random states near the paper task (sample T = {T * 1e3:.1f} ms)')
    print(f'{"part":44s} {"median us":>10s} {"p99 us":>10s} {"median/T":>9s}')
    for name, t in rows:
        print(f'{name:44s} {np.median(t) * 1e6:10.1f} {np.percentile(t, 99) * 1e6:10.1f} {np.median(t) / T:9.1%}')
    whole = np.median(rows[2][1])
    print(f'model evaluation is {np.median(rows[0][1]) / whole:.0%} of the step; '
          f'the step leaves {1 - whole / T:.0%} of the sample for DDS and the plant')


if __name__ == '__main__':
    main()
