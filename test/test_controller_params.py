"""The controller's parameters: shipped params files against GAIN_TABLE (and the robust
law's ROBUST_TABLE) and the paper's cases, the declarations from the table, live changes
and their refusal, reset_adaptation."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from vsa_controller.config import STRUCTURAL_DEFAULTS
from vsa_controller.delay import DELAY_PARAMS
from vsa_controller.gains import GAIN_NAMES, GAIN_TABLE, Dims, defaults, make_gains
from vsa_controller.robust_gains import PREFIX, ROBUST_NAMES, make_robust_gains
from vsa_controller.supervisor import PREFIX as SUPERVISOR_PREFIX
from vsa_controller.supervisor import SUPERVISOR_NAMES
from vsa_shared.paths import SOURCE_ROOT

CASES = {1: {'switching': 'sat', 'adaptation': 'adaptive'},
         2: {'switching': 'sgn', 'adaptation': 'adaptive'},
         3: {'switching': 'sat', 'adaptation': 'fixed'}}


def flat(d: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in d.items():
        out.update(flat(v, f'{prefix}{k}.') if isinstance(v, dict) else {f'{prefix}{k}': v})
    return out


#: params files of other laws: name -> the paper case they extend (law selected by ``law``)
LAW_FILES = {'robust_case1': 1}
#: controller keys a law file may add: the law selector and the robust law's table
LAW_KEYS = {'law'} | set(ROBUST_NAMES)


def sections(case: int | str) -> tuple[dict, dict]:
    name = case if isinstance(case, str) else f'paper_case{case}'
    doc = yaml.safe_load((SOURCE_ROOT / 'config' / f'{name}.yaml').read_text())
    return flat(doc['vsa_plant_sim']['ros__parameters']), flat(doc['vsa_controller']['ros__parameters'])


@pytest.mark.parametrize('case', sorted(CASES) + sorted(LAW_FILES))
def test_params_file_gain_keys_are_the_gain_table(case):
    from vsa_controller.node import NODE_PARAMS
    _, ctrl = sections(case)
    gains = {k: v for k, v in ctrl.items() if k in GAIN_NAMES}
    assert set(gains) == set(GAIN_NAMES), f'missing {set(GAIN_NAMES) - set(gains)}'
    unknown = (set(ctrl) - set(GAIN_NAMES) - set(STRUCTURAL_DEFAULTS) - set(NODE_PARAMS) - set(DELAY_PARAMS)
               - {f'{SUPERVISOR_PREFIX}{name}' for name in SUPERVISOR_NAMES} - {'use_sim_time', 'mode'} - LAW_KEYS)
    assert not unknown, f'keys the controller does not declare: {unknown}'
    assert ctrl['use_sim_time'] is True
    make_gains(gains, Dims(2, 1, 1))
    # typed ROS parameters: every number a float (a YAML integer would not load into a double)
    numeric = ([g.name for g in GAIN_TABLE if g.kind not in ('choice', 'bool')]
               + [k for k in ctrl if k.startswith(PREFIX)])
    for name in numeric:
        values = ctrl[name] if isinstance(ctrl[name], list) else [ctrl[name]]
        assert all(isinstance(v, float) for v in values), f'{name}: {ctrl[name]!r} must be floats'


def test_robust_params_file_is_case_1_with_the_robust_law():
    """Every robust.* name given and valid; the plant and the paper's gains are case 1's; the
    prior stiffness interval covers the soft and the stiff surfaces (500 .. 50000 N/m)."""
    from vsa_controller.robust import build_robust
    plant, ctrl = sections('robust_case1')
    plant_1, ctrl_1 = sections(LAW_FILES['robust_case1'])
    assert ctrl['law'] == 'robust_vsa'
    robust = {k: v for k, v in ctrl.items() if k.startswith(PREFIX)}
    assert set(robust) == set(ROBUST_NAMES), f'missing {set(ROBUST_NAMES) - set(robust)}'
    make_robust_gains(robust)
    assert plant == plant_1
    changed = {k for k in set(ctrl) | set(ctrl_1) if ctrl.get(k) != ctrl_1.get(k)}
    assert changed == {'law'} | set(ROBUST_NAMES), changed
    assert ctrl['robust.k_e_min'] <= 500.0 and ctrl['robust.k_e_max'] >= 50000.0
    build_robust(ctrl)


@pytest.mark.parametrize('case', sorted(CASES))
def test_params_file_is_the_papers_case(case):
    plant, ctrl = sections(case)
    want = {**defaults(), **CASES[case], 'beta_hat_0': [0.002]}
    for name in ('K_s', 'epsilon', 'D_f', 'D_p', 'Gamma', 'Delta', 'switching', 'adaptation', 'beta_hat_0',
                 'K_e_hat', 'delta_Ke', 'mu_max'):
        assert ctrl[name] == want[name], name
    assert ctrl['Delta'] == [0.01, 0.015] and ctrl['K_s'] == [100.0, 100.0] and ctrl['D_p'] == [20.0]
    assert (plant['surface.k_e'], plant['surface.mu'], plant['surface.r_fe']) == (5000.0, 0.2, 0.0008)
    assert (plant['initial.r_f'], plant['initial.r_p'], plant['control_period']) == (-0.0002, 0.0, 0.0025)
    assert plant['physics_steps_per_control'] == 5 and plant['gravity'] == [0.0, 0.0, -9.81]
    # the unmodelled effects stay inside the controller's bounds (10)
    for truth, bound in (('joint_viscous_friction', 'joint_viscous_bound'),
                         ('joint_coulomb_friction', 'joint_coulomb_bound'),
                         ('disturbance.amplitude', 'disturbance_bound')):
        assert np.all(np.array(plant[truth]) <= np.array(ctrl[bound])), (truth, bound)
    assert plant['disturbance.frequency'] == [1.5, 1.5]
    assert all(v == [0.0] for k, v in plant.items() if k.startswith('noise.') and k != 'noise.seed')
    assert ctrl['sample_time'] == plant['control_period']
    for key in ('phi_mean', 'phi_amplitude', 'phi_omega'):
        assert math.isclose(ctrl[f'surface.{key}'], plant[f'surface.{key}'], rel_tol=0, abs_tol=1e-15)
    assert not {'surface.k_e', 'surface.mu', 'surface.r_fe'} & set(ctrl), 'the unknowns are not the controller\'s'


def test_delay_and_supervisor_parameters_do_not_collide_with_the_others():
    from vsa_controller.node import NODE_PARAMS
    others = set(GAIN_NAMES) | set(STRUCTURAL_DEFAULTS) | set(NODE_PARAMS)
    supervisor = {f'{SUPERVISOR_PREFIX}{name}' for name in SUPERVISOR_NAMES}
    assert not (set(DELAY_PARAMS) | supervisor) & others
    # a params file may carry them: the accepted set above is exactly these names
    assert set(DELAY_PARAMS) == {'loop_delay'} and f'{SUPERVISOR_PREFIX}max_e_p' in supervisor


def test_plant_section_keys_are_plant_parameters():
    from vsa_plant_sim.params import NODE_PARAMS, WORLD_PARAMS
    known = {p.name for p in WORLD_PARAMS + NODE_PARAMS} | {'joints', 'use_sim_time'}
    for case in list(CASES) + list(LAW_FILES):
        plant, _ = sections(case)
        assert set(plant) <= known, f'case {case}: {set(plant) - known}'


@pytest.mark.ros
def test_every_gain_is_a_described_parameter_and_structure_is_read_only(ros_context):

    from vsa_controller.node import VSAControllerNode
    node = VSAControllerNode(context=ros_context)
    try:
        for spec in GAIN_TABLE:
            d = node.describe_parameter(spec.name)
            assert spec.meaning in d.description and spec.valid_range() in d.description and spec.unit in d.description
            assert not d.read_only
            if spec.kind not in ('choice', 'bool'):
                assert d.dynamic_typing, spec.name      # integers accepted; make_gains validates
        for name in STRUCTURAL_DEFAULTS:
            assert node.describe_parameter(name).read_only, name
        for name in ('K_e', 'k_e', 'mu', 'r_fe', 'surface.k_e'):
            assert not node.has_parameter(name)
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_live_change_is_validated_applied_and_keeps_the_adaptation_state(ros_context):
    from rclpy.parameter import Parameter

    from vsa_controller.node import VSAControllerNode
    node = VSAControllerNode(context=ros_context)
    try:
        from vsa_controller.controller import ControllerState
        node._state = ControllerState(beta_hat=np.array([0.0011]))
        ok = node.set_parameters([Parameter('K_s', value=[50.0, 50.0])])[0]
        assert ok.successful
        np.testing.assert_array_equal(node._gains.K_s, np.diag([50.0, 50.0]))
        np.testing.assert_array_equal(node._state.beta_hat, [0.0011])
        bad = {'K_s': [-1.0, 100.0], 'epsilon': [float('nan'), 1.0], 'D_p': [20.0, 20.0, 1.0],
               'Delta': [0.01], 'switching': 'tanh', 'beta_hat_0': [0.5]}
        for name, value in bad.items():
            res = node.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful and res.reason.startswith(f'{name}:'), (name, res.reason)
        ints = node.set_parameters([Parameter('K_s', value=[60, 70])])[0]   # integers: fine
        assert ints.successful, ints.reason
        np.testing.assert_array_equal(node._gains.K_s, np.diag([60.0, 70.0]))
        for value in ('fast', [True, False], True):                        # not numbers: refused
            res = node.set_parameters([Parameter('K_s', value=value)])[0]
            assert not res.successful and 'K_s' in res.reason, value
        assert node.set_parameters([Parameter('K_s', value=[50.0, 50.0])])[0].successful
        ro = node.set_parameters([Parameter('sample_time', value=0.001)])[0]
        assert not ro.successful and 'read-only' in ro.reason
        np.testing.assert_array_equal(node._gains.K_s, np.diag([50.0, 50.0]))
        assert list(node.get_parameter('K_s').value) == [50.0, 50.0]
        assert node._gains.switching == 'sat' and node._ctrl.T == 0.0025
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_reset_adaptation_service_returns_beta_hat_0(ros_context, spin_until):
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from vsa_controller.controller import ControllerState
    from vsa_controller.node import VSAControllerNode
    node = VSAControllerNode(context=ros_context)
    client_node = __import__('rclpy').create_node('reset_client', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(client_node)
    try:
        node._state = ControllerState(beta_hat=np.array([0.0007]))
        cli = client_node.create_client(Trigger, '/vsa_controller/reset_adaptation')
        assert spin_until(ex, cli.service_is_ready, 10.0)
        fut = cli.call_async(Trigger.Request())
        assert spin_until(ex, fut.done, 10.0)
        assert fut.result().success and '0.002' in fut.result().message
        np.testing.assert_array_equal(node._state.beta_hat, [0.002])
    finally:
        ex.shutdown()
        client_node.destroy_node()
        node.destroy_node()


def _set_through_service(ex, client, spin_until, name, value):
    """One write through the node's ~/set_parameters service (what `ros2 param set` calls)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    fut = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    assert spin_until(ex, fut.done, 10.0)
    return fut.result().results[0]


@pytest.mark.ros
@pytest.mark.parametrize('name', ['beta_min', 'beta_max', 'beta_hat_0'])
def test_a_negative_compliance_bound_or_estimate_is_refused_at_start(ros_context, name):
    from rclpy.parameter import Parameter

    from vsa_controller.node import VSAControllerNode
    with pytest.raises(ValueError, match=f'^{name}: .*> 0'):
        VSAControllerNode(context=ros_context, parameter_overrides=[Parameter(name, value=[-1.0])])


@pytest.mark.ros
def test_live_compliance_and_inactive_law_gains_are_validated_through_the_parameter_service(ros_context,
                                                                                            spin_until):
    """Through ~/set_parameters: a negative compliance bound or estimate is refused and the
    old value stays (parameter and gains); an accepted box moves beta_hat into it at once;
    the own gains of a law that is not the active one are validated by that law's table."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor

    from vsa_controller.controller import ControllerState
    from vsa_controller.node import VSAControllerNode
    node = VSAControllerNode(context=ros_context)
    client_node = rclpy.create_node('param_client', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(client_node)
    try:
        client = client_node.create_client(SetParameters, '/vsa_controller/set_parameters')
        assert spin_until(ex, client.service_is_ready, 10.0)
        assert node.law_name == 'vsa'
        for name in ('beta_min', 'beta_max', 'beta_hat_0'):
            before = list(node.get_parameter(name).value)
            res = _set_through_service(ex, client, spin_until, name, [-1.0])
            assert not res.successful and res.reason.startswith(f'{name}:') and '> 0' in res.reason, res.reason
            assert list(node.get_parameter(name).value) == before
            np.testing.assert_array_equal(getattr(node._gains, name), before)
        # an accepted box below the estimate: beta_hat is projected when the write is applied
        node._state = ControllerState(beta_hat=np.array([0.009]))
        assert _set_through_service(ex, client, spin_until, 'beta_max', [0.005]).successful
        np.testing.assert_array_equal(node._state.beta_hat, [0.005])
        assert _set_through_service(ex, client, spin_until, 'beta_hat_0', [0.003]).successful
        assert _set_through_service(ex, client, spin_until, 'adaptation', 'fixed').successful
        np.testing.assert_array_equal(node._state.beta_hat, [0.003])
        # laws that are not the active one (vsa): their own tables at write time
        for name, bad, good in (('hybrid_pi.K_P_f', [-1.0], [3.0]), ('impedance.M_a', [0.0], [2.0]),
                                ('robust.k_e_min', 1.0e6, 200.0), ('robust.k_e_rel_error', 1.0, 0.2)):
            before = node.get_parameter(name).value
            res = _set_through_service(ex, client, spin_until, name, bad)
            assert not res.successful and res.reason.startswith(name), (name, res.reason)
            assert node.get_parameter(name).value == before
            assert _set_through_service(ex, client, spin_until, name, good).successful, name
    finally:
        ex.shutdown()
        client_node.destroy_node()
        node.destroy_node()


def test_a_params_file_is_read_again_once_it_changed_and_each_caller_gets_its_own_copy(tmp_path):
    from vsa_tools.params_file import CONTROLLER, PLANT, load_params
    path = tmp_path / 'p.yaml'
    path.write_text('vsa_controller:\n  ros__parameters:\n    Delta: [0.01, 0.015]\n    surface: {k_e: 5.0}\n')
    first = load_params(path)
    assert first[CONTROLLER] == {'Delta': [0.01, 0.015], 'surface.k_e': 5.0} and first[PLANT] == {}
    first[CONTROLLER]['Delta'].append(9.0)                     # a caller's change stays its own
    assert load_params(str(path))[CONTROLLER]['Delta'] == [0.01, 0.015]
    path.write_text('vsa_controller:\n  ros__parameters:\n    Delta: [0.02, 0.015]\n    surface: {k_e: 5.0}\n')
    assert load_params(path)[CONTROLLER]['Delta'] == [0.02, 0.015]          # same size, new contents
    path.write_text('vsa_plant_sim: 3\n')
    with pytest.raises(ValueError, match='vsa_plant_sim'):
        load_params(path)
