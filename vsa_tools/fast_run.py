"""ROS-free fast runner: the VSA core and the plant world, stepped in one process.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4. This runner does per control
step exactly what the two nodes do in lockstep over DDS (docs/architecture.md, "Time"):

    1. the plant observes at t_k: q, q' (joint state) and the tool-frame wrench;
    2. the controller converts the wrench to f_n with ``force_from_wrench`` (9), forms
       ``Measurement(t_k, q, q', f_n)`` and calls ``VSAController.step`` once (11)-(25);
    3. the plant holds that tau over [t_k, t_k+1) (zero-order hold) and integrates.

It reads the same params YAML as the nodes (the ``vsa_plant_sim`` section builds the
``WorldConfig``, the ``vsa_controller`` section goes to ``vsa_controller.config.build``)
and returns the same :class:`~vsa_tools.recording.Recording`, so the report and the
comparison tests treat a fast run and a run through the nodes alike.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import yaml

from vsa_controller.config import STRUCTURAL_DEFAULTS, build
from vsa_controller.gains import GAIN_NAMES
from vsa_controller.controller import Measurement
from vsa_controller.laws import DEFAULT_LAW, build_law, parameter_names
from vsa_controller.delay import MAX_LOOP_DELAY, DelayCompensator, check_loop_delay, measured_errors
from vsa_controller.supervisor import initial_supervisor_state, input_from_step, make_limits, safe_torque
from vsa_controller.supervisor import supervise as supervise_step
from vsa_plant_sim.command_gate import stale_effort
from vsa_plant_sim.config import WorldConfig
from vsa_plant_sim.params import NODE_PARAMS, check_node_value
from vsa_plant_sim.world import World

from .fast_loop import fast_step_of, run_rows
from .params_file import CONTROLLER, PLANT, load_params
from .recording import Recording, RecordingBuilder

Progress = Callable[[int, int], None]


def world_config(plant_params: Mapping[str, Any]) -> tuple[WorldConfig, list[str]]:
    """The WorldConfig of the plant node's parameters, and the names it does not use
    (node-only parameters such as ``use_sim_time``)."""
    known = set(WorldConfig().to_dict())
    used = {k: v for k, v in plant_params.items() if k in known}
    return WorldConfig.from_dict(used), sorted(set(plant_params) - known)


def stamp_time(t: float) -> float:
    """t [s] as the controller node reads it back from the plant's stamp: the plant rounds
    to integer nanoseconds (sec, nanosec), the node computes sec + 1e-9 nanosec."""
    ns = round(t * 1e9)
    return ns // 1_000_000_000 + 1e-9 * (ns % 1_000_000_000)


def joint_order(world_joints: list[str], ctrl_joints: list[str]) -> np.ndarray:
    """Indices taking world-ordered joint arrays to the controller's ``joints`` order (the
    nodes exchange names with joint_states and order commands by ``joints``)."""
    if sorted(world_joints) != sorted(ctrl_joints):
        raise ValueError(f'joints: controller {ctrl_joints!r} is not a permutation of the plant\'s {world_joints!r}')
    return np.array([world_joints.index(j) for j in ctrl_joints])


def run_scenario(params_file_or_dict: str | Path | Mapping[str, Any], duration: float,
                 overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 progress: Progress | None = None, name: str | None = None,
                 command_delay: int | Sequence[int] = 0, supervise: bool = False,
                 delay_known: bool = False, general_loop: bool = False) -> Recording:
    """Run one scenario for ``duration`` [s] and return its Recording (one row per step).

    Rows k = 0 .. N-1, N = round(duration / T), T the plant's control period: the
    observation at t_k, the command tau_k computed from it and held to t_k+1 (with
    ``command_delay`` = d > 0: applied from t_k+d to t_k+d+1, zero effort before, as the
    realtime plant applies the answer to state k during period k+1 for d = 1), the
    diagnostics of that step, ``beta_hat`` as used in that step (k_f_hat of Fig. 5), and
    the plant's ground truth at t_k. progress(k, N) is called every step when given.

    command_delay may also be a sequence a_k (>= N entries, each >= 0): command k arrives
    a_k periods late, and each period j applies the newest arrived command (k + a_k <= j)
    that is at most D periods old, as the realtime plant does (``jittered_delays`` draws
    one; a stall is a run of late arrivals). D is the plant's ``max_command_delay`` (its
    whole periods); a period with no such command takes the plant's stale action once a
    command has acted (tau = -b_s q' of the measured state, b_s its ``stale_damping``,
    clipped to the effort limits; zero effort with b_s = 0) and zero effort before. The
    controller parameter ``loop_delay`` L > 0
    computes each step for the measurement predicted L periods ahead from its last L
    commands (vsa_controller.delay); e_p, e_f are then recorded at the measurement (the
    step's own are at t_k + L T) and the delay each period applied as ``cmd_delay``
    (-1: none: the stale action). supervise: run the safety supervisor (limits from the controller's
    ``supervisor.*`` parameters) and, once it trips, command its safe hold (``tripped``).
    delay_known (with loop_delay > 0): each step predicts over the delay a_k its own command
    will have, from the commands that act over [t_k, t_k+a_k) given each one's own delay, as
    the realtime node does when it measures the delay (``delay_measured``); a_k = 0 steps
    are computed unpredicted.
    The controller parameter ``law`` picks the law (vsa_controller.laws; default 'vsa', the
    paper's); prediction, supervisor and safe hold use the VSA configuration's model.
    The paper's law on the controller's fast path, without loop_delay and supervisor, runs
    in :mod:`vsa_tools.fast_loop` (the same calls, one table row per step; general_loop=True
    runs the general loop instead, which gives the same Recording).
    """
    params = load_params(params_file_or_dict, overrides)
    cfg, unused = world_config(params[PLANT])
    law_name = str(params[CONTROLLER].get('law', DEFAULT_LAW))
    law = build_law(law_name, params[CONTROLLER])
    if law_name == 'vsa':                     # the paper's law is the VSA configuration itself
        ctrl, gains = law.ctrl, law.gains
    else:
        core = set(STRUCTURAL_DEFAULTS) | set(GAIN_NAMES)
        ctrl, gains = build({k: v for k, v in params[CONTROLLER].items() if k in core})   # the VSA configuration
    node_only = sorted(set(params[CONTROLLER]) - parameter_names(law_name))
    ctrl_joints = list(params[CONTROLLER].get('joints', STRUCTURAL_DEFAULTS['joints']))
    if not np.isclose(cfg.control_period, ctrl.T, rtol=0, atol=1e-12):
        raise ValueError(f'sample_time: controller {ctrl.T!r} s differs from the plant control_period '
                         f'{cfg.control_period!r} s; lockstep needs them equal')
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f'duration: {duration!r} must be > 0')
    steps = int(round(duration / cfg.control_period))
    arrival = _arrival_delays(command_delay, steps)
    stale_after, b_s = plant_staleness(params[PLANT])
    delayed = bool(arrival.any())
    arrival_k = arrival.tolist()
    loop_delay = check_loop_delay(params[CONTROLLER].get('loop_delay', 0))
    compensator = DelayCompensator(ctrl) if loop_delay else None
    limits = make_limits({k: v for k, v in params[CONTROLLER].items() if k.startswith('supervisor.')})
    sup = initial_supervisor_state()
    label = name or (Path(str(params_file_or_dict)).stem if not isinstance(params_file_or_dict, Mapping)
                     else 'scenario')
    rec = RecordingBuilder({'scenario': label, 'mode': 'fast', 'law': law_name, 'duration': duration,
                            'command_delay': command_delay if isinstance(command_delay, int) else arrival.tolist(),
                            'loop_delay': loop_delay, 'supervise': supervise,
                            'sample_time': ctrl.T, 'params': params, 'plant_params_not_in_world': unused,
                            'controller_params_not_in_core': node_only})
    world = World(cfg)
    try:
        idx = joint_order(world.joint_names, ctrl_joints)
        same_order = bool(np.array_equal(idx, np.arange(world.n)))   # then obs.q is q (a fresh array)
        fast = None if general_loop or not same_order else fast_step_of(law, loop_delay, supervise)
        if fast is not None:
            series = run_rows(world, law, fast, steps, stamp_time, arrival_k, stale_after, delayed,
                              _applied_command, progress, stale_damping=b_s)
            out = Recording(series, dict(rec.meta))
            out.check()
            return out
        state = law.initial_state()
        tau_world, zero_world = np.zeros(world.n), np.zeros(world.n)
        effort_l, started = world.effort_limits.tolist(), False    # (the stale action's)
        commands: list[np.ndarray] = []                 # tau_k of every step so far
        f_n_prev = qd_prev = w_hat = None
        zero = np.zeros(ctrl.dims.n)
        for k in range(steps):
            obs = world.observe()
            t = stamp_time(obs.t)
            q, qd = (obs.q, obs.qd) if same_order else (obs.q[idx], obs.qd[idx])
            f_n = law.force_from_wrench(q, obs.force, t)
            meas = Measurement(t, q, qd, f_n)
            if compensator is None:
                res = law.step(state, meas)
                e_p, e_f = res.diagnostics.e_p, res.diagnostics.e_f
            else:
                if delay_known:      # each command acts from its own state + its own delay on
                    L = min(arrival_k[k], MAX_LOOP_DELAY)       # (the node's cap too)
                    held = [_applied_command(j, arrival_k, stale_after, newest=k - 1) for j in range(k - 1, k + L)]
                    sent = [zero if i is None else commands[i] for i in held]
                else:
                    # what the controller knows: its own commands, the last L acting over
                    # [t_k, t_k+L), the one before over [t_k-1, t_k) (zero before the first)
                    L = loop_delay
                    sent = [commands[j] if j >= 0 else zero for j in range(k - loop_delay - 1, k)]
                w_hat = compensator.observe(meas, qd_prev, sent[0] if k else None, f_n_prev, w_hat)
                pred = compensator.predict(gains, meas, sent[1:], L, f_n_prev, None, w_hat)
                res = law.step(state, pred)
                e_p, e_f = measured_errors(ctrl, meas)
            d, tr = res.diagnostics, obs.truth
            tau = res.tau
            if supervise:
                sup = supervise_step(limits, sup, input_from_step(
                    t, d, f_n, ctrl.f_nd(t)[0], gains.Delta if gains.switching == 'sat' else None, e_p=e_p, e_f=e_f))
                if sup.tripped:
                    tau = safe_torque(ctrl, q, qd, t, limits)
            extra = {'tripped': sup.tripped} if supervise else {}
            applied = _applied_command(k, arrival_k, stale_after) if delayed else k
            if delayed:
                extra['cmd_delay'] = -1 if applied is None else k - applied
            rec.append(t=t, q=q, qd=qd, f_n=f_n, tau=tau, e_p=e_p, e_f=e_f, s=d.s,
                       delta_r=d.delta_r, beta_hat=state.beta_hat, saturated=d.saturated,
                       contact_lost=d.contact_lost, truth_r_f=tr.r_f, truth_r_p=tr.r_p, truth_f_n=tr.f_n,
                       truth_f_t=tr.f_t, truth_phi=tr.phi, **extra)
            state, f_n_prev, qd_prev = res.state, f_n, qd
            commands.append(tau)
            if applied is None:                 # the plant's stale action, zero before the first command
                world.step(np.array(stale_effort(obs.qd.tolist(), b_s, effort_l)) if started and b_s > 0.0
                           else zero_world)
            elif same_order:
                started = True
                world.step(commands[applied])
            else:
                started = True
                tau_world[idx] = commands[applied]
                world.step(tau_world)
            if progress is not None:
                progress(k + 1, steps)
    finally:
        world.close()
    if supervise:
        rec.meta['supervisor'] = {'tripped': sup.tripped, 'reason': sup.reason,
                                  'trip_time': sup.trip_time if sup.tripped else None}
    out = rec.build()
    out.check()
    return out


def summary(rec: Recording) -> str:
    """One line: rms e_f, max |e_p|, contact-lost and saturated steps, trips and applied delays."""
    e_f, e_p = np.asarray(rec['e_f']), np.asarray(rec['e_p'])
    text = (f"rms e_f {np.sqrt(np.mean(e_f ** 2)):.4f} N, max |e_p| {1e3 * np.max(np.abs(e_p)):.3f} mm, "
            f"contact lost {int(np.sum(rec['contact_lost']))} steps, saturated {int(np.sum(rec['saturated']))} steps")
    if 'tripped' in rec.series:
        tripped = np.flatnonzero(rec['tripped'])
        reason = rec.meta.get('supervisor', {}).get('reason', '')
        text += f", supervisor tripped at t = {rec['t'][tripped[0]]:.4f} s ({reason})" if tripped.size else ', no trip'
    if 'cmd_delay' in rec.series:
        dl = np.asarray(rec['cmd_delay'])
        text += ', applied delay ' + ', '.join(f'{int(v)}: {int(np.sum(dl == v))}' for v in np.unique(dl))
    return text


def plant_staleness(plant_params: Mapping[str, Any]) -> tuple[int, float]:
    """(D, b_s) of the realtime plant: the most periods a command may be old when it acts
    (the whole periods of ``max_command_delay``) and its ``stale_damping`` [N m s/rad],
    from the plant's section (the node's defaults where absent); ValueError as the node."""
    default = {p.name: p.default for p in NODE_PARAMS}
    D = plant_params.get('max_command_delay', default['max_command_delay'])
    b_s = plant_params.get('stale_damping', default['stale_damping'])
    check_node_value('max_command_delay', D)
    check_node_value('stale_damping', b_s)
    return int(D), float(b_s)


def jittered_delays(steps: int, choices: Sequence[int] = (1, 2), seed: int = 0) -> np.ndarray:
    """steps arrival delays drawn uniformly from ``choices`` [periods] (seeded): realtime's
    1 or 2 periods when compute plus transport sometimes exceed one."""
    return np.random.default_rng(seed).choice(np.asarray(choices, dtype=int), size=int(steps))


def stalled_delays(steps: int, start: int, length: int, background: int | Sequence[int] = 1) -> np.ndarray:
    """Arrival delays a_k (steps,) [periods] of a controller stall: ``background`` (one delay
    for every command, or one per command), except that the answers to the ``length`` states
    from ``start`` on all arrive at step start + length (a_k = start + length - k)."""
    a = _arrival_delays(background, steps).copy()
    k = np.arange(start, min(start + length, steps))
    a[k] = start + length - k
    return a


def _arrival_delays(command_delay: int | Sequence[int], steps: int) -> np.ndarray:
    """Per-command arrival delays a_k (steps,) from an int or a sequence; ValueError if bad."""
    if np.ndim(command_delay) == 0:
        if isinstance(command_delay, bool) or int(command_delay) != command_delay or command_delay < 0:
            raise ValueError(f'command_delay: {command_delay!r} must be a whole number of periods >= 0')
        return np.full(steps, int(command_delay))
    a = np.asarray(command_delay)
    if a.ndim != 1 or a.size < steps or not np.all(a == np.round(a)) or np.any(a < 0):
        raise ValueError(f'command_delay: need {steps} whole numbers of periods >= 0, got {a.size} values')
    return a[:steps].astype(int)


def _applied_command(j: int, arrival: Sequence[int], stale_after: int, newest: int | None = None) -> int | None:
    """The command k held over period j: the newest with k + a_k <= j and j - k <= stale_after
    (among commands 0 .. ``newest`` when given: those sent so far)."""
    top = j if newest is None else min(j, newest)
    for k in range(top, max(j - stale_after, 0) - 1, -1):
        if k + arrival[k] <= j:
            return k
    return None


def console_progress(label: str, every: float = 0.25) -> Progress:
    """A progress callback printing ``label  40 % (640/1600 steps)`` every ``every`` of the run."""
    state = {'next': 0.0}

    def report(k: int, n: int) -> None:
        if k / n + 1e-12 >= state['next'] or k == n:
            print(f'  {label}: {100 * k / n:5.1f} % ({k}/{n} steps)', flush=True)
            state['next'] = k / n + every
    return report


def timed_run(params: str | Path | Mapping[str, Any], duration: float,
              overrides: Mapping[str, Mapping[str, Any]] | None = None, label: str = 'run',
              quiet: bool = False, command_delay: int | Sequence[int] = 0,
              supervise: bool = False, delay_known: bool = False) -> tuple[Recording, float]:
    """run_scenario with console progress; returns the Recording and the wall time [s]."""
    t0 = time.perf_counter()
    rec = run_scenario(params, duration, overrides, None if quiet else console_progress(label), name=label,
                       command_delay=command_delay, supervise=supervise, delay_known=delay_known)
    wall = time.perf_counter() - t0
    rec.meta['wall_time'] = wall
    return rec, wall


def _parse_sweep(text: str) -> tuple[str, list[Any]]:
    """'Gamma=0.001,0.01' or 'Delta=[0.005,0.0075];[0.01,0.015]' -> (name, values)."""
    name, sep, values = text.partition('=')
    if not sep or not name or not values:
        raise ValueError(f'--sweep: {text!r} must be NAME=V1,V2,... (or V1;V2;... for list values)')
    parts = values.split(';') if ';' in values or values.strip().startswith('[') else values.split(',')
    return name.strip(), [yaml.safe_load(v) for v in parts]


def sweep(params: str | Path, duration: float, name: str, values: list[Any],
          command_delay: int = 0) -> list[dict[str, Any]]:
    """One fast run per value of the controller parameter ``name``; the report's metrics of each."""
    from .report import metrics
    rows = []
    for v in values:
        rec, wall = timed_run(params, duration, {CONTROLLER: {name: v}}, label=f'{name}={v}', quiet=True,
                              command_delay=command_delay)
        rows.append({name: v, **metrics(rec), 'wall_time': wall})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='vsa_fast_run', description=__doc__.split('\n\n')[0])
    ap.add_argument('params', help='params YAML (both nodes\' sections), e.g. config/paper_case1.yaml')
    ap.add_argument('--duration', type=float, default=4.0, help='simulated time [s] (default 4)')
    ap.add_argument('--out', type=Path, help='save the Recording here (.npz and .csv)')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.NAME=VALUE',
                    help="override one parameter, e.g. vsa_controller.Gamma=0.05 (YAML value)")
    ap.add_argument('--sweep', metavar='NAME=V1,V2,...',
                    help="sweep a controller parameter and print a table, e.g. Gamma=0.001,0.01,0.1 "
                         "or 'Delta=[0.005,0.0075];[0.01,0.015];[0.02,0.03]'")
    ap.add_argument('--delay', type=int, default=0, metavar='D',
                    help='apply each command D periods late (1 = what the realtime plant does; default 0 = lockstep)')
    ap.add_argument('--jitter', metavar='A,B,...',
                    help='instead of --delay: each command arrives a randomly drawn (--seed) one of these many '
                         'periods late, e.g. 1,2 (the realtime plant applies the newest arrived)')
    ap.add_argument('--seed', type=int, default=0, help='seed of --jitter (default 0)')
    ap.add_argument('--loop-delay', type=int, metavar='L',
                    help='the controller parameter loop_delay: compensate L periods of delay by prediction')
    ap.add_argument('--delay-known', action='store_true',
                    help='with --loop-delay > 0: predict each step over the delay its command will have (the '
                         'realtime node measures it: delay_measured), not the fixed loop_delay')
    ap.add_argument('--supervise', action='store_true',
                    help='run the safety supervisor (supervisor.* parameters) and hold safe once it trips')
    args = ap.parse_args(argv)
    if args.jitter:
        choices = [int(v) for v in args.jitter.split(',')]
        period = float(load_params(args.params)[PLANT].get('control_period', WorldConfig().control_period))
        args.delay = jittered_delays(int(round(args.duration / period)), choices, args.seed)
    if args.loop_delay is not None:
        args.set.append(f'{CONTROLLER}.loop_delay={args.loop_delay}')
    if args.sweep:
        name, values = _parse_sweep(args.sweep)
        rows = sweep(args.params, args.duration, name, values, args.delay)
        print(f'| {name} | rms e_p [mm] | rms e_f [N] | max e_f [N] | k_f_hat end [m/N] | TV tau [N m/s] |')
        print('|---|---|---|---|---|---|')
        for r in rows:
            tv = ', '.join(f'{v:.3g}' for v in r['tv_tau'])
            print(f"| {r[name]} | {1e3 * r['rms_e_p']:.4f} | {r['rms_e_f']:.4f} | {r['max_e_f']:.4f} | "
                  f"{r['k_f_hat_end']:.3e} | {tv} |")
        return 0
    overrides: dict[str, dict[str, Any]] = {}
    for item in args.set:
        key, sep, value = item.partition('=')
        node, dot, pname = key.partition('.')
        if not sep or not dot:
            ap.error(f'--set {item!r}: expected NODE.NAME=VALUE')
        overrides.setdefault(node, {})[pname] = yaml.safe_load(value)
    rec, wall = timed_run(args.params, args.duration, overrides, label=Path(args.params).stem,
                          command_delay=args.delay, supervise=args.supervise, delay_known=args.delay_known)
    sim = len(rec) * rec.meta['sample_time']
    print(f'{len(rec)} steps, {sim:.3f} s simulated in {wall:.2f} s wall: {sim / wall:.1f}x real time')
    print(summary(rec))
    if args.out:
        print(f'saved {rec.save(args.out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
