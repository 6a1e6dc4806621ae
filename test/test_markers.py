"""The RViz markers' geometry against the plant's own ground truth (vsa_plant_sim.world.World
and its RotatingPlane (33)-(34)): the links' tool point is the plant's tool, the drawn surface
face is the plant's r_f = r_fe at the truth's phi, the force arrows lie along its normal."""
from __future__ import annotations

import numpy as np
import pytest

from vsa_shared.paths import resolve

FK_TOL = 1e-9
"""[m] Pinocchio (double) against PyBullet's tool point, which the plant computes from the
centre-of-mass frame in double precision (its link frames are single precision)."""
GEOM_TOL = 1e-12
"""[m] (or relative) the same closed forms evaluated two ways."""


@pytest.fixture(scope='module')
def world_steps():
    from vsa_plant_sim.world import World
    from vsa_tools.fast_run import load_params, world_config
    plant = load_params('package://vsa_control/config/paper_case1.yaml')['vsa_plant_sim']
    cfg, _ = world_config(plant)
    rows = []
    with World(cfg) as world:
        for k in range(30):
            obs = world.observe()
            rows.append((obs, world.t))
            world.step(np.array([2.0, -1.0]) * np.sin(0.3 * k))
        plane = world.plane
    return plant, plane, rows


def kinematics(plant):
    from vsa_tools.markers import ArmKinematics
    return ArmKinematics(resolve(plant['robot_description_file']), plant['joints'], plant['tool_frame'])


def geometry(plant):
    from vsa_tools.markers import SurfaceGeometry
    return SurfaceGeometry.from_params(plant)


def test_links_end_at_the_plants_tool_point(world_steps):
    plant, _, rows = world_steps
    arm = kinematics(plant)
    for obs, _ in rows:
        pts = arm.points(obs.q)
        assert pts.shape == (3, 3)
        np.testing.assert_allclose(pts[-1], obs.truth.position, rtol=0, atol=FK_TOL)
        np.testing.assert_allclose(pts[0], [-0.35, 0.05, 0.0], rtol=0, atol=1e-15)   # joint 1 (the URDF base)
        np.testing.assert_allclose(np.linalg.norm(pts[1] - pts[0]), 0.40, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pts[2] - pts[1]), 0.30, rtol=0, atol=1e-12)
    assert np.ptp([o.truth.position[0] for o, _ in rows]) > 1e-4, 'the arm moved: the check is not vacuous'


def test_surface_face_is_the_plants_surface_at_the_truths_phi(world_steps):
    from vsa_tools.markers import surface_line, surface_slab
    plant, plane, rows = world_steps
    geom = geometry(plant)
    arm = kinematics(plant)
    for obs, t in rows:
        phi = obs.truth.phi
        assert phi == plane.phi(t) == geom.phi(t)
        p0, p1 = surface_line(geom, phi)
        for p, r_p in ((p0, geom.r_p_range[0]), (p1, geom.r_p_range[1])):
            r_f_p, r_p_p = plane.task_coordinates(p, t)    # the plant's (34)
            assert abs(r_f_p - plane.r_fe) <= GEOM_TOL and abs(r_p_p - r_p) <= GEOM_TOL
        # the tool's signed distance from the drawn face is the truth's r_f - r_fe
        x = arm.points(obs.q)[-1]
        d = p1[:2] - p0[:2]
        v = x[:2] - p0[:2]
        dist = (d[0] * v[1] - d[1] * v[0]) / np.linalg.norm(d)
        assert abs(dist - (obs.truth.r_f - plane.r_fe)) <= FK_TOL
        centre, yaw, size = surface_slab(geom, phi)
        r_f_c, r_p_c = plane.task_coordinates(centre, t)
        assert abs(r_f_c - (plane.r_fe - geom.depth / 2)) <= GEOM_TOL
        assert abs(r_p_c - np.mean(geom.r_p_range)) <= GEOM_TOL and yaw == phi
        assert size == (geom.r_p_range[1] - geom.r_p_range[0], geom.depth, geom.height)


def test_force_arrows_along_the_plants_normal_into_the_surface(world_steps):
    from vsa_tools.markers import force_arrow, scene
    plant, plane, rows = world_steps
    obs, t = min(rows, key=lambda row: row[0].truth.f_n)   # pressing hardest
    arm_pts = kinematics(plant).points(obs.q)
    scale = 0.004
    f_n = obs.truth.f_n
    assert f_n < 0, 'in contact'
    tail, tip = force_arrow(arm_pts[-1], f_n, obs.truth.phi, scale)
    np.testing.assert_allclose(tip - tail, scale * f_n * plane.normal(obs.truth.phi), rtol=0, atol=GEOM_TOL)
    assert plane.task_coordinates(tip, t)[0] < plane.task_coordinates(tail, t)[0], 'a push points into the surface'
    path = np.array([arm.points(o.q)[-1] for arm in [kinematics(plant)] for o, _ in rows])
    markers = scene(geometry(plant), obs.truth.phi, arm_pts, f_n, -10.0, path, force_scale=scale)
    by_ns = {m.ns: m for m in markers}
    assert [m.kind for m in markers] == ['CUBE', 'LINE_STRIP', 'LINE_LIST', 'SPHERE_LIST', 'ARROW', 'ARROW',
                                         'LINE_STRIP']
    np.testing.assert_array_equal(by_ns['links'].points, arm_pts[[0, 1, 1, 2]])
    np.testing.assert_array_equal(by_ns['tool_path'].points, path)
    np.testing.assert_allclose(np.linalg.norm(np.diff(by_ns['f_nd'].points, axis=0)), scale * 10.0, rtol=1e-12)
    assert 'f_n' not in {m.ns for m in scene(geometry(plant), 0.0, arm_pts, float('nan'), None, path[:1])}


def test_render_markers_writes_a_png(tmp_path, world_steps):
    import matplotlib.image as mpimg

    from vsa_tools.markers import render_markers, scene
    plant, _, rows = world_steps
    obs, _ = rows[-1]
    arm_pts = kinematics(plant).points(obs.q)
    out = render_markers(scene(geometry(plant), obs.truth.phi, arm_pts, obs.truth.f_n, -10.0, arm_pts[-1:]),
                         tmp_path / 'm.png', title='test')
    img = mpimg.imread(out)
    assert img.shape[:2] == (672, 768) and img[..., :3].std() > 0.05   # 6.4 x 5.6 in at 120 dpi, not blank


def test_bad_inputs_name_the_field():
    from vsa_tools.markers import ArmKinematics, MarkerSpec
    with pytest.raises(ValueError, match='kind'):
        MarkerSpec('x', 'TEXT', np.zeros((0, 3)), (1, 1, 1), (1, 1, 1, 1))
    urdf = resolve('package://vsa_control/urdf/two_link_arm.urdf')
    with pytest.raises(ValueError, match='joints'):
        ArmKinematics(urdf, ['joint1'])
    with pytest.raises(ValueError, match='tool_frame'):
        ArmKinematics(urdf, ['joint1', 'joint2'], 'nope')


def test_the_readme_figure_markers_follow_the_run(world_steps):
    from vsa_tools.fast_run import run_scenario
    from vsa_tools.rviz_figure import markers_of
    plant = world_steps[0]
    rec = run_scenario('package://vsa_control/config/paper_case1.yaml', 0.05)
    by_ns = {m.ns: m for m in markers_of(rec, plant, force_scale=0.01)}
    arm = kinematics(plant)
    np.testing.assert_allclose(by_ns['tool_path'].points, [arm.points(q)[-1] for q in rec['q']], rtol=0, atol=1e-15)
    f_nd = rec['f_n'][-1, 0] - rec['e_f'][-1, 0]
    assert np.linalg.norm(np.diff(by_ns['f_nd'].points, axis=0)) == pytest.approx(0.01 * abs(f_nd), rel=1e-12)
    assert len(by_ns['tool_path'].points) == len(rec) == 20


def test_normal_force_from_the_wrench_is_the_plants_truth(world_steps):
    """The plant's wrench (the force on the surface in the tool frame, analytic contact, no noise)
    rotated by the model's tool frame gives the truth's f_n."""
    from vsa_tools.markers import normal_force
    plant, _, rows = world_steps
    arm = kinematics(plant)
    pressed = [(o, t) for o, t in rows if o.truth.f_n < -1.0]
    assert len(pressed) > 5
    for obs, _ in pressed:
        f_n = normal_force(arm.frame_rotation(obs.q, 'tool'), obs.force, obs.truth.phi)
        assert abs(f_n - obs.truth.f_n) <= GEOM_TOL * abs(obs.truth.f_n)   # observed: 2.5e-16 relative
