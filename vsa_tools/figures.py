"""The figures of the paper's Section 4, drawn from recorded data (matplotlib, PNG).

Yao, Chan and Wang, Automatica 30(9), 1994: Fig. 2 (the robot and the rotating surface
S of (33)), Fig. 3 (position error e_p), Fig. 4 (force error e_f), Fig. 5 (k_f_hat),
Fig. 6 (joint torques, case 1 and case 2). Every curve is a recorded series; nothing is
re-simulated here. The set-up picture places the arm with the URDF's kinematics
(Pinocchio) at the recorded joint angles and the surface at the recorded phi(t).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

from vsa_shared.paths import DEFAULT_URDF, resolve  # noqa: E402

from .recording import Recording  # noqa: E402
from .cases import CASE_NAMES, K_F_TRUE_DEFAULT, scenario_params  # noqa: E402

STYLE = {1: dict(color='tab:blue', lw=1.3), 2: dict(color='tab:red', lw=0.8, alpha=0.85),
         3: dict(color='tab:green', lw=1.3, ls='--')}
DPI = 130


def _label(c: int) -> str:
    return CASE_NAMES.get(c, f'case {c}')


def _params(rec: Recording, node: str) -> Mapping[str, Any]:
    return scenario_params(rec).get(node, {})


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_position_error(recs: Mapping[int, Recording], path: Path) -> Path:
    """Fig. 3: e_p(t) = r_p - r_pd [mm] of every case."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for c, r in sorted(recs.items()):
        ax.plot(r['t'], 1e3 * np.asarray(r['e_p'])[:, 0], label=_label(c), **STYLE.get(c, {}))
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set(xlabel='t [s]', ylabel='e_p = r_p - r_pd [mm]', title='Tracking error of position r_p (cf. Fig. 3)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_force_error(recs: Mapping[int, Recording], path: Path) -> Path:
    """Fig. 4: e_f(t) = f_n - f_nd [N]; (a) all cases, (b) the adaptive cases enlarged."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True)
    for c, r in sorted(recs.items()):
        e_f = np.asarray(r['e_f'])[:, 0]
        axes[0].plot(r['t'], e_f, label=_label(c), **STYLE.get(c, {}))
        if c in (1, 2):
            axes[1].plot(r['t'], e_f, label=_label(c), **STYLE.get(c, {}))
    axes[0].set(ylabel='e_f = f_n - f_nd [N]', title='Tracking error of force f_n (cf. Fig. 4)')
    axes[1].set(xlabel='t [s]', ylabel='e_f [N]', title='(b) adaptive cases 1 and 2, enlarged')
    for ax in axes:
        ax.axhline(0.0, color='k', lw=0.5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


def fig_k_f_hat(recs: Mapping[int, Recording], path: Path) -> Path:
    """Fig. 5: k_f_hat(t) [m/N] (beta_hat of (15)-(17)) against the true k_f = 1 / k_e."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    k_true = K_F_TRUE_DEFAULT
    for c, r in sorted(recs.items()):
        k_e = _params(r, 'vsa_plant_sim').get('surface.k_e')
        k_true = 1.0 / float(k_e) if k_e else k_true
        ax.plot(r['t'], np.asarray(r['beta_hat'])[:, 0], label=_label(c), **STYLE.get(c, {}))
    t_end = max(float(r['t'][-1]) for r in recs.values())
    ax.axhline(k_true, color='k', ls=':', lw=1.2, label=f'true k_f = 1/k_e = {k_true:g} m/N')
    ax.set(xlabel='t [s]', ylabel='k_f_hat [m/N]', title='Estimated value of k_f (cf. Fig. 5)', xlim=(0, t_end))
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_joint_torques(recs: Mapping[int, Recording], path: Path) -> Path:
    """Fig. 6: joint torques tau_i(t) [N m], case 1 (left) beside case 2 (right)."""
    cases = [c for c in (1, 2) if c in recs]
    n = np.asarray(recs[cases[0]]['tau']).shape[1]
    joints = list(_params(recs[cases[0]], 'vsa_controller').get('joints', [f'joint{i + 1}' for i in range(n)]))
    fig, axes = plt.subplots(n, len(cases), figsize=(9, 2.4 * n + 0.6), sharex=True, sharey='row', squeeze=False)
    for j, c in enumerate(cases):
        r = recs[c]
        for i in range(n):
            ax = axes[i][j]
            ax.plot(r['t'], np.asarray(r['tau'])[:, i], lw=0.6, color=STYLE[c]['color'])
            ax.set(ylabel=f'tau_{i + 1} ({joints[i]}) [N m]' if j == 0 else None)
            ax.grid(alpha=0.3)
        axes[0][j].set_title(_label(c), fontsize=10)
        axes[-1][j].set_xlabel('t [s]')
    fig.suptitle('Joint torque of the robot (cf. Fig. 6)')
    return _save(fig, path)


def fig_forces(recs: Mapping[int, Recording], path: Path) -> Path:
    """The true normal force f_n(t) [N] of every case with f_nd(t) = f_n - e_f: contact kept (f_n < 0)."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for c, r in sorted(recs.items()):
        ax.plot(r['t'], r['truth_f_n'], label=f'{_label(c)}: true f_n', **STYLE.get(c, {}))
    r = recs[min(recs)]
    f_nd = np.asarray(r['f_n'])[:, 0] - np.asarray(r['e_f'])[:, 0]
    ax.plot(r['t'], f_nd, color='k', ls=':', lw=1.2, label='f_nd = -10 + 5 cos(pi t)')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set(xlabel='t [s]', ylabel='f_n [N] (< 0: pressing)', title='Normal contact force (contact kept when f_n < 0)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _chain_points(urdf: str, joints: list[str], tool: str, q: np.ndarray) -> np.ndarray:
    """World x-y positions (p, 2) [m] of the joint origins of ``joints`` and the ``tool`` frame at q."""
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(resolve(urdf)))
    data = model.createData()
    qp = pin.neutral(model)
    for name, v in zip(joints, q):
        qp[model.joints[model.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(model, data, qp)
    pts = [data.oMi[model.getJointId(name)].translation for name in joints]
    pts.append(data.oMf[model.getFrameId(tool)].translation)
    return np.array(pts)[:, :2]


def fig_setup(rec: Recording, path: Path, instants: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0)) -> Path:
    """Fig. 2: the arm at a few recorded instants, the surface line S at phi(t) through the
    rotation (Z) axis (33), the rotation, and the task coordinates r_f, r_p of (34)."""
    cp, pp = _params(rec, 'vsa_controller'), _params(rec, 'vsa_plant_sim')
    urdf = str(cp.get('robot_description_file', DEFAULT_URDF))
    joints = list(cp.get('joints', ['joint1', 'joint2']))
    tool = str(cp.get('tool_frame', 'tool'))
    center = np.asarray(pp.get('surface.center', cp.get('surface.center', [0.0, 0.0])), dtype=float)
    r_fe = float(pp.get('surface.r_fe', 0.0008))
    t = np.asarray(rec['t'])
    fig, ax = plt.subplots(figsize=(6.6, 6.0))
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, len(instants)))
    half = 0.42
    for ti, col in zip(instants, colors):
        k = int(np.argmin(np.abs(t - ti)))
        phi = float(rec['truth_phi'][k])
        tan, nor = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
        line = center + r_fe * nor + np.outer([-0.12, half], tan)
        ax.plot(line[:, 0], line[:, 1], color=col, lw=2.5, alpha=0.55)
        ax.fill(*np.vstack([line, line[::-1] - 0.015 * nor]).T, color=col, alpha=0.15)  # material: r_f < r_fe
        pts = _chain_points(urdf, joints, tool, np.asarray(rec['q'][k]))
        ax.plot(pts[:, 0], pts[:, 1], '-o', color=col, lw=2.2, ms=4, label=f't = {t[k]:.2f} s, '
                f'phi = {np.degrees(phi):.1f} deg')
        ax.plot(*pts[-1], 'o', color='k', ms=3)
    ax.plot(*pts[0], 's', color='0.3', ms=9)
    ax.annotate('base (joint 1)', pts[0], xytext=(6, -14), textcoords='offset points', fontsize=8)
    ax.plot(*center, 'k+', ms=12, mew=2)
    ax.annotate('Z axis (rotation axis of S)', center, xytext=(-20, -16), textcoords='offset points', fontsize=8)
    arc = np.linspace(np.pi / 4, np.pi / 2, 30)
    rad = 0.33
    ax.add_patch(FancyArrowPatch(center + rad * np.array([np.cos(arc[0]), np.sin(arc[0])]),
                                 center + rad * np.array([np.cos(arc[-1]), np.sin(arc[-1])]),
                                 connectionstyle='arc3,rad=0.2', arrowstyle='<|-|>', mutation_scale=14, color='k'))
    ax.annotate('phi(t) = 3pi/8 - (pi/8) cos(pi t / 2)\n(S turns about Z)', center + np.array([0.02, rad + 0.03]),
                fontsize=8, ha='left', va='bottom')
    k = int(np.argmin(np.abs(t - instants[len(instants) // 2])))
    phi = float(rec['truth_phi'][k])
    tan, nor = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
    r_p = float(rec['truth_r_p'][k])
    foot = center + r_p * tan
    ax.annotate('', foot - 0.03 * nor, center - 0.03 * nor, arrowprops=dict(arrowstyle='<->', color='tab:red'))
    ax.annotate('r_p', center + 0.5 * r_p * tan - 0.06 * nor, color='tab:red', fontsize=10)
    ax.annotate('', foot + 0.07 * nor, foot, arrowprops=dict(arrowstyle='->', color='tab:purple'))
    ax.annotate('r_f', foot + 0.08 * nor, color='tab:purple', fontsize=10, ha='center', va='bottom')
    ax.annotate('S', center + r_fe * nor + half * tan, xytext=(4, 4), textcoords='offset points', fontsize=11)
    ax.set(xlabel='x [m]', ylabel='y [m]', title='Configuration of the robot (cf. Fig. 2), recorded case 1')
    ax.set_aspect('equal')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower left')
    return _save(fig, path)


def write_figures(recs_by_case: Mapping[int, Recording], outdir: str | Path) -> list[Path]:
    """All figures into ``outdir``: fig2_setup, fig3_position_error, fig4_force_error,
    fig5_k_f_hat, fig6_joint_torques, normal_force (PNG). Returns the paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    recs = {int(c): r for c, r in recs_by_case.items()}
    paths = [fig_setup(recs[min(recs)], outdir / 'fig2_setup.png'),
             fig_position_error(recs, outdir / 'fig3_position_error.png'),
             fig_force_error(recs, outdir / 'fig4_force_error.png'),
             fig_k_f_hat(recs, outdir / 'fig5_k_f_hat.png')]
    if any(c in recs for c in (1, 2)):
        paths.append(fig_joint_torques(recs, outdir / 'fig6_joint_torques.png'))
    paths.append(fig_forces(recs, outdir / 'normal_force.png'))
    return paths
