"""Cost of the delay compensation (vsa_controller.delay) per control step, side by side.

Prints the median and p99 wall time of ``DelayCompensator.predict`` for d = 1, 2 (two
sub-steps per period, the default, and one; compiled sub-steps and the numpy reference),
of ``observe`` (the lumped unmodelled torque), of what the controller node does per step
with d = 1 (``observe_and_predict`` and ``errors_at``, beside the three calls it replaces)
and of the safe hold ``supervisor.safe_torque``, over random states near the paper task,
each as a share of the paper's 2.5 ms sample. No asserts: the machines are shared and noisy.

    .venv/bin/python benchmarks/bench_delay_prediction.py [--steps N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from vsa_controller.config import build
from vsa_controller.controller import Measurement
from vsa_controller.delay import DelayCompensator, errors_at, measured_errors
from vsa_controller.lean_step import LeanStep
from vsa_controller.supervisor import make_limits, safe_torque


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
    taus = rng.standard_normal((args.steps + 2, 2))
    meas = [Measurement(0.001 * i, qs[i], qds[i], np.array([-10.0])) for i in range(args.steps)]
    f_prev = np.array([-10.01])
    limits = make_limits()
    rows = []
    for substeps in (2, 1):
        comp = DelayCompensator(ctrl, substeps=substeps)
        for d in (1, 2):
            rows.append((f'predict d = {d}, {substeps} sub-step(s) per period',
                         timeit(lambda i, c=comp, d=d: c.predict(gains, meas[i], list(taus[i:i + d]), d, f_prev,
                                                                 w_hat=taus[i + 2]), args.steps)))
    ref = DelayCompensator(ctrl, fast=False)
    rows.append(('predict d = 1, 2 sub-steps, numpy reference',
                 timeit(lambda i: ref.predict(gains, meas[i], [taus[i]], 1, f_prev, w_hat=taus[i + 2]), args.steps)))
    comp = DelayCompensator(ctrl)
    state = ctrl.initial_state(gains)

    def node_step(i: int) -> None:
        pred, w, x = comp.observe_and_predict(gains, meas[i], qds[i - 1], taus[i], [taus[i + 1]], f_prev, taus[i + 2],
                                              state)
        errors_at(ctrl, x, meas[i].t, meas[i].f_n)

    def three_calls(i: int) -> None:
        w = comp.observe(meas[i], qds[i - 1], taus[i], f_prev, taus[i + 2])
        comp.predict(gains, meas[i], [taus[i + 1]], 1, f_prev, state, w)
        measured_errors(ctrl, meas[i])
    rows.append(('node, d = 1: observe_and_predict + errors_at', timeit(node_step, args.steps)))
    force, f_nd = np.array([0.0, -10.0, 0.0]), np.array([-10.0])

    def law_public(i: int) -> None:     # the node's law part through the public calls
        tool = comp.tool_pass(qs[i])
        f_n = comp.normal_force(tool, force, meas[i].t)
        m_i = Measurement(meas[i].t, qs[i], qds[i], f_n)
        pred, _, _ = comp.observe_and_predict(gains, m_i, qds[i - 1], taus[i], [taus[i + 1]], f_prev, taus[i + 2],
                                              state, tool)
        ctrl.step(gains, state, pred)
        comp.errors(tool, meas[i].t, f_n, f_nd)
    lean = LeanStep.build(ctrl, comp)

    def law_lean(i: int) -> None:       # the same numbers through vsa_controller.lean_step
        got = lean.measure(qs[i], force, meas[i].t, f_nd)
        lean.predicted_step(gains, state, qs[i], qds[i], meas[i].t, got.f_n, False, [taus[i + 1]], qds[i - 1],
                            taus[i], f_prev, taus[i + 2])
    rows.append(('the same as observe, predict, measured_errors', timeit(three_calls, args.steps)))
    rows.append(("node's law, d = 1: pass, f_n, predict, step, errors", timeit(law_public, args.steps)))
    rows.append(('the same through LeanStep', timeit(law_lean, args.steps)))
    rows.append(('observe (lumped unmodelled torque)',
                 timeit(lambda i: comp.observe(meas[i], qds[i - 1], taus[i], f_prev, taus[i + 1]), args.steps)))
    rows.append(('supervisor.safe_torque', timeit(lambda i: safe_torque(ctrl, qs[i], qds[i], 0.001 * i, limits),
                                                  args.steps)))
    T = ctrl.T
    print(f'Delay compensation cost over {args.steps} random states near the paper task (T = {T * 1e3:.1f} ms)')
    print(f'{"part":52s} {"median us":>10s} {"p99 us":>10s} {"median/T":>9s}')
    for name, t in rows:
        print(f'{name:52s} {np.median(t) * 1e6:10.1f} {np.percentile(t, 99) * 1e6:10.1f} {np.median(t) / T:9.1%}')


if __name__ == '__main__':
    main()
