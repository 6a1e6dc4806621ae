"""How long the realtime plant should trust its newest command: the stale bound D across
controller stalls, ROS-free, side by side.

The realtime plant applies the newest command while it answers a state at most
``max_command_delay`` D periods old, and its stale action (``stale_damping``: tau = -b_s q')
in a period with none. A stall of the controller alone (the plant running on) of S periods
therefore leaves max(0, S - D) periods to the stale action. This study runs
``vsa_tools.fast_run.run_scenario`` on config/realtime_case1.yaml (the paper's Delta,
loop_delay 1, b_s from the file) with ``delay_known`` (the controller predicts each step
over the delay its own command will have, as the realtime node does, capped at
MAX_LOOP_DELAY) and one period of delay everywhere except one stall of S periods from t_s:
the answers to the states k_s .. k_s + S - 1 all arrive at k_s + S
(``fast_run.stalled_delays``). For each bound D of ``--bounds`` it prints the
rms e_f of the whole run over the run without a stall and the largest |e_p| after the
first 50 steps, the worse of the stall starts ``--t-stall`` (default: 2, 4, 6, 9 s, in
contact; 9 s has the tool sliding fastest). No asserts.

    .venv/bin/python benchmarks/bench_stale_bound.py [--duration 10] [--stalls 16 24 30 40 48]
                                                     [--bounds 8 40] [--t-stall 2 4 6 9]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))       # this checkout's code, not an installed copy

from vsa_tools.fast_run import load_params, plant_staleness, run_scenario, stalled_delays  # noqa: E402

PARAMS = ROOT / 'config' / 'realtime_case1.yaml'
SKIP = 50
"""Steps left out of max |e_p| (the approach of the first samples)."""


def errors(rec) -> tuple[float, float]:
    """(rms e_f [N], max |e_p| [m] after SKIP steps) of a recording."""
    e_f, e_p = np.asarray(rec['e_f']), np.asarray(rec['e_p'])
    return float(np.sqrt(np.mean(e_f ** 2))), float(np.max(np.abs(e_p[SKIP:])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--params', type=Path, default=PARAMS)
    ap.add_argument('--duration', type=float, default=10.0, help='sim seconds per run')
    ap.add_argument('--stalls', type=int, nargs='+', default=[16, 24, 30, 40, 48], help='S [periods]')
    ap.add_argument('--bounds', type=int, nargs='+', default=[8, 40], help='max_command_delay D [periods]')
    ap.add_argument('--t-stall', type=float, nargs='+', default=[2.0, 4.0, 6.0, 9.0], help='t_s [s]')
    args = ap.parse_args()
    params = load_params(args.params)
    T = float(params['vsa_plant_sim']['control_period'])
    D_file, b_s = plant_staleness(params['vsa_plant_sim'])
    steps = round(args.duration / T)
    base = run_scenario(params, steps * T, command_delay=[1] * steps, delay_known=True)
    rms0, ep0 = errors(base)
    print(f'{args.params.name}: {args.duration:g} s runs, T = {T * 1e3:g} ms, stale_damping b_s = {b_s:g} '
          f'N m s/rad, the file\'s max_command_delay D = {D_file}')
    print(f'no stall: rms e_f {rms0:.4f} N, max |e_p| {ep0 * 1e3:.3f} mm')
    print('rms e_f of the run over the run without a stall / max |e_p| [mm], the worse of the starts '
          f'{" ".join(f"{t:g}" for t in args.t_stall)} s')
    print('S [periods]  ' + '  '.join(f'{"D = " + str(D):>18}' for D in args.bounds))
    for S in args.stalls:
        cells = []
        for D in args.bounds:
            worst_r, worst_p = 0.0, 0.0
            for t_s in args.t_stall:
                k_s = round(t_s / T)
                rec = run_scenario(params, steps * T, {'vsa_plant_sim': {'max_command_delay': float(D)}},
                                   command_delay=stalled_delays(steps, k_s, S), delay_known=True)
                r, e_p = errors(rec)
                worst_r, worst_p = max(worst_r, r / rms0), max(worst_p, e_p)
            cells.append(f'{worst_r:8.2f}x / {worst_p * 1e3:5.2f}')
        print(f'{S:11d}  ' + '  '.join(f'{c:>18}' for c in cells), flush=True)


if __name__ == '__main__':
    main()
