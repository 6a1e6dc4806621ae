"""The controller node's own parameters (besides the gains and the structural keys), validated.

One table of :class:`~vsa_shared.param_check.ParamSpec` rows drives the declarations and the
validation of every live write, so no accepted value can crash the node later: times that
become timer periods are bounded by TIMER_MAX_S (a ``wrench_wait`` of 9.2e9 s overflowed
the int64 nanoseconds of the timer), an int is accepted for a double, ``''`` and other
non-names are refused. The gate.* rows are :data:`~vsa_controller.plausibility.GATE_TABLE`.
No rclpy.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vsa_shared.param_check import TIMER_MAX_S, ParamSpec, check_parameter_name, validate_parameters

from .plausibility import GATE_TABLE

NODE_TABLE: tuple[ParamSpec, ...] = (
    ParamSpec('wrench_timeout', 'double', 0.05, 'oldest wrench used (adaptation frozen) when the matching one '
              'is missing; older: hold_torque', 'sim s', low=0.0, timer=True),
    ParamSpec('wrench_wait', 'double', 0.05, 'how long a joint state waits for its wrench before the stale '
              'policy applies', 'wall s', low=0.0, timer=True),
    ParamSpec('hold_damping', 'double', 2.0, 'joint damping of hold_torque', 'N m s/rad', low=0.0, high=1.0e6),
    ParamSpec('log_throttle', 'double', 1.0, 'shortest interval between repeats of one warning', 's',
              low=0.0, timer=True),
    ParamSpec('wait_for_state_subscribers', 'double', 0.0, 'listen and command only once ~/state has this many '
              'subscribers', '-', low=0.0, high=1000.0),
    ParamSpec('stamp_tolerance', 'double', 0.0, 'a wrench pairs with the joint state of the nearest stamp at '
              'most this far from it (0: the same stamp only; two separate drivers: e.g. half a period)', 's',
              low=0.0, high=1.0),
    ParamSpec('state_decimation', 'int', 1, 'publish ~/state every this many steps (~/errors and the commands go '
              'out every step)', '-', low=1, high=1_000_000),
    ParamSpec('silent_plant_timeout', 'double', 0.5, 'no joint state for this long: the plant counts as silent '
              '(reported once)', 'wall s', low=0.0, low_open=True, timer=True),
    ParamSpec('delay_measured', 'bool', True, 'realtime, with loop_delay > 0: each step predicts over the delay its '
              'command will really have (measured from the state\'s publication), not the fixed loop_delay'),
    ParamSpec('delay_margin', 'double', 0.001, "with delay_measured: the time from the command's publication to "
              "its arrival at the plant, plus the plant's lag from its tick to the state's publication (the "
              "step's own time is measured)", 'wall s', low=0.0, high=0.1),
)
"""Rows a robotics user sets on the node itself; ``silent_plant_timeout`` is for the watchdog
of issue 11 (the lead's node decides whether to declare it)."""

CONTROLLER_SPECS: dict[str, ParamSpec] = {s.name: s for s in NODE_TABLE + GATE_TABLE}


def validate_controller_parameters(updates: Mapping[str, Any], others: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Check a batch of parameter writes to the controller node.

    ``updates``: name -> value as rclpy hands them over (an int for a double is fine).
    Names in CONTROLLER_SPECS are converted and range-checked; names in ``others`` (the gains,
    validated by make_gains; the structural and rclpy's own parameters) are only checked to
    be valid ROS names; anything else is refused. Returns the converted values of
    CONTROLLER_SPECS names; ValueError naming the first bad field and value.
    """
    for name in updates:
        check_parameter_name(name)
        if name not in CONTROLLER_SPECS and name not in others:
            raise ValueError(f'{name}: not a parameter of vsa_controller')
    return validate_parameters(CONTROLLER_SPECS, updates, others_ok=True)


__all__ = ['CONTROLLER_SPECS', 'NODE_TABLE', 'TIMER_MAX_S', 'validate_controller_parameters']
