"""The README's RViz picture: the visualizer's markers of a short ROS-free run, drawn from above.

Runs a scenario with the fast runner (:func:`vsa_tools.fast_run.run_scenario`, same core and
world as the nodes) for ``--duration`` simulated seconds and draws, with
:func:`vsa_tools.markers.render_markers`, the markers the ``vsa_visualizer`` node would
publish at the last step: the surface at the plant's phi, the measured and desired normal
force, the tool path of the whole run and the links by forward kinematics of the measured q.

    python -m vsa_tools.rviz_figure [--params paper_case1] [--duration 1.5] [--out docs/figures/rviz_markers.png]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vsa_shared.paths import resolve

from .fast_run import load_params, run_scenario
from .markers import ArmKinematics, MarkerSpec, SurfaceGeometry, render_markers, scene, surface_line
from .recording import Recording


def markers_of(rec: Recording, plant: dict, k: int = -1, force_scale: float = 0.004) -> list:
    """The visualizer's markers at row ``k`` of a recording (path: rows 0..k), for the plant's
    flat parameters ``plant``; f_nd = f_n - e_f."""
    arm = ArmKinematics(resolve(plant['robot_description_file']), plant['joints'], plant['tool_frame'])
    q = np.asarray(rec['q'])
    k = k % len(q)
    path = np.array([arm.points(qi)[-1] for qi in q[:k + 1]])
    f_n = float(np.asarray(rec['f_n'])[k, 0])
    f_nd = f_n - float(np.asarray(rec['e_f'])[k, 0])
    return scene(SurfaceGeometry.from_params(plant), float(rec['truth_phi'][k]), arm.points(q[k]), f_n, f_nd, path,
                 force_scale)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='vsa_rviz_figure', description=__doc__.split('\n\n')[0])
    ap.add_argument('--params', default='config/paper_case1.yaml', help='scenario params file')
    ap.add_argument('--duration', type=float, default=1.5, help='simulated seconds (default 1.5)')
    ap.add_argument('--out', type=Path, default=Path('docs/figures/rviz_markers.png'), help='PNG to write')
    a = ap.parse_args(argv)
    if not a.duration > 0:
        ap.error(f'--duration: {a.duration!r} must be > 0')
    plant = load_params(a.params)['vsa_plant_sim']
    rec = run_scenario(a.params, a.duration)
    k = len(rec) - 1
    t = float(rec['t'][k])
    title = (f'{Path(a.params).stem}, t = {t:.3f} s: f_n = {rec["f_n"][k, 0]:.2f} N, '
             f'f_nd = {rec["f_n"][k, 0] - rec["e_f"][k, 0]:.2f} N, phi = {np.degrees(rec["truth_phi"][k]):.1f} deg')
    geom = SurfaceGeometry.from_params(plant)
    start = MarkerSpec('surface r_f = r_fe at t = 0', 'LINE_STRIP', surface_line(geom, float(rec['truth_phi'][0])),
                       (0.002, 0.0, 0.0), (0.4, 0.4, 0.4, 0.6))   # where it was: it turns about the z axis at c
    out = render_markers([start, *markers_of(rec, plant, k)], a.out, title=title)
    print(f'vsa_rviz_figure: {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
