"""Reproduce the paper's Section 4: the three cases, their figures, table and claims.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4 and Figs 2-6. Case 1: boundary
layer sat(s/Delta), Delta = [0.01, 0.015] (Remark 2); case 2: the pure sgn law (23);
case 3: non-adaptive, k_f_hat held at 0.002 instead of (17). Each runs from its shipped
params file (config/paper_case{1,2,3}.yaml) for ``--duration`` simulated seconds
(default 4 s, one period of r_pd), by default THROUGH THE NODES (plant, controller and
recorder as separate processes talking over DDS in lockstep, via
:func:`vsa_tools.launch.run`), with ``--fast`` by the ROS-free runner of the same core and
world. A node run is also repeated with the fast runner and the largest difference
between the two recordings is reported (they are meant to agree step for step).

    python -m vsa_tools.paper [--fast] [--duration 4] [--out output/paper] [--docs]

Writes ``<out>/results.md``, ``<out>/results.csv``, ``<out>/figures/*.png`` and the
recordings ``<out>/runs/case{1,2,3}.npz``; with ``--docs`` the table and figures also go to
docs/ (docs/results.md, docs/results.csv, docs/figures/).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from vsa_shared.paths import resolve

from .fast_run import load_params, timed_run
from .gen_docs import main as refresh_readme
from .recording import Recording
from .report import report

CASES = (1, 2, 3)
COMPARED = ('tau', 'e_p', 'e_f', 'f_n', 'beta_hat', 'truth_f_n')


def params_file(case: int) -> Path:
    """The shipped params file of a case (installed share first, then the source tree)."""
    return resolve(f'config/paper_case{case}.yaml')


class ClockProgress:
    """Prints the simulated time of a run through the nodes as it advances (from /clock).

    Runs an rclpy context of its own in a thread; a listener on /clock only, so it does
    not take part in the lockstep handshake (which waits on /joint_states subscribers and
    command publishers)."""

    HEARTBEAT = 3.0
    """[s] wall time between 'running' lines while no simulated time is printed."""

    def __init__(self, label: str, duration: float, every: float = 0.25) -> None:
        self.label, self.duration, self.every = label, duration, every
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._next = 0.0
        self._t0 = self._last_print = time.monotonic()

    def __enter__(self) -> 'ClockProgress':
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        print(f'  {self.label}: run ended', flush=True)

    def _on_clock(self, msg: Any) -> None:
        t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        if t + 1e-9 >= self._next * self.duration:
            self._print(f't = {t:6.3f} s of {self.duration:g} s ({100 * t / self.duration:5.1f} %)')
            self._next = (np.floor(t / (self.every * self.duration) + 1e-9) + 1) * self.every

    def _print(self, text: str) -> None:
        print(f'  {self.label}: {text}', flush=True)
        self._last_print = time.monotonic()

    def _heartbeat(self) -> None:
        """Until /clock is heard (DDS discovery can take seconds): wall time every HEARTBEAT s."""
        if time.monotonic() - self._last_print > self.HEARTBEAT:
            self._print(f'running, {time.monotonic() - self._t0:.0f} s wall')

    def _spin(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        ctx = rclpy.Context()
        rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        try:
            node = rclpy.create_node('vsa_paper_progress', context=ctx)
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # never slows the plant
            node.create_subscription(Clock, '/clock', self._on_clock, qos)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            while not self._stop.is_set():
                ex.spin_once(timeout_sec=0.1)
                self._heartbeat()
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)


def incomplete(rec: Recording | None, steps: int, T: float) -> str:
    """Why a recording through the nodes is not the whole run ('' when it is): it must hold
    rows k = 0 .. steps-1 at t_k = k T."""
    if rec is None:
        return 'no recording written'
    t = np.asarray(rec['t'])
    if len(t) != steps or abs(t[0]) > 1e-9 or abs(t[-1] - (steps - 1) * T) > 1e-9:
        return (f'{len(t)} of {steps} rows, t from {t[0]:.4f} to {t[-1]:.4f} s '
                f"({rec.meta.get('rows_without_truth', '?')} steps without ground truth)")
    return ''


def run_through_nodes(case: int, duration: float, out: Path, timeout: float, attempts: int = 5) -> Recording:
    """One case through the nodes (lockstep over DDS) with :func:`vsa_tools.launch.run`;
    the recorder's Recording with ``meta['params']`` (both nodes' parameters) added.

    A run whose recording misses rows (the recorder's subscriptions can be discovered after
    the plant's first states) is repeated, at most ``attempts`` times in all; the number of
    attempts is kept in ``meta['attempts']`` and the misses are printed."""
    from .launch import run
    path = params_file(case)
    params = load_params(path)
    T = float(params['vsa_plant_sim'].get('control_period', 0.0025))
    steps = int(round(duration / T))
    why = ''
    for attempt in range(1, attempts + 1):
        with ClockProgress(f'case {case} (nodes)', duration):
            res = run(path, mode='lockstep', duration=duration, record=out / 'runs' / f'case{case}.npz',
                      output_dir=out / 'logs' / f'case{case}', timeout=timeout)
        rec = Recording.load(res.recording) if res.recording is not None else None
        why = res.message if res.returncode != 0 else incomplete(rec, steps, T)
        if not why:
            rec.meta.update(params=params, wall_time=res.wall_time, scenario=f'paper_case{case}', attempts=attempt)
            return rec
        print(f'[paper] case {case}, attempt {attempt}: incomplete run through the nodes: {why}; '
              f'logs in {res.log_dir}', flush=True)
    raise RuntimeError(f'case {case} through the nodes failed {attempts} times, last: {why}')


def run_fast(case: int, duration: float, quiet: bool = False) -> Recording:
    """One case with the ROS-free fast runner (progress printed unless ``quiet``)."""
    rec, _ = timed_run(params_file(case), duration, label=f'case {case} (fast)', quiet=quiet)
    return rec


def difference(a: Recording, b: Recording) -> dict[str, float]:
    """Largest |a - b| of each compared series over the rows of equal stamp (``rows``; rows of
    one without a partner in the other: ``row_mismatch``)."""
    ka = np.round(np.asarray(a['t']) * 1e9).astype(np.int64)
    kb = np.round(np.asarray(b['t']) * 1e9).astype(np.int64)
    common, ia, ib = np.intersect1d(ka, kb, return_indices=True)
    out = {'rows': float(common.size), 'row_mismatch': float(max(len(a), len(b)) - common.size)}
    for key in COMPARED:
        d = np.abs(np.asarray(a[key])[ia] - np.asarray(b[key])[ib])
        out[key] = float(np.max(d)) if d.size else float('nan')
    return out


def _run_info(mode: str, duration: float, walls: dict[int, float], diffs: dict[int, dict[str, float]],
              recs: dict[int, Recording]) -> str:
    how = ('through both nodes (plant, controller, recorder as separate processes) over DDS in lockstep, '
           'launched with vsa_tools.launch.run' if mode == 'nodes'
           else 'with the ROS-free fast runner (vsa_tools.fast_run) of the same core and world')
    lines = [f'Run {how}; {duration:g} s simulated per case from config/paper_case{{1,2,3}}.yaml; wall time '
             + ', '.join(f'case {c}: {w:.1f} s' for c, w in walls.items()) + '.']
    if mode == 'nodes':
        lines.append('Lockstep integrity (recorder): ' + '; '.join(
            f"case {c}: {len(r)} rows (attempt {r.meta.get('attempts', 1)}), "
            f"{r.meta.get('unanswered_joint_states', '?')} unanswered joint states, "
            f"{r.meta.get('commands_differing_from_state_tau', '?')} commands differing from the state's tau"
            for c, r in recs.items()) + '.')
    if diffs:
        lines.append('Same run with the fast runner, largest difference per series: ' + '; '.join(
            f'case {c}: ' + ', '.join(f'{k} {v:.1e}' for k, v in d.items() if k in COMPARED)
            + (f" ({int(d['row_mismatch'])} rows differ in number)" if d['row_mismatch'] else '')
            for c, d in diffs.items()) + '.')
    return '\n\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='vsa_paper', description=__doc__.split('\n\n')[0])
    ap.add_argument('--fast', action='store_true', help='ROS-free fast runner instead of the nodes')
    ap.add_argument('--duration', type=float, default=4.0, help='simulated seconds per case (default 4, one '
                    'period of the motion)')
    ap.add_argument('--out', type=Path, default=Path('output/paper'), help='output directory (default output/paper)')
    ap.add_argument('--docs', nargs='?', const=Path('docs'), type=Path, metavar='DIR',
                    help='also write DIR/results.md, DIR/results.csv, DIR/figures/*.png (default DIR: docs, '
                    'relative to the working directory; committed, shown by the README)')
    ap.add_argument('--no-compare', action='store_true', help='through the nodes: skip the fast-runner comparison')
    ap.add_argument('--timeout', type=float, default=600.0, help='wall seconds allowed per case through the nodes')
    a = ap.parse_args(argv)
    if not (a.duration > 0):
        ap.error(f'--duration: {a.duration!r} must be > 0')
    mode = 'fast' if a.fast else 'nodes'
    out = a.out.resolve()
    recs: dict[int, Recording] = {}
    walls: dict[int, float] = {}
    diffs: dict[int, dict[str, float]] = {}
    t0 = time.perf_counter()
    for c in CASES:
        print(f'[paper] case {c}: {params_file(c).name}, {a.duration:g} s, {mode}', flush=True)
        try:
            recs[c] = (run_fast(c, a.duration) if a.fast else
                       run_through_nodes(c, a.duration, out, a.timeout))
        except (RuntimeError, ValueError) as err:
            print(f'[paper] {err}', file=sys.stderr)
            return 1
        walls[c] = float(recs[c].meta.get('wall_time', float('nan')))
        recs[c].save(out / 'runs' / f'case{c}.npz')
        sim = len(recs[c]) * recs[c].meta.get('sample_time', 0.0025)
        print(f'[paper] case {c}: {len(recs[c])} steps in {walls[c]:.1f} s wall ({sim / walls[c]:.2f}x real time)')
        if not a.fast and not a.no_compare:
            diffs[c] = difference(recs[c], run_fast(c, a.duration, quiet=True))
            print(f'[paper] case {c}: fast runner vs nodes, largest differences: '
                  + ', '.join(f'{k} {v:.1e}' for k, v in diffs[c].items() if k in COMPARED))
    info = _run_info(mode, a.duration, walls, diffs, recs)
    ms, claims, paths = report(recs, out, info)
    print(f'[paper] all cases in {time.perf_counter() - t0:.1f} s wall')
    for claim, ok, ev in claims:
        print(f'[paper] {"holds        " if ok else "DOES NOT HOLD"} {claim}\n                {ev}')
    if a.docs:
        docs = a.docs.resolve()
        (docs / 'figures').mkdir(parents=True, exist_ok=True)
        for name in ('results.md', 'results.csv'):
            shutil.copy2(out / name, docs / name)
        for p in paths:
            if p.suffix == '.png':
                shutil.copy2(p, docs / 'figures' / p.name)
        print(f'[paper] docs written: {docs / "results.md"}, {docs / "results.csv"}, {docs / "figures"}')
        refresh_readme([])  # the README's results block mirrors docs/results.md
    print(f'[paper] results: {out / "results.md"}')
    return 0 if all(ok for _, ok, _ in claims) else 2


if __name__ == '__main__':
    sys.exit(main())
