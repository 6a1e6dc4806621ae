"""Stale actions of the realtime plant across a controller stall, ROS-free, side by side.

The realtime plant applies the newest stamped command while its delay d (periods since the
state it answers) is at most max_command_delay D = 8 periods, and applies a *stale action*
for a period with no such command (today zero effort, counted as stale). This study runs the
ROS-free world and controller the way ``vsa_tools.fast_run.run_scenario`` does with a
per-command arrival sequence a_k and ``delay_known`` (the controller predicts each step over
the delay its own command will have, as the realtime node does with ``delay_measured``,
capped at MAX_LOOP_DELAY as the node caps it) on config/realtime_case1.yaml (loop_delay 1,
the paper's Delta = [0.01, 0.015]; a second table with the paper's Delta if the file's
differed), for 20 s:

- a_k = 1 everywhere (and, for the first t_s, 1 or 2 periods drawn by
  ``fast_run.jittered_delays`` for seeds 0 and 1), except a controller stall of S periods
  from t_s (in contact): the commands for the states k_s .. k_s + S - 1 all arrive at
  period k_s + S, a_k = max(1, k_s + S - k). Each period j applies the newest arrived
  command at most D periods old (``fast_run._applied_command``); a stall of S periods leaves
  max(0, S - D) periods with none, S = 8 none at all (its row stands for every action).
  t_s = 10 s is the benchmark of record (a turning point of case 1: the arm at rest),
  t_s = 9 s has the tool sliding and the surface turning fastest (see T_STALLS).
- the stale actions for those periods: ``zero`` effort (today's plant); ``brake``, the
  joints held by PyBullet's velocity motors (VELOCITY_CONTROL, target velocity 0, force =
  the URDF effort limits) with the joint friction and disturbance f~ of (1) and the
  contact force still acting, as a real drive's quick stop (``StallWorld.brake_step``);
  ``damp b_s``, tau = -b_s q' [N m] from the q' measured at the period's start, held over
  it (zero-order hold, as the plant's period loop would compute it); ``stop b_s v_b``,
  damping b_s while any |q'| >= v_b [rad/s], then the brake (see STOP); ``hold``, the last
  arrived command whatever its age (reference only: the plant must never apply a stale
  command).

What the controller is told: over a past period, the effort the plant applied (its
command, or the stale action's effort, which the plant publishes as joint_states effort;
the brake's is the mean motor torque PyBullet reports over the period's physics steps), as
the input of the delay compensator's lumped-torque observer (``--node-belief`` adds zero
and brake with the observer told what the controller node itself assumes, its newest
command arrived whatever its age); over the periods ahead it predicts over, its own
commands by the plant's rule and zero effort where that rule finds none (it does not know
the plant's stale action). With a_k = 1 only one predicted period is ever a stale one (the
answer to state k_s + S - 1). With zero effort the loop is run_scenario's general loop
number for number (for a_k whose largest value is at most D, where the two stale rules agree).

Per run it prints rms e_f [N] over the whole run and its ratio to the run of the same
background without a stall (S = 0), max |e_p| [mm], the steps the controller flags contact
lost, the stale periods, max |f_n - f_nd| [N] (true f_n, the plant's ground truth) during
the stall (states k_s .. k_s + S - 1) and over the 0.2 s after it, the peak true |f_n|
over both windows, and whether the run diverged (the plant node's state-limit stop:
URDF position or velocity limits left, or a non-finite state). The runs of one background
share everything before t_s: it is run once and every run branches from a PyBullet
snapshot of it (``--check`` runs the stall-free run from t = 0 as well and prints the
difference, 0). About 2.5 minutes of CPU (a quiet core; 70 s with ``--no-jitter``); the
figures are deterministic, the times are not.

    .venv/bin/python benchmarks/bench_stall_fallback.py [--no-jitter] [--t-stall 10 9] [--check] [--node-belief]
    .venv/bin/python benchmarks/bench_stall_fallback.py --no-jitter --damping 10 20 35 50 80     # a b_s sweep
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pybullet as p

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))    # this checkout's code, not an installed copy

from vsa_controller.controller import ControllerState, Measurement  # noqa: E402
from vsa_controller.delay import MAX_LOOP_DELAY, DelayCompensator, measured_errors  # noqa: E402
from vsa_controller.laws import build_law  # noqa: E402
from vsa_plant_sim.command_gate import state_within_limits, urdf_limits  # noqa: E402
from vsa_plant_sim.contact import plane_contact  # noqa: E402
from vsa_plant_sim.world import World  # noqa: E402
from vsa_shared.paths import resolve  # noqa: E402
from vsa_tools.fast_run import _applied_command, jittered_delays, joint_order, stalled_delays, stamp_time  # noqa: E402
from vsa_tools.fast_run import world_config  # noqa: E402
from vsa_tools.params_file import CONTROLLER, PLANT, load_params  # noqa: E402

PARAMS = ROOT / 'config' / 'realtime_case1.yaml'
PAPER_DELTA = [0.01, 0.015]
"""The paper's boundary layer Delta (Section 4); a second table runs it if PARAMS differs."""
DURATION = 20.0
"""Simulated time of every run [s]."""
T_STALLS = (10.0, 9.0)
"""Starts t_s of the stall [s], in contact: 10 s (the benchmark of record; a turning point
of the task: r_pd, phi and f_nd at their extremes, the arm at rest) and 9 s (the tool
sliding fastest, 0.22 m/s, the surface turning fastest, 0.62 rad/s)."""
STALLS = (8, 12, 16, 24, 40)
"""Stall lengths S [periods]."""
STALE_BOUND = 8
"""D [periods]: the plant node's default max_command_delay; an older command is never applied.
The study fixes it (the params file's own bound, 40 in realtime_case1, is not used): it
compares the stale actions, which a longer bound only postpones (benchmarks/bench_stale_bound.py
studies the bound)."""
AFTER = 0.2
"""Window after the stall for the force excursion [s]."""
DAMPINGS = (2.0, 20.0)
"""b_s [N m s/rad] of the damping action: 2.0 is the controller's hold_damping (its safe
hold), 20.0 ten times that, still far inside the period-held damping's stability bound
2 / (T lambda_max(M^-1)) on this arm (about 130 N m s/rad, printed per run)."""
STOP = (20.0, 0.05)
"""(b_s [N m s/rad], v_b [rad/s]) of the ``stop`` action: damping b_s while any |q'| >= v_b,
then the brake (a drive's controlled stop: decelerate, then hold); v_b in 0.02 .. 0.1 gave
the same figures."""
SEEDS = (0, 1)
"""Seeds of the jittered 1-2 period background (``--jitter``)."""


class StallWorld(World):
    """World with what the study needs beyond World: a snapshot to branch runs from, and a
    braked period (the hook a product World would need, see :meth:`brake_step`)."""

    def snapshot(self) -> tuple[int, int, np.ndarray]:
        """(PyBullet state id, physics steps, held effort) of now."""
        return p.saveState(physicsClientId=self.client), self._steps, self.tau.copy()

    def restore(self, snap: tuple[int, int, np.ndarray]) -> None:
        """Back to a :meth:`snapshot` (analytic contact: the arm's state is all there is)."""
        state, steps, tau = snap
        p.restoreState(stateId=state, physicsClientId=self.client)
        self._steps, self.tau = steps, tau.copy()
        self._version += 1                       # the cached joint and link readings are stale

    def brake_step(self) -> np.ndarray:
        """One control period with the joints braked: before each of the K physics steps the
        velocity motors hold q' = 0 (VELOCITY_CONTROL, target 0, force = effort limits), the
        joint torque -f~(t_i, q') of (1) is added (TORQUE_CONTROL adds to the motor) and -F
        of the analytic contact is applied at the tool, as World.step does; then the motors
        are switched off again (force 0, as World._build leaves them). Returns (and holds as
        ``tau``) the mean motor torque over the period (n,) [N m], what a plant publishes."""
        if not self._analytic_model:
            raise ValueError(f"contact_model: {self.config.contact_model!r}; brake_step needs 'analytic'")
        c, body, idx, tool, n = self.client, self.body, self._idx, self.tool, self.n
        K, i0 = self._K, self._steps
        j0 = i0 - self._terms.cover(i0, K + 1)
        phis, rates, periodic = self._terms.phi, self._terms.phi_dot, self._terms.periodic
        disturbance, zero, hold = self.disturbance, [0.0] * n, self.effort_limits.tolist()
        states = self._joint_states()
        link = self._link_state()
        motor = [0.0] * n
        for j in range(j0, j0 + K):
            if j != j0:
                states = p.getJointStates(body, idx, physicsClientId=c)
            p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, targetVelocities=zero, forces=hold,
                                        physicsClientId=c)
            if disturbance.active:
                p.setJointMotorControlArray(body, idx, p.TORQUE_CONTROL,
                                            forces=disturbance.subtract_from_states(zero, states, periodic[j]),
                                            physicsClientId=c)
            x, xd = self._tool_origin(link if j == j0 else p.getLinkState(body, tool, 1, 1, physicsClientId=c))
            F_x, F_y, F_z, _, _ = plane_contact(self._contact, phis[j], rates[j], x, xd)
            if F_x or F_y or F_z:
                p.applyExternalForce(body, tool, [-F_x, -F_y, -F_z], x, p.WORLD_FRAME, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
            motor = [m + s[3] for m, s in zip(motor, p.getJointStates(body, idx, physicsClientId=c))]
        p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, forces=zero, physicsClientId=c)
        self._steps += K
        self._version += K
        if self.surface is not None:
            self.surface.set_angle(phis[j0 + K], rates[j0 + K])
        self.tau = np.array(motor) / K
        return self.tau


@dataclass
class Loop:
    """The run's state between steps (what ``run_scenario``'s general loop keeps), so that a
    run can be branched: the controller's state, f_n and q' of the last step, the observer's
    w_hat, the commands so far, the effort applied each period (as the controller is told)
    and the recorded rows (e_f, e_p [m], contact lost, true f_n, f_nd, stale) per step."""

    state: ControllerState
    f_n_prev: np.ndarray | None = None
    qd_prev: np.ndarray | None = None
    w_hat: np.ndarray | None = None
    commands: list[np.ndarray] = field(default_factory=list)
    efforts: list[np.ndarray] = field(default_factory=list)
    rows: list[tuple[float, float, bool, float, float, bool]] = field(default_factory=list)
    started: bool = False                  # a command has acted (before that the arm is held still)
    diverged: str | None = None

    def copy(self) -> Loop:
        return Loop(self.state, self.f_n_prev, self.qd_prev, self.w_hat, list(self.commands), list(self.efforts),
                    list(self.rows), self.started, self.diverged)


class Study:
    """The world, the law and the compensator of one params set; runs and branches loops."""

    def __init__(self, params: dict) -> None:
        self.params = params
        cfg, _ = world_config(params[PLANT])
        self.law = build_law('vsa', params[CONTROLLER])
        self.ctrl, self.gains = self.law.ctrl, self.law.gains
        self.comp = DelayCompensator(self.ctrl)
        self.world = StallWorld(cfg)
        idx = joint_order(self.world.joint_names, list(params[CONTROLLER]['joints']))
        if not np.array_equal(idx, np.arange(self.world.n)):
            raise ValueError(f'joints: {params[CONTROLLER]["joints"]!r} must be in the plant\'s order')
        self.limits = urdf_limits(resolve(cfg.robot_description_file), self.world.joint_names)
        self.zero = np.zeros(self.world.n)
        self.T = cfg.control_period

    def start(self) -> Loop:
        self.world.reset()
        return Loop(self.law.initial_state())

    def run(self, loop: Loop, k_from: int, k_to: int, arrival: Sequence[int], action: str,
            told: str = 'plant') -> Loop:
        """Steps k_from .. k_to - 1 of ``loop`` (the world at step k_from) in place, the
        periods with no command within D given ``action``. The step of state k predicts over
        min(a_k, MAX_LOOP_DELAY) periods (the node caps its measured delay there). ``told``:
        what the observer takes as the effort of the last period: 'plant' the effort applied
        (published), 'node' the controller node's own belief (its newest command arrived by
        then, whatever its age; zero before any)."""
        world, law, comp, ctrl, zero = self.world, self.law, self.comp, self.ctrl, self.zero
        for k in range(k_from, k_to):
            if loop.diverged:
                return loop
            obs = world.observe()
            t = stamp_time(obs.t)
            q, qd = obs.q, obs.qd
            f_n = law.force_from_wrench(q, obs.force, t)
            meas = Measurement(t, q, qd, f_n)
            L = min(int(arrival[k]), MAX_LOOP_DELAY)
            ahead = [_applied_command(j, arrival, STALE_BOUND, newest=k - 1) for j in range(k, k + L)]
            sent = [zero if i is None else loop.commands[i] for i in ahead]
            if told == 'plant' or not k:
                past = loop.efforts[k - 1] if k else None
            else:
                newest = next((i for i in range(k - 1, -1, -1) if i + arrival[i] <= k - 1), None)
                past = zero if newest is None else loop.commands[newest]
            loop.w_hat = comp.observe(meas, loop.qd_prev, past, loop.f_n_prev, loop.w_hat)
            res = law.step(loop.state, comp.predict(self.gains, meas, sent, L, loop.f_n_prev, None, loop.w_hat))
            e_p, e_f = measured_errors(ctrl, meas)
            loop.state, loop.f_n_prev, loop.qd_prev = res.state, f_n, qd
            loop.commands.append(res.tau)
            applied = _applied_command(k, arrival, STALE_BOUND)
            stale = applied is None and loop.started
            loop.started = loop.started or applied is not None
            if not stale:
                effort = zero if applied is None else loop.commands[applied]
                world.step(effort)
            elif action == 'zero':
                effort = zero
                world.step(effort)
            elif action == 'brake':
                effort = world.brake_step()
            elif action.startswith('stop'):      # 'stop b_s v_b': damp b_s until max |q'| < v_b, then brake
                b_s, v_b = (float(v) for v in action.split()[1:])
                if float(np.max(np.abs(qd))) < v_b:
                    effort = world.brake_step()
                else:
                    effort = -b_s * qd
                    world.step(effort)
            elif action.startswith('damp'):
                effort = -float(action.split()[1]) * qd
                world.step(effort)
            elif action == 'hold':
                newest = next((i for i in range(k, -1, -1) if i + arrival[i] <= k), None)
                effort = zero if newest is None else loop.commands[newest]
                world.step(effort)
            else:
                raise ValueError(f'action: {action!r} is not a stale action')
            loop.efforts.append(effort)
            loop.rows.append((float(e_f[0]), float(np.max(np.abs(e_p))), bool(res.diagnostics.contact_lost),
                              obs.truth.f_n, float(ctrl.f_nd(t)[0][0]), stale))
            why = state_within_limits(*world.joint_state(), self.limits)
            if why is not None:
                loop.diverged = f't = {world.t:.4f} s: {why}'
        return loop

    def damping_bound(self) -> float:
        """b_s [N m s/rad] at which the period-held damping tau = -b_s q'_k is unstable at the
        current state: 2 / (T lambda_max(M^-1)), M the true joint-space inertia."""
        q = self.world.joint_state()[0].tolist()
        M = np.array(p.calculateMassMatrix(self.world.body, q, physicsClientId=self.world.client))
        return 2.0 / (self.T * float(np.max(np.linalg.eigvalsh(np.linalg.inv(M)))))


def stall_arrival(background: np.ndarray, k_s: int, S: int) -> np.ndarray:
    """a_k: ``background`` with the commands of states k_s .. k_s + S - 1 arriving at k_s + S."""
    return stalled_delays(len(background), k_s, S, background)


def metrics(loop: Loop, k_s: int, S: int, T: float) -> dict:
    rows = np.array(loop.rows, dtype=float)
    e_f, e_p, lost, f_n, f_nd, stale = rows.T
    after = k_s + S + int(round(AFTER / T))
    err = np.abs(f_n - f_nd)
    during = err[k_s:k_s + S] if S else np.zeros(1)
    return {'rms_e_f': float(np.sqrt(np.mean(e_f ** 2))), 'max_e_p': float(np.max(e_p)),
            'lost': int(lost.sum()), 'stale': int(stale.sum()), 'during': float(during.max()),
            'after': float(err[k_s + S:after].max()), 'peak_f_n': float(np.abs(f_n[k_s:after]).max()),
            'diverged': loop.diverged, 'steps': len(rows)}


def table(study: Study, background: np.ndarray, label: str, t_s: float, check: bool, node_belief: bool,
          dampings: Sequence[float] = DAMPINGS) -> None:
    T = study.T
    N = int(round(DURATION / T))
    k_s = int(round(t_s / T))
    actions = ([('zero', 'plant'), ('brake', 'plant')] + [(f'damp {b:g}', 'plant') for b in dampings]
               + [(f'stop {STOP[0]:g} {STOP[1]:g}', 'plant'), ('hold', 'plant')]
               + ([('zero', 'node'), ('brake', 'node')] if node_belief else []))
    t0 = time.process_time()
    base = study.run(study.start(), 0, k_s, stall_arrival(background, k_s, max(STALLS)), 'zero')
    snap = study.world.snapshot()
    b_max = study.damping_bound()
    q, qd = study.world.joint_state()
    speed = float(np.linalg.norm(study.world.tool_state()[1]))
    print(f'\n{label}, t_s = {t_s:g} s: q = {np.round(q, 4).tolist()} rad, q\' = {np.round(qd, 4).tolist()} '
          f'rad/s, tool speed {speed:.3f} m/s, f_n = {base.rows[-1][3]:.2f} N (f_nd {base.rows[-1][4]:.2f} N); '
          f'period-held damping is unstable beyond b_s = {b_max:.1f} N m s/rad here')

    def branch(S: int, action: str, told: str = 'plant') -> dict:
        study.world.restore(snap)
        loop = study.run(base.copy(), k_s, N, stall_arrival(background, k_s, S), action, told)
        return metrics(loop, k_s, S, T)

    ref = branch(0, 'zero')
    if check:
        full = study.run(study.start(), 0, N, background, 'zero')
        again = metrics(full, k_s, 0, T)
        print(f'check: the stall-free run from t = 0 against the branched one: rms e_f {again["rms_e_f"]:.6g} vs '
              f'{ref["rms_e_f"]:.6g} N (difference {abs(again["rms_e_f"] - ref["rms_e_f"]):.3g})')
    print('| S [periods] | stale action | stale periods | rms e_f [N] | / no stall | max abs e_p [mm] | '
          'contact lost [steps] | max abs(f_n - f_nd) stall [N] | same, 0.2 s after [N] | peak abs f_n [N] | '
          'diverged |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    show(0, '(no stall)', ref, ref)
    for S in STALLS:
        has_stale = any(_applied_command(j, stall_arrival(background, k_s, S), STALE_BOUND) is None
                        for j in range(k_s, k_s + S))
        for action, told in (actions if has_stale else [('any', 'plant')]):
            name = action if told == 'plant' else f"{action}, observer told the node's belief"
            show(S, name, branch(S, 'zero' if action == 'any' else action, told), ref)
    print(f'({label}: {time.process_time() - t0:.0f} s CPU)')


def show(S: int, action: str, m: dict, ref: dict) -> None:
    div = 'no' if m['diverged'] is None else f'yes, {m["diverged"]}'
    print(f'| {S} | {action} | {m["stale"]} | {m["rms_e_f"]:.4f} | {m["rms_e_f"] / ref["rms_e_f"]:.2f} | '
          f'{1e3 * m["max_e_p"]:.3f} | {m["lost"]} | {m["during"]:.2f} | {m["after"]:.2f} | {m["peak_f_n"]:.2f} | '
          f'{div} |', flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--no-jitter', action='store_true', help='only a_k = 1, not the jittered backgrounds')
    ap.add_argument('--damping', type=float, nargs='+', default=list(DAMPINGS), metavar='B_S',
                    help=f'b_s [N m s/rad] of the damping actions (default {" ".join(f"{b:g}" for b in DAMPINGS)})')
    ap.add_argument('--node-belief', action='store_true',
                    help="also zero and brake with the observer told the controller node's own belief")
    ap.add_argument('--check', action='store_true', help='run the stall-free run from t = 0 too and compare')
    ap.add_argument('--t-stall', type=float, nargs='+', default=list(T_STALLS),
                    help=f't_s [s] (default {" ".join(f"{t:g}" for t in T_STALLS)})')
    args = ap.parse_args()
    params = load_params(PARAMS)
    delta = list(params[CONTROLLER]['Delta'])
    sets = [(f'{PARAMS.name} (Delta = {delta})', params)]
    if not np.allclose(delta, PAPER_DELTA):
        sets.append((f"{PARAMS.name} with the paper's Delta = {PAPER_DELTA}",
                     load_params(PARAMS, {CONTROLLER: {'Delta': PAPER_DELTA}})))
    else:
        print(f"{PARAMS.name}'s Delta {delta} is the paper's: one params set")
    N = int(round(DURATION / float(params[PLANT]['control_period'])))
    print(f'{DURATION:g} s runs, stall from t_s = {args.t_stall} s, stale bound D = {STALE_BOUND} periods, '
          f'damping b_s = {args.damping} N m s/rad')
    for label, pset in sets:
        study = Study(pset)
        try:
            for i, t_s in enumerate(args.t_stall):
                table(study, np.ones(N, dtype=int), f'{label}, a_k = 1', t_s, args.check, args.node_belief,
                      args.damping)
                for seed in () if args.no_jitter or i else SEEDS:      # (the first t_s only)
                    table(study, jittered_delays(N, (1, 2), seed), f'{label}, a_k in (1, 2) seed {seed}', t_s,
                          False, args.node_belief, args.damping)
        finally:
            study.world.close()


if __name__ == '__main__':
    main()
