"""Physics cost per control period: wall time of one World.step (5 physics steps of
0.5 ms for a 2.5 ms period), analytic vs PyBullet contact, side by side. Prints, no asserts.

    python benchmarks/bench_physics.py [--steps N]

The arm presses on the paper's moving surface under a constant effort that keeps it in
contact (a plain J^T F push), so the contact code runs every step.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from vsa_plant_sim.config import WorldConfig
from vsa_plant_sim.world import World


def time_steps(model: str, steps: int) -> np.ndarray:
    """Wall seconds of each of ``steps`` World.step calls with contact model ``model``."""
    with World(WorldConfig(contact_model=model)) as w:
        obs = w.observe()
        n_hat = w.plane.normal(obs.truth.phi)
        tau = w.tool_jacobian().T @ (-10.0 * n_hat)  # push with 10 N into the surface
        for _ in range(50):                            # warm-up
            w.step(tau)
        out = np.empty(steps)
        for k in range(steps):
            t0 = time.perf_counter()
            w.step(tau)
            out[k] = time.perf_counter() - t0
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=2000)
    args = parser.parse_args()
    cfg = WorldConfig()
    print(f'World.step: T = {cfg.control_period * 1e3:.1f} ms = {cfg.physics_steps_per_control} x '
          f'{cfg.physics_step * 1e3:.2f} ms physics steps, {args.steps} steps')
    print(f"{'contact model':<14}{'mean [ms]':>11}{'p50 [ms]':>10}{'p99 [ms]':>10}{'max [ms]':>10}"
          f"{'x real time':>13}")
    for model in ('analytic', 'pybullet'):
        dt = time_steps(model, args.steps) * 1e3
        print(f'{model:<14}{dt.mean():>11.3f}{np.percentile(dt, 50):>10.3f}{np.percentile(dt, 99):>10.3f}'
              f'{dt.max():>10.3f}{cfg.control_period * 1e3 / dt.mean():>13.1f}')


if __name__ == '__main__':
    main()
