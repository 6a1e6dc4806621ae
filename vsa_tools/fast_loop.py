"""The ROS-free runner's loop for the paper's law on its compiled path, one table row per step.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4. :func:`vsa_tools.fast_run.run_scenario`
steps a world and a law the way the two nodes do in lockstep. For the paper's law ('vsa',
'vsc') on the controller's fast path, with no delay compensation and no supervisor (the paper
case, a sweep), this loop makes the very same calls with less around them:

    1. ``World.read`` at t_k: q, q', the tool-frame force and the truth, as plain numbers;
    2. the step's kinematics and dynamics terms (``FastStep.pinocchio_terms``), then f_n
       from the wrench, (9), with the tool rotation of that same pass (what the
       controller's ``force_from_wrench`` computes with a pass of its own);
    3. the step (10)-(25): the kernel writes tau_k, the next beta_hat and the diagnostics
       straight into row k of one preallocated table (its output layout), so no
       Measurement, StepResult or Diagnostics objects are made per step;
    4. ``World.step`` holds the command of period k (tau_k, or with a command delay the one
       ``fast_run._applied_command`` picks) to t_k+1.

A step the kernel does not answer (a fault: singular J_q, non-finite torque) is answered by
``VSAController.step_reference`` and written into its row the same way, as ``ctrl.step``
does. The Recording is built from the table's columns: it equals the general loop's
(``run_scenario(..., general_loop=True)``) number for number, which the tests check.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from vsa_controller.controller import ControllerState, Measurement, VSAController
from vsa_controller.fast_kernel import SURFACE_GIVEN
from vsa_controller.laws import VSALaw
from vsa_plant_sim.command_gate import stale_action
from vsa_plant_sim.world import World


def fast_step_of(law: Any, loop_delay: int, supervise: bool):
    """The controller's FastStep when this loop can run ``law`` (the paper's law on its
    fast path, no delay compensation, no supervisor), else None."""
    if type(law) is not VSALaw or loop_delay or supervise:
        return None
    return law.ctrl.fast_path()


def _write_result(layout: dict[str, slice], n_out: int, res, out: np.ndarray) -> None:
    """A StepResult of the reference path into a kernel-layout row ``out`` (n_out,)."""
    d = res.diagnostics
    out[layout['tau']] = res.tau
    out[layout['beta_hat']] = res.state.beta_hat
    for name in ('e_p', 'e_f', 's', 'z', 'z_1_dot', 'delta_r', 'r', 'r_dot', 'T_r', 'tau_raw'):
        out[layout[name]] = getattr(d, name)
    out[layout['K_f_hat']] = np.ravel(d.K_f_hat)
    out[n_out - 3:] = (float(d.saturated), float(d.contact_lost), float(d.sigma_min))


def run_rows(world: World, law: VSALaw, fast, steps: int, stamp_time: Callable[[float], float],
             arrival: Sequence[int], stale_after: int, delayed: bool,
             applied_command: Callable[[int, Sequence[int], int], int | None],
             progress: Callable[[int, int], None] | None = None, stale_damping: float = 0.0) -> dict[str, Any]:
    """``steps`` control steps of ``law`` on ``world`` (joints in the same order); the
    series of the general loop's Recording (same names, same order, same numbers). A
    period with no command to apply takes the plant's stale action (``stale_damping``,
    :func:`~vsa_plant_sim.command_gate.stale_action`) once a command has acted, zero
    effort before."""
    ctrl: VSAController = law.ctrl
    gains, L, n_out = law.gains, fast.layout, fast.n_out
    n, m, k_dim = ctrl.dims.n, ctrl.dims.m, ctrl.dims.k
    table = np.empty((steps, n_out))
    betas = np.empty((steps, k_dim))
    q_rows: list[list[float]] = []
    qd_rows: list[list[float]] = []
    f_rows = np.empty((steps, m))
    t_col: list[float] = []
    truth: list[tuple] = []
    zero = np.zeros(n)
    limits, started = world.effort_limits.tolist(), False       # (the stale action's)
    cmd_delay: list[int] = []
    beta = np.ascontiguousarray(law.initial_state().beta_hat, dtype=float)
    s_tau, s_beta = L['tau'], L['beta_hat']
    no_geo = np.zeros(0)
    read, advance = world.read, world.step
    kinematics, force_at, kernel_into = fast.pinocchio_terms, fast.force_at_last_placement, fast.kernel_into
    given = fast.surface_kind == SURFACE_GIVEN
    for k in range(steps):
        r = read()
        t = stamp_time(r.t)
        q, qd, F = np.array(r.q), np.array(r.qd), np.array(r.force)
        out = table[k]
        if given:                       # a surface the kernel does not know: its evaluate per step
            f_n = ctrl.force_from_wrench(q, F, t)
            answered = fast.step_into(gains, q, qd, f_n, t, beta, False, out)
        else:                           # (9) from the placement of the step's own kinematics pass
            x3, J6, dJ6 = kinematics(q, qd)
            f_n = force_at(F, t)
            answered = kernel_into(x3, J6, dJ6, no_geo, gains, q, qd, f_n, t, beta, False, out)
        if not answered:
            _write_result(L, n_out, ctrl.step_reference(gains, ControllerState(beta_hat=beta),
                                                        Measurement(t, q, qd, f_n)), out)
        betas[k] = beta
        q_rows.append(r.q)
        qd_rows.append(r.qd)
        f_rows[k] = f_n
        t_col.append(t)
        truth.append(r.truth)
        beta = out[s_beta]
        if delayed:
            applied = applied_command(k, arrival, stale_after)
            cmd_delay.append(-1 if applied is None else k - applied)
            if applied is not None:
                started = True
                advance(table[applied, s_tau])
            elif started:                                  # the plant's stale action
                advance(np.asarray(stale_action(r.qd, stale_damping, limits, zero)))
            else:
                advance(zero)
        else:
            advance(out[s_tau])
        if progress is not None:
            progress(k + 1, steps)
    tr = np.array(truth, dtype=float).reshape(steps, 5)
    series = {'t': np.array(t_col, dtype=float), 'q': np.array(q_rows, dtype=float).reshape(steps, n),
              'qd': np.array(qd_rows, dtype=float).reshape(steps, n), 'f_n': f_rows,
              'tau': table[:, s_tau], 'e_p': table[:, L['e_p']], 'e_f': table[:, L['e_f']], 's': table[:, L['s']],
              'delta_r': table[:, L['delta_r']], 'beta_hat': betas, 'saturated': table[:, n_out - 3],
              'contact_lost': table[:, n_out - 2], 'truth_r_f': tr[:, 0], 'truth_r_p': tr[:, 1],
              'truth_f_n': tr[:, 2], 'truth_f_t': tr[:, 3], 'truth_phi': tr[:, 4]}
    if delayed:
        series['cmd_delay'] = np.array(cmd_delay, dtype=float)
    return series
