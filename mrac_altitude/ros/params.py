"""
Parameter declaration helpers shared by the nodes.

Every parameter is declared with a ParameterDescriptor (description, range,
read_only) and a typed default, so rclpy checks types and ranges itself; the
nodes validate cross-parameter rules in their on-set callbacks (validation only,
with the public checks of core.design) and apply accepted values in their
post-set callbacks.  A value refused at start-up (a ``-p`` override of the
wrong type, out of range, or failing a design check) raises ParameterError,
which the nodes turn into one line and exit code 2.
"""

import dataclasses
from typing import List, Optional, Sequence, Type, TypeVar

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from .paths import share_file
from ..core.design import (check_poles, check_rate, check_values, Design, DesignError,
                           make_design, THESIS_BASELINE_GAINS, THESIS_BASELINE_POLES,
                           THESIS_LYAPUNOV_Q, THESIS_NOMINAL_MASS, THESIS_OBSERVER_GAIN,
                           THESIS_OBSERVER_POLES)
from ..core.intake import ALTITUDE_LIMIT, IntakeLimits, VERTICAL_SPEED_LIMIT
from ..core.options import parse_options
from ..core.units import seconds_to_ns

T = TypeVar('T')
OPTION_UPPER_LIMIT = 1.0e6
"""Upper end of a parameter's range where its option field states no maximum."""


class ParameterError(ValueError):
    """A parameter value refused; the message names the parameter (one line)."""


def declare(node: Node, name: str, default, description: str, *,
            read_only: bool = False, float_range: Optional[tuple] = None,
            int_range: Optional[tuple] = None, constraints: str = ''):
    """Declare one parameter with a full descriptor; returns its current value."""
    desc = ParameterDescriptor(name=name, description=description, read_only=read_only,
                               additional_constraints=constraints)
    if float_range is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        desc.integer_range = [IntegerRange(from_value=int(int_range[0]),
                                           to_value=int(int_range[1]), step=1)]
    try:
        return node.declare_parameter(name, default, desc).value
    except ParameterException as exc:
        # rclpy's text ends in ': <name>'; one line that names the parameter instead.
        text = ' '.join(str(exc).split())
        suffix = f': {name}'
        raise ParameterError(f"parameter '{name}': "
                             f'{text[:-len(suffix)] if text.endswith(suffix) else text}'
                             ) from None


def _flat(values) -> list:
    """Return a thesis constant (vector or row-major matrix) as a parameter's flat floats."""
    return [float(v) for v in np.ravel(values)]


DESIGN_PARAMETERS = ('nominal_mass', 'k1', 'observer_design', 'observer_gain',
                     'observer_poles', 'lyapunov_q', 'baseline_design', 'poles', 'gains')


def declare_design(node: Node, with_observer: bool, with_baseline: bool) -> None:
    """
    Declare the design parameters a node needs.

    Defaults: the thesis's design with the nominal reference model (K1 = 0, the
    scenario default); the thesis's K1 is ``[60.4, 21.14]``
    (config/mrac_altitude.yaml).
    """
    declare(node, 'nominal_mass', THESIS_NOMINAL_MASS,
            'Nominal vehicle mass m_nom (kg) of the design', float_range=(0.01, 1000.0))
    declare(node, 'k1', [0.0, 0.0],
            'K1 = [k_z, k_w] shaping the reference model Ar = A - Bo K1 (N/m, N s/m); '
            "[0.0, 0.0] with reference_model 'nominal', the thesis's [60.4, 21.14] with "
            "'thesis'", constraints='2 values')
    if with_observer:
        declare(node, 'observer_design', 'gain',
                "How the observer gain is set: 'gain' uses observer_gain, 'poles' places "
                'observer_poles', constraints="'gain' or 'poles'")
        declare(node, 'observer_gain', [float(v) for row in THESIS_OBSERVER_GAIN for v in row],
                'Observer gain L, row-major [l11, l12, l21, l22] (thesis 3.23 as printed)',
                constraints='4 values')
        declare(node, 'observer_poles', _flat(THESIS_OBSERVER_POLES),
                "Observer poles (1/s) used when observer_design is 'poles'",
                constraints='2 negative values')
        declare(node, 'lyapunov_q', _flat(THESIS_LYAPUNOV_Q),
                'Lyapunov Q, row-major 2x2, symmetric positive definite',
                constraints='4 values')
    if with_baseline:
        declare(node, 'baseline_design', 'poles',
                "How the baseline gains are set: 'poles' places poles, 'gains' uses gains",
                constraints="'poles' or 'gains'")
        declare(node, 'poles', [float(p) for p in THESIS_BASELINE_POLES],
                'Closed-loop poles (1/s) of the baseline on the reference model',
                constraints='3 distinct negative values')
        declare(node, 'gains', _flat(THESIS_BASELINE_GAINS),
                "Baseline gains Kt = [k_z, k_w, k_r] used when baseline_design is 'gains'",
                constraints='3 values')


def design_from(values: dict, rate_hz: Optional[float] = None) -> Design:
    """
    Build (and so validate) a design from parameter values.

    Raises DesignError (a ValueError) naming the parameter or the failed design
    check: an unknown observer_design or baseline_design, a value of the wrong
    size or not finite, or any refusal of ``core.design.make_design``.  Every
    design value present is checked, also one the chosen mode leaves unused
    (``gains`` while poles are placed, ``observer_poles`` while L is given), so
    a later switch of mode cannot meet a broken value.  With ``rate_hz`` (the
    running sample rate) the design is also checked against it
    (core.design.check_rate).
    """
    observer = values.get('observer_design', 'gain')
    baseline = values.get('baseline_design', 'poles')
    if observer not in ('gain', 'poles'):
        raise DesignError(f"observer_design must be 'gain' or 'poles', got {observer!r}")
    if baseline not in ('poles', 'gains'):
        raise DesignError(f"baseline_design must be 'poles' or 'gains', got {baseline!r}")
    checks = {'k1': (check_values, 2), 'observer_gain': (check_values, 4),
              'observer_poles': (check_poles, 2), 'lyapunov_q': (check_values, 4),
              'poles': (check_poles, 3), 'gains': (check_values, 3)}
    checked = {name: check(name, values[name], count)
               for name, (check, count) in checks.items() if name in values}

    def matrix(name: str, default) -> list:
        flat = checked.get(name, default)
        return [list(flat[0:2]), list(flat[2:4])]

    design = make_design(
        nominal_mass=values['nominal_mass'], k1=list(checked['k1']),
        observer_gain=(matrix('observer_gain', _flat(THESIS_OBSERVER_GAIN))
                       if observer == 'gain' else None),
        observer_poles=list(checked['observer_poles']) if observer == 'poles' else None,
        lyapunov_q=matrix('lyapunov_q', _flat(THESIS_LYAPUNOV_Q)),
        baseline_poles=list(checked.get('poles', THESIS_BASELINE_POLES)),
        baseline_gains=list(checked['gains']) if baseline == 'gains' else None)
    if rate_hz is not None:
        check_rate(design, rate_hz)
    return design


INTAKE_PARAMETERS = ('max_future', 'state_timeout', 'altitude_limit', 'vertical_speed_limit',
                     'use_sim_time')
"""Parameters of a controller's StateIntake (``state_timeout`` is declared by each node;
``use_sim_time``, rclpy's own, selects strict order: a simulator waits for every answer, so
its stream never drops a sample and a jump ahead is held back as a possible outlier)."""


def declare_intake(node: Node) -> None:
    """Declare the stamp and plausibility parameters of a controller's inputs."""
    declare(node, 'max_future', 0.5,
            'Reject messages stamped more than this (s) ahead of the node clock',
            float_range=(0.0, 3600.0))
    declare(node, 'altitude_limit', ALTITUDE_LIMIT,
            'Reject state and setpoint altitudes beyond +- this (m)',
            float_range=(1.0, 1.0e6))
    declare(node, 'vertical_speed_limit', VERTICAL_SPEED_LIMIT,
            'Reject state vertical speeds beyond +- this (m/s)', float_range=(0.1, 1.0e4))


def intake_limits(values: dict) -> IntakeLimits:
    """Return the IntakeLimits of parameter values (s and m as declared)."""
    return IntakeLimits(max_future_ns=seconds_to_ns(values['max_future']),
                        gap_ns=seconds_to_ns(values['state_timeout']),
                        altitude=values['altitude_limit'],
                        vertical_speed=values['vertical_speed_limit'],
                        hold_jumps=bool(values.get('use_sim_time', False)))


def current_values(node: Node, names: Sequence[str]) -> dict:
    """Return the node's current values of the named (declared) parameters."""
    return {n: node.get_parameter(n).value for n in names if node.has_parameter(n)}


def option_names(group: str, cls: Type) -> List[str]:
    """Parameter names of an option group: ``<group>.<field>`` (the scenario's keys)."""
    return [f'{group}.{f.name}' for f in dataclasses.fields(cls)]


def declare_options(node: Node, group: str, cls: Type, title: str,
                    read_only: bool = False) -> None:
    """
    Declare every field of an option dataclass (core.options) as ``<group>.<field>``.

    Default, unit, meaning and range come from the field, so a node's
    parameters are the scenario key ``group`` with the same names and defaults.
    An exclusive minimum is checked by ``options_from`` (the descriptor's range
    is inclusive).
    """
    for f, name in zip(dataclasses.fields(cls), option_names(group, cls)):
        meta = f.metadata
        lo = -OPTION_UPPER_LIMIT if meta['minimum'] is None else meta['minimum']
        hi = OPTION_UPPER_LIMIT if meta['maximum'] is None else meta['maximum']
        unit = '' if meta['unit'] == '-' else f', {meta["unit"]}'
        above = f', > {lo:g}' if meta['exclusive_minimum'] else ''
        if meta['integer']:
            declare(node, name, int(f.default), f'{title}: {meta["doc"]}{unit}{above}',
                    read_only=read_only, int_range=(lo, hi))
        else:
            declare(node, name, float(f.default), f'{title}: {meta["doc"]}{unit}{above}',
                    read_only=read_only, float_range=(lo, hi))


def options_from(values: dict, group: str, cls: Type[T]) -> T:
    """
    Build (and so validate) an option dataclass from ``<group>.<field>`` values.

    Raises core.options.OptionError (a ValueError) naming ``group.field``, as a
    scenario's key would be named.
    """
    prefix = f'{group}.'
    return parse_options(group, {k[len(prefix):]: v for k, v in values.items()
                                 if k.startswith(prefix)}, cls)


def default_scenario_path() -> str:
    """Return the shipped thesis scenario."""
    return share_file('config', 'scenarios', 'thesis.yaml')


def check_running_rate(node: Node, design: Design, rate_hz: Optional[float],
                       checked_hz: Optional[float]) -> Optional[float]:
    """
    Check ``design`` against the node's measured sample rate once it is known or changes.

    A design unsuitable for the rate raises the node's ``design_rate`` warning
    (``node.health``) and logs why; returns the rate now checked (Hz).
    """
    if rate_hz is None or (checked_hz and abs(rate_hz / checked_hz - 1.0) < 0.01):
        return checked_hz
    try:
        check_rate(design, rate_hz)
        node.health.warn('design_rate', False)
    except DesignError as exc:
        node.health.warn('design_rate', True, str(exc))
        node.get_logger().error(f'design unsuitable for the running rate: {exc}')
    return rate_hz
