"""The paper's arm (our choice, the paper is silent): the whole Section 4 task is reachable
and well conditioned, as the README states; the README's parameter list matches the table."""
import re

import numpy as np

from core_support import paper_initial_q, two_link_params
from vsa_controller.config import build
from vsa_tools.gen_docs import README, RESULTS, render

#: The task of Section 4: r_p in [0, 0.28] m at phi in [pi/4, pi/2], r_f within millimetres.
PHI = np.linspace(np.pi / 4, np.pi / 2, 31)
R_P = np.linspace(0.0, 0.28, 29)
R_F = (-0.003, -0.0002, 0.0008, 0.003)


def task_singular_values():
    ctrl, _ = build({})
    p = two_link_params()
    out = []
    for phi in PHI:
        for r_p in R_P:
            for r_f in R_F:
                q = paper_initial_q(r_f, r_p, phi)
                js = ctrl.model.evaluate(q, np.zeros(2))
                x_goal = r_p * np.array([np.cos(phi), np.sin(phi)]) + r_f * np.array([-np.sin(phi), np.cos(phi)])
                assert np.linalg.norm(js.x - x_goal) < 1e-12          # reachable (IK exact)
                reach = np.linalg.norm(x_goal - p.base)
                assert abs(p.l1 - p.l2) + 0.2 < reach < p.l1 + p.l2 - 0.1   # far from both boundaries
                geo = ctrl.surface.evaluate(js.x, np.zeros(2), 0.0)
                out.append(np.linalg.svd(geo.J_r @ js.J, compute_uv=False))
    return np.array(out)


def test_whole_task_is_reachable_and_well_conditioned_as_documented():
    sv = task_singular_values()
    sigma_min = sv[:, -1].min()
    stated = float(re.search(r'smallest singular value of J_q over the task is ([0-9.]+) m', README.read_text())[1])
    assert abs(sigma_min - stated) < 0.001
    assert sigma_min > 0.15
    assert (sv[:, 0] / sv[:, -1]).max() < 4.0


def test_readme_parameter_lists_and_results_are_generated_from_their_sources():
    text = README.read_text()
    assert render(text, RESULTS.read_text()) == text, 'run: python -m vsa_tools.gen_docs'
