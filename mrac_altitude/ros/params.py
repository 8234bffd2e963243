"""
Parameter declaration helpers shared by the nodes.

Every parameter is declared with a ParameterDescriptor (description, range,
read_only) and a typed default, so rclpy checks types and ranges itself; the
nodes validate cross-parameter rules in their on-set callbacks.
"""

from typing import Optional, Sequence

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from .paths import share_file
from ..core.design import (Design, DesignError, make_design, THESIS_BASELINE_GAINS,
                           THESIS_BASELINE_POLES, THESIS_K1, THESIS_LYAPUNOV_Q,
                           THESIS_NOMINAL_MASS, THESIS_OBSERVER_GAIN, THESIS_OBSERVER_POLES)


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
    return node.declare_parameter(name, default, desc).value


def _flat(values) -> list:
    """Return a thesis constant (vector or row-major matrix) as a parameter's flat floats."""
    return [float(v) for v in np.ravel(values)]


DESIGN_PARAMETERS = ('nominal_mass', 'k1', 'observer_design', 'observer_gain',
                     'observer_poles', 'lyapunov_q', 'baseline_design', 'poles', 'gains')


def declare_design(node: Node, with_observer: bool, with_baseline: bool) -> None:
    """Declare the design parameters a node needs (defaults: the thesis's design)."""
    declare(node, 'nominal_mass', THESIS_NOMINAL_MASS,
            'Nominal vehicle mass m_nom (kg) of the design', float_range=(0.01, 1000.0))
    declare(node, 'k1', [float(v) for v in THESIS_K1],
            'K1 = [k_z, k_w] shaping the reference model Ar = A - Bo K1 (N/m, N s/m)',
            constraints='2 values')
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


def design_from(values: dict) -> Design:
    """
    Build (and so validate) a design from parameter values.

    Raises DesignError (a ValueError) naming the parameter or the failed design
    check: an unknown observer_design or baseline_design, a matrix without 4
    values, or any refusal of ``core.design.make_design``.
    """
    observer = values.get('observer_design', 'gain')
    baseline = values.get('baseline_design', 'poles')
    if observer not in ('gain', 'poles'):
        raise DesignError(f"observer_design must be 'gain' or 'poles', got {observer!r}")
    if baseline not in ('poles', 'gains'):
        raise DesignError(f"baseline_design must be 'poles' or 'gains', got {baseline!r}")

    def matrix(name: str, default) -> Optional[list]:
        flat = list(values.get(name, default))
        if len(flat) != 4:
            raise DesignError(f'{name} must have 4 values (row-major 2x2), got {len(flat)}')
        return [flat[0:2], flat[2:4]]

    return make_design(
        nominal_mass=values['nominal_mass'], k1=list(values['k1']),
        observer_gain=(matrix('observer_gain', _flat(THESIS_OBSERVER_GAIN))
                       if observer == 'gain' else None),
        observer_poles=list(values['observer_poles']) if observer == 'poles' else None,
        lyapunov_q=matrix('lyapunov_q', _flat(THESIS_LYAPUNOV_Q)),
        baseline_poles=list(values.get('poles', THESIS_BASELINE_POLES)),
        baseline_gains=list(values['gains']) if baseline == 'gains' else None)


def current_values(node: Node, names: Sequence[str]) -> dict:
    """Return the node's current values of the named (declared) parameters."""
    return {n: node.get_parameter(n).value for n in names if node.has_parameter(n)}


def default_scenario_path() -> str:
    """Return the shipped thesis scenario."""
    return share_file('config', 'scenarios', 'thesis.yaml')
