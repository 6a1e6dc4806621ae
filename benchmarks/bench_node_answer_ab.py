"""The controller node's answer, before and after a change, in one process and in turn.

On a shared host two runs of benchmarks/bench_node_answer.py a minute apart can differ by a
third (other processes take the cores and the caches); a change of 10 % then needs the two
versions measured under the same load. This runs two controller nodes in one process, each
closed with its own world exactly as bench_node_answer.py does (its ``Loop``): the node of
the package ``vsa_controller`` of another checkout (``--before``: its directory, copied to a
temporary package so that both import side by side) and this checkout's, one period each in
turn (who goes first alternates every period). It prints per chunk the median and p99 of each
node's answer (take to commands out) and each node's commands digest (lockstep: equal when the
two answer alike; realtime: d depends on the wall clock). No asserts: timing on a shared
machine is noisy; the paired chunks are the figure.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_node_answer_ab.py --before <checkout> [--steps 800]
"""
from __future__ import annotations

import argparse
import gc
import importlib
import shutil
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (str(ROOT), str(ROOT / 'benchmarks')):
    if p not in sys.path:
        sys.path.append(p)

import rclpy  # noqa: E402

import bench_node_answer as bench  # noqa: E402
import vsa_controller.node as this_node  # noqa: E402

BEFORE_PACKAGE = 'vsa_controller_before'


def before_node_class(checkout: Path, into: Path) -> type:
    """The VSAControllerNode of ``checkout``'s vsa_controller, imported as BEFORE_PACKAGE
    (its modules import each other relatively; the rest, vsa_shared and the plant, is ours)."""
    src = checkout / 'vsa_controller'
    if not (src / 'node.py').is_file():
        raise SystemExit(f'--before: {checkout} has no vsa_controller/node.py')
    shutil.copytree(src, into / BEFORE_PACKAGE, ignore=shutil.ignore_patterns('__pycache__'))
    sys.path.insert(0, str(into))
    return importlib.import_module(f'{BEFORE_PACKAGE}.node').VSAControllerNode


def loop_of(cls: type, config: str, context: rclpy.Context) -> tuple[bench.Loop, list[float]]:
    bench.VSAControllerNode = cls             # the class bench.Loop builds
    loop = bench.Loop(config, context)
    sent: list[float] = []
    bench.mark_commands(loop.node, sent)
    return loop, sent


def run(config: str, before: type, context: rclpy.Context, steps: int, chunks: int, warm: int) -> None:
    sides = {'before': loop_of(before, config, context), 'after': loop_of(this_node.VSAControllerNode, config, context)}
    order = list(sides)
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in order}
    gc.collect()
    gc.disable()                            # (the node's loop collects between periods)
    try:
        for i in range(warm):
            for name in order:
                loop, sent = sides[name]
                loop.period(defaultdict(list), sent)
        for c in range(chunks):
            spans = {name: defaultdict(list) for name in order}
            for i in range(steps):
                for name in (order if (i + c) % 2 == 0 else order[::-1]):
                    loop, sent = sides[name]
                    loop.period(spans[name], sent)
                if i % 50 == 49:
                    gc.collect(0)
            for name in order:
                us = 1e6 * np.asarray(spans[name]['answer (take to commands out)'])
                results[name].append((float(np.median(us)), float(np.percentile(us, 99))))
    finally:
        gc.enable()
    print(f'\n{config}: {chunks} chunks x {steps} steps after {warm} warm-up, the two nodes in turn')
    for name in order:
        loop = sides[name][0]
        med = ' '.join(f'{m:5.0f}' for m, _ in results[name])
        p99 = ' '.join(f'{p:5.0f}' for _, p in results[name])
        print(f'  {name:7s} answer median [us] {med}   p99 {p99}   d of the answers '
              f'{dict(sorted(loop.delays.items()))}, commands digest {loop.commands.hexdigest()[:16]}')
    for loop, _ in sides.values():
        loop.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--before', type=Path, required=True, help='a checkout of the code before (its directory)')
    ap.add_argument('--configs', nargs='+', default=list(bench.CONFIGS), help='params files of config/ (stems)')
    ap.add_argument('--steps', type=int, default=800, help='steps per chunk (each node)')
    ap.add_argument('--chunks', type=int, default=4, help='timed chunks')
    ap.add_argument('--warm', type=int, default=200, help='steps before the first chunk')
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        before = before_node_class(a.before.resolve(), Path(tmp))
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            for config in a.configs:
                run(config, before, context, a.steps, a.chunks, a.warm)
        finally:
            rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
