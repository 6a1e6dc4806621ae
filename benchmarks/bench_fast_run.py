"""Where the ROS-free fast runner's time goes, beside the physics alone: x real time of the
runner on a params file (its table loop, vsa_tools.fast_loop, and its general loop), x real
time of PyBullet stepping the same physics steps with no Python around it, and the cost per
control period of each part of the table loop. Prints, no asserts.

    python benchmarks/bench_fast_run.py [--params config/paper_case1.yaml] [--duration 4] [--repeat 5]
                                        [--reference]

Runner: the best of ``repeat`` plain runs of run_scenario (the machines are shared: the
best run is the one least disturbed). Physics alone: the World of the same params, then
K stepSimulation calls per control period for as many periods, timed the same way (no
effort, no contact force, no reads: what PyBullet's integrator costs). Parts: the best of
``repeat`` runs with each part wrapped in a timer; the wrappers add about 0.1-0.3 us per
call, so the wrapped run is slower than the plain one and the PyBullet calls (about 25 per
period) are inflated most. --reference runs the general loop on the controller's reference
path (step_reference etc.) instead of the fast path, for comparison.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import pybullet

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))    # this checkout's code, not an installed copy

from vsa_controller.controller import VSAController  # noqa: E402
from vsa_controller.fast_step import FastStep  # noqa: E402
from vsa_plant_sim.world import World  # noqa: E402
from vsa_tools import fast_run  # noqa: E402
from vsa_tools.params_file import PLANT, load_params  # noqa: E402

PARTS = ((World, 'step'), (World, 'read'), (FastStep, 'pinocchio_terms'), (FastStep, 'force_at_last_placement'),
         (FastStep, 'kernel_into'))
#: the parts timed inside World.step and World.read (the rest of the list is the controller)
WORLD_PARTS = 2
#: PyBullet calls the World makes per physics step, timed inside World.step and World.observe
BULLET = ('stepSimulation', 'getJointStates', 'getLinkState', 'setJointMotorControlArray', 'applyExternalForce')


def timed(fn, label: str, acc: dict[str, float]):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[label] += time.perf_counter() - t0
    return wrapper


def best_run(params: str, duration: float, repeat: int, general: bool = False) -> tuple[float, int]:
    """(best wall time [s], control periods) of ``repeat`` runs of run_scenario (its general
    loop when ``general``)."""
    best, steps = float('inf'), 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        steps = len(fast_run.run_scenario(params, duration, general_loop=general))
        best = min(best, time.perf_counter() - t0)
    return best, steps


def physics_alone(params: str, steps: int, repeat: int) -> float:
    """Best wall time [s] of K * steps stepSimulation calls on the World of ``params``."""
    cfg, _ = fast_run.world_config(load_params(params)[PLANT])
    best = float('inf')
    with World(cfg) as world:
        step, client = pybullet.stepSimulation, world.client
        for _ in range(repeat):
            world.reset()
            t0 = time.perf_counter()
            for _ in range(steps * cfg.physics_steps_per_control):
                step(physicsClientId=client)
            best = min(best, time.perf_counter() - t0)
    return best


def parts(params: str, duration: float, repeat: int) -> tuple[dict[str, float], float]:
    """The best of ``repeat`` wrapped runs: seconds per part, and the wall time of that run."""
    originals = {(cls, name): getattr(cls, name) for cls, name in PARTS}
    bullet = {name: getattr(pybullet, name) for name in BULLET}
    out: dict[str, float] = {}
    wall = float('inf')
    try:
        for _ in range(repeat):
            acc: dict[str, float] = defaultdict(float)
            for (cls, name), fn in originals.items():
                setattr(cls, name, timed(fn, f'{cls.__name__}.{name}', acc))
            for name, fn in bullet.items():
                setattr(pybullet, name, timed(fn, f'pybullet.{name}', acc))
            t0 = time.perf_counter()
            fast_run.run_scenario(params, duration)
            wall = min(wall, time.perf_counter() - t0)
            for k, v in acc.items():
                out[k] = min(out.get(k, float('inf')), v)
    finally:
        for (cls, name), fn in originals.items():
            setattr(cls, name, fn)
        for name, fn in bullet.items():
            setattr(pybullet, name, fn)
    return out, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--params', default='config/paper_case1.yaml')
    ap.add_argument('--duration', type=float, default=4.0)
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--reference', action='store_true', help="the controller's reference path")
    args = ap.parse_args()
    if args.reference:
        for name in ('step', 'force_from_wrench', 'hold_torque'):
            setattr(VSAController, name, getattr(VSAController, f'{name}_reference'))
    fast_run.run_scenario(args.params, 0.05)          # warm-up: numba cache, PyBullet, imports
    runs = [('general loop, reference path', True)] if args.reference else \
        [('runner (table loop)', False), ('general loop', True)]
    walls = []
    for _, general in runs:
        wall, steps = best_run(args.params, args.duration, args.repeat, general)
        walls.append(wall)
    alone = physics_alone(args.params, steps, args.repeat)
    sim = steps * (args.duration / steps)
    print(f'{args.params}, {sim:g} s simulated = {steps} control periods, best of {args.repeat}:')
    print(f'{"":30s}{"wall [s]":>10s}{"us/period":>11s}{"x real time":>13s}')
    for (label, _), wall in zip(runs, walls):
        print(f'{label:30s}{wall:10.3f}{wall / steps * 1e6:11.1f}{sim / wall:13.1f}')
    print(f'{"physics alone":30s}{alone:10.3f}{alone / steps * 1e6:11.1f}{sim / alone:13.1f}')
    if args.reference:
        return

    acc, wrapped = parts(args.params, args.duration, args.repeat)
    print(f'\n{"table loop part (best of " + str(args.repeat) + ", wrapped)":44s}{"us/period":>10s}{"share":>7s}')
    names = [f'{cls.__name__}.{name}' for cls, name in PARTS]
    for k in names[:WORLD_PARTS]:
        print(f'{k:44s}{acc[k] / steps * 1e6:10.1f}{acc[k] / wrapped:7.1%}')
    for name in BULLET:
        v = acc.get(f'pybullet.{name}', 0.0)
        print(f'{"  in step + read: pybullet." + name:44s}{v / steps * 1e6:10.1f}{v / wrapped:7.1%}')
    for k in names[WORLD_PARTS:]:
        print(f'{k:44s}{acc[k] / steps * 1e6:10.1f}{acc[k] / wrapped:7.1%}')
    rest = wrapped - sum(v for k, v in acc.items() if not k.startswith('pybullet.'))
    print(f'{"rest of the loop (reads, rows, setup)":44s}{rest / steps * 1e6:10.1f}{rest / wrapped:7.1%}')
    print(f'{"total (wrapped run)":44s}{wrapped / steps * 1e6:10.1f}')

if __name__ == '__main__':
    main()
