"""Cost of one VSA control step and of its parts, reference path beside fast path, in one run.

Prints, for the paper's case 1 (vsa_controller.config.build({})) over random states near
the task, the median, p99 and max wall time of each part on the reference path
(VSAController.step_reference: per-body model evaluation, surface and task space, the
whole step) and on the fast path (VSAController.step: the fused Pinocchio calls, the
compiled kernel, the whole step), the node's other per-period calls (force_from_wrench,
hold_torque), and the ratio of the medians. The first fast call (compile, or load from
numba's on-disk cache) is timed apart. No asserts: the machines are shared and noisy.

    .venv/bin/python benchmarks/bench_controller_step.py [--steps N]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))    # this checkout's code, not an installed copy

from vsa_controller.config import build  # noqa: E402
from vsa_controller.controller import Measurement  # noqa: E402
from vsa_controller.task_space import ModelErrorBounds, task_space  # noqa: E402


def timeit(fn, steps: int) -> np.ndarray:
    out = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t0
    return out


def stats(t: np.ndarray) -> tuple[float, float, float]:
    """median, p99, max [us]"""
    return np.median(t) * 1e6, np.percentile(t, 99) * 1e6, t.max() * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--steps', type=int, default=2000)
    args = ap.parse_args()
    N = args.steps
    ctrl, gains = build({})
    rng = np.random.default_rng(0)
    qs = np.array([0.67, -2.1]) + 0.1 * rng.standard_normal((N, 2))
    qds = 0.2 * rng.standard_normal((N, 2))
    ts = 0.001 * np.arange(N)
    forces = np.array([0.5, -6.0, 0.1]) + rng.standard_normal((N, 3))
    state = ctrl.initial_state(gains)
    meas = [Measurement(ts[i], qs[i], qds[i], np.array([-6.0])) for i in range(N)]
    b = ModelErrorBounds(gains.joint_viscous_bound, gains.joint_coulomb_bound, gains.disturbance_bound, gains.mu_max)

    t0 = time.perf_counter()
    ctrl.warm_up()
    first = time.perf_counter() - t0
    fast = ctrl.fast_path()

    js = [ctrl.model.evaluate(qs[i], qds[i]) for i in range(N)]
    pins = [tuple(a.copy() for a in fast.pinocchio_terms(qs[i], qds[i])) for i in range(N)]   # (work buffers)
    no_geo = np.zeros(0)

    def ref_transform(i):
        geo = ctrl.surface.evaluate(js[i].x, js[i].J @ qds[i], ts[i])
        return task_space(js[i], geo, qds[i], b)

    def fast_kernel(i):
        x3, J6, dJ6 = pins[i]
        return fast.compiled_step(x3, J6, dJ6, no_geo, gains, qs[i], qds[i], meas[i].f_n, ts[i], state.beta_hat,
                                  False)

    rows = [
        ('model: per-body M, C, G, bounds, J, J\'', lambda i: ctrl.model.evaluate(qs[i], qds[i]),
         'model terms (compiled pass)' if fast._chain is not None else 'fused Pinocchio calls',
         lambda i: fast.pinocchio_terms(qs[i], qds[i])),
        ('surface + task space (6)-(7), (10)', ref_transform,
         'kernel: (10), (4)-(7), (11)-(25), (17)', fast_kernel),
        ('whole step_reference', lambda i: ctrl.step_reference(gains, state, meas[i]),
         'whole step (fast)', lambda i: ctrl.step(gains, state, meas[i])),
        ('force_from_wrench_reference', lambda i: ctrl.force_from_wrench_reference(qs[i], forces[i], ts[i]),
         'force_from_wrench (fast)', lambda i: ctrl.force_from_wrench(qs[i], forces[i], ts[i])),
        ('hold_torque_reference', lambda i: ctrl.hold_torque_reference(qs[i], qds[i], 2.0),
         'hold_torque (fast)', lambda i: ctrl.hold_torque(qs[i], qds[i], 2.0)),
    ]
    T = ctrl.T
    print(f'VSA step cost over {N} random states near the paper task (case 1, sample T = {T * 1e3:.1f} ms); '
          f'times in us')
    print(f'first fast call (numba compile or on-disk cache load, Pinocchio models): {first:.2f} s')
    head = f'{"reference part":40s} {"med":>7s} {"p99":>7s} {"max":>7s} | {"fast part":40s} {"med":>6s} ' \
           f'{"p99":>6s} {"max":>7s} | {"ratio":>5s}'
    print(head)
    print('-' * len(head))
    whole = None
    for ref_name, ref_fn, fast_name, fast_fn in rows:
        # one right after the other, so both see about the same machine load
        r, f = stats(timeit(ref_fn, N)), stats(timeit(fast_fn, N))
        if ref_name.startswith('whole'):
            whole = (r, f)
        print(f'{ref_name:40s} {r[0]:7.1f} {r[1]:7.1f} {r[2]:7.0f} | {fast_name:40s} {f[0]:6.1f} {f[1]:6.1f} '
              f'{f[2]:7.0f} | {r[0] / f[0]:5.1f}x')
    (r, f) = whole
    print(f'whole step, median share of T: reference {r[0] * 1e-6 / T:.1%}, fast {f[0] * 1e-6 / T:.1%} '
          f'(fast path answered every step itself: {fast.fallbacks == 0})')


if __name__ == '__main__':
    main()
