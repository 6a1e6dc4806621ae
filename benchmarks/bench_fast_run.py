"""Where the ROS-free fast runner's time goes: x real time and the cost per control step of
each part (World.step and its physics, World.observe, the controller's force_from_wrench
and step, RecordingBuilder.append, the rest of run_scenario's loop). Prints, no asserts.

    python benchmarks/bench_fast_run.py [--params config/paper_case1.yaml] [--duration 4] [--repeat 3]
                                        [--reference]

The total is the best of ``repeat`` plain runs (the machines are shared: the best run is
the one least disturbed); the parts come from the best of ``repeat`` runs with each part
wrapped in a timer (the wrappers add about a microsecond per call). --reference runs the
controller's reference path (step_reference etc.) instead of the fast path, for comparison.
"""
from __future__ import annotations

import argparse
import time
from collections import defaultdict

import pybullet

from vsa_controller.controller import VSAController
from vsa_plant_sim.world import World
from vsa_tools import fast_run
from vsa_tools.recording import RecordingBuilder

PARTS = ((World, 'step'), (World, 'observe'), (VSAController, 'force_from_wrench'), (VSAController, 'step'),
         (RecordingBuilder, 'append'), (RecordingBuilder, 'build'))


def timed(fn, label: str, acc: dict[str, float]):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[label] += time.perf_counter() - t0
    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--params', default='config/paper_case1.yaml')
    ap.add_argument('--duration', type=float, default=4.0)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--reference', action='store_true', help="the controller's reference path")
    args = ap.parse_args()
    if args.reference:
        for name in ('step', 'force_from_wrench', 'hold_torque'):
            setattr(VSAController, name, getattr(VSAController, f'{name}_reference'))
    fast_run.run_scenario(args.params, 0.05)          # warm-up: numba cache, PyBullet, imports
    best, steps = float('inf'), 0
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        steps = len(fast_run.run_scenario(args.params, args.duration))
        best = min(best, time.perf_counter() - t0)
    path = 'reference' if args.reference else 'fast'
    print(f'{args.params} ({path} controller path): {args.duration:g} s simulated in {best:.3f} s wall '
          f'(best of {args.repeat}): '
          f'{args.duration / best:.1f}x real time, {best / steps * 1e6:.0f} us per control step')

    originals = {(cls, name): getattr(cls, name) for cls, name in PARTS}
    step_simulation = pybullet.stepSimulation
    parts: dict[str, float] = {}
    wall = float('inf')
    try:
        for _ in range(args.repeat):
            acc: dict[str, float] = defaultdict(float)
            for (cls, name), fn in originals.items():
                setattr(cls, name, timed(fn, f'{cls.__name__}.{name}', acc))
            pybullet.stepSimulation = timed(step_simulation, '  of which pybullet.stepSimulation', acc)
            t0 = time.perf_counter()
            fast_run.run_scenario(args.params, args.duration)
            w = time.perf_counter() - t0
            wall = min(wall, w)
            for k, v in acc.items():
                parts[k] = min(parts.get(k, float('inf')), v)
    finally:
        for (cls, name), fn in originals.items():
            setattr(cls, name, fn)
        pybullet.stepSimulation = step_simulation
    print(f'{"part (best of " + str(args.repeat) + ", wrapped)":40s} {"us/step":>8s} {"share":>6s}')
    order = ['World.step', '  of which pybullet.stepSimulation', 'World.observe', 'VSAController.force_from_wrench',
             'VSAController.step', 'RecordingBuilder.append', 'RecordingBuilder.build']
    for k in order:
        print(f'{k:40s} {parts[k] / steps * 1e6:8.1f} {parts[k] / wall:6.1%}')
    rest = wall - sum(v for k, v in parts.items() if not k.startswith(' '))
    print(f'{"rest of run_scenario (loop, setup)":40s} {rest / steps * 1e6:8.1f} {rest / wall:6.1%}')


if __name__ == '__main__':
    main()
