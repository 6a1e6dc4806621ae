"""ROS-free evaluation of a control law (the robust VSA beside the paper's) on the plant world.

Runs any Law (``dims``, ``T``, ``initial_state()``, ``step(state, meas, freeze_adaptation)``,
``force_from_wrench``) against ``vsa_plant_sim.world.World`` with WorldConfig overrides,
each command applied ``delay`` periods late (zero effort before, as ``fast_run``), and
reduces the run to the figures the robust law is judged by:

- rms_e_f [N]: rms of the TRUE normal force minus the task's f_nd(t) (the paper's
  reference, not a law's own ramp; sensor noise does not inflate it), over the whole run
  and over t >= 0.5 s (after any contact establishment);
- contact_kept: the true f_n < 0 at every sample after the first contact;
- peak_f_n [N]: the largest true |f_n| after 0.05 s (the first samples are the given
  initial state);
- tv_tau [N m/s]: total variation rate of each joint torque (report.total_variation_rate);
- saturated_steps, max |e_p| [m] (true r_p minus r_pd).

``python -m vsa_tools.robust_eval [--out docs/robust_results.md]`` prints (and writes) the
comparison table of the robust law (as shipped, designed for d = 2 periods of delay, and
designed for d = 0) and the paper's law over ``SCENARIOS`` (2 s each).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsa_controller.config import build
from vsa_controller.controller import Measurement, StepResult, VSAController
from vsa_controller.gains import Gains
from vsa_controller.robust import build_robust, split_params
from vsa_plant_sim.world import World

from .fast_run import (
    CONTROLLER,
    PLANT,
    joint_order,
    load_params,
    stamp_time,
    world_config,
)
from .report import total_variation_rate

PAPER_CASE1 = 'package://vsa_control/config/paper_case1.yaml'
ROBUST_CASE1 = 'package://vsa_control/config/robust_case1.yaml'

#: name -> (plant overrides, command delay [periods]); the robustness checks of issue 9.
SCENARIOS: dict[str, tuple[dict[str, Any], int]] = {
    'nominal': ({}, 0),
    'k_e 500': ({'surface.k_e': 500.0}, 0),
    'k_e 50000': ({'surface.k_e': 50000.0}, 0),
    'k_e 50000, r_fe -2 mm (impact)': ({'surface.k_e': 50000.0, 'surface.r_fe': -0.0012}, 0),
    'mu 0.6': ({'surface.mu': 0.6}, 0),
    'r_fe +2 mm': ({'surface.r_fe': 0.0028}, 0),
    'r_fe -2 mm': ({'surface.r_fe': -0.0012}, 0),
    'force noise 0.05 N': ({'noise.force_std': [0.05]}, 0),
    'force noise 0.5 N': ({'noise.force_std': [0.5]}, 0),
    'qd noise 0.01 rad/s': ({'noise.qd_std': [0.01]}, 0),
    'delay 2': ({}, 2),
}


@dataclass
class PaperLaw:
    """The paper's law as a Law: VSAController and its Gains bound together."""

    ctrl: VSAController
    gains: Gains

    @property
    def dims(self):
        return self.ctrl.dims

    @property
    def T(self) -> float:
        return self.ctrl.T

    def initial_state(self):
        return self.ctrl.initial_state(self.gains)

    def force_from_wrench(self, q, force_tool, t):
        return self.ctrl.force_from_wrench(q, force_tool, t)

    def step(self, state, meas: Measurement, freeze_adaptation: bool = False) -> StepResult:
        return self.ctrl.step(self.gains, state, meas, freeze_adaptation)


def paper_law(params: Mapping[str, Any]) -> PaperLaw:
    """The paper's law from flat controller parameters (robust.* and node keys ignored)."""
    core, _ = split_params(params)
    return PaperLaw(*build(core))


def run_law(law: Any, params_file: Any, plant_overrides: Mapping[str, Any] | None = None, duration: float = 2.0,
            delay: int = 0) -> dict[str, Any]:
    """One run of ``law`` on the world of ``params_file``'s plant section with overrides;
    returns the figures of the module docstring and the per-step arrays (key 'trace')."""
    params = load_params(params_file, {PLANT: dict(plant_overrides or {})})
    cfg, _ = world_config(params[PLANT])
    if not np.isclose(cfg.control_period, law.T, rtol=0, atol=1e-12):
        raise ValueError(f'sample_time: law {law.T!r} s differs from the plant control_period {cfg.control_period!r} s')
    ctrl_joints = list(params[CONTROLLER].get('joints', ['joint1', 'joint2']))
    f_nd = build(split_params(params[CONTROLLER])[0])[0].f_nd
    r_pd = build(split_params(params[CONTROLLER])[0])[0].r_pd
    steps = round(duration / law.T)
    world = World(cfg)
    rows: dict[str, list[Any]] = {k: [] for k in ('t', 'f_n', 'e_f', 'e_p', 'tau', 'saturated', 'diag')}
    try:
        idx = joint_order(world.joint_names, ctrl_joints)
        state = law.initial_state()
        in_flight = [np.zeros(world.n) for _ in range(int(delay))]
        tau_world = np.zeros(world.n)
        for _ in range(steps):
            obs = world.observe()
            t, q, qd = stamp_time(obs.t), obs.q[idx], obs.qd[idx]
            res = law.step(state, Measurement(t, q, qd, law.force_from_wrench(q, obs.force, t)))
            state = res.state
            rows['t'].append(t)
            rows['f_n'].append(obs.truth.f_n)
            rows['e_f'].append(obs.truth.f_n - f_nd(t)[0][0])
            rows['e_p'].append(obs.truth.r_p - r_pd(t)[0][0])
            rows['tau'].append(res.tau)
            rows['saturated'].append(res.diagnostics.saturated)
            rows['diag'].append(res.diagnostics)
            in_flight.append(res.tau)
            tau_world[idx] = in_flight.pop(0)
            world.step(tau_world)
    finally:
        world.close()
    t, f_n, e_f = np.array(rows['t']), np.array(rows['f_n']), np.array(rows['e_f'])
    touched = np.nonzero(f_n < 0)[0]
    after = f_n[touched[0]:] if touched.size else f_n
    late = t >= 0.5
    return {
        'rms_e_f': float(np.sqrt(np.mean(e_f ** 2))),
        'rms_e_f_late': float(np.sqrt(np.mean(e_f[late] ** 2))) if late.any() else float('nan'),
        'contact_kept': bool(touched.size and np.all(after < 0)),
        'peak_f_n': float(np.max(np.abs(f_n[t >= 0.05]))) if np.any(t >= 0.05) else float('nan'),
        'tv_tau': total_variation_rate(t, np.array(rows['tau'])).tolist(),
        'saturated_steps': int(np.sum(rows['saturated'])),
        'max_e_p': float(np.max(np.abs(rows['e_p']))),
        'trace': rows,
    }


def compare(duration: float = 2.0, scenarios: Mapping[str, tuple[dict[str, Any], int]] | None = None,
            robust_file: Any = ROBUST_CASE1, paper_file: Any = PAPER_CASE1) -> list[dict[str, Any]]:
    """Both laws on every scenario; one row per (scenario, law) without the traces."""
    robust = load_params(robust_file)[CONTROLLER]
    laws = {'robust_vsa': build_robust(robust),
            'robust_vsa, design_delay 0': build_robust({**robust, 'robust.design_delay': 0.0}),
            'vsa (paper)': paper_law(load_params(paper_file)[CONTROLLER])}
    rows = []
    for name, (over, delay) in (scenarios or SCENARIOS).items():
        for label, law in laws.items():
            res = run_law(law, robust_file, over, duration, delay)
            res.pop('trace')
            rows.append({'scenario': name, 'law': label, **res})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='robust_eval', description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=2.0, help='simulated time per run [s] (default 2)')
    ap.add_argument('--out', type=Path, help='also write the table here (Markdown)')
    args = ap.parse_args(argv)
    header = ('| scenario | law | rms e_f [N] | rms e_f, t >= 0.5 s [N] | contact kept | peak abs f_n [N] | '
              'TV tau [N m/s] | saturated steps | max abs e_p [mm] |')
    lines = [header, '|---|---|---|---|---|---|---|---|---|']
    print('\n'.join(lines), flush=True)
    for r in compare(args.duration):
        tv = ', '.join(f'{v:.3g}' for v in r['tv_tau'])
        lines.append(f"| {r['scenario']} | {r['law']} | {r['rms_e_f']:.3f} | {r['rms_e_f_late']:.3f} | "
                     f"{'yes' if r['contact_kept'] else 'NO'} | {r['peak_f_n']:.1f} | {tv} | {r['saturated_steps']} | "
                     f"{1e3 * r['max_e_p']:.2f} |")
        print(lines[-1], flush=True)
    if args.out:
        command = f'python -m vsa_tools.robust_eval --duration {args.duration:g} --out {args.out}'
        args.out.write_text(f'Written by `{command}`; '
                            f'{args.duration:g} s per run, plant of config/robust_case1.yaml (case 1) with the '
                            'scenario\'s overrides.\n\n' + '\n'.join(lines) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
