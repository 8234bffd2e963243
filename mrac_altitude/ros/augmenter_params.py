"""The augmenter node's parameters (declared with their descriptors) and its runtime config."""

from typing import Optional

from . import topics
from .params import (current_values, declare, declare_design, declare_intake, declare_options,
                     design_from, DESIGN_PARAMETERS, intake_limits, INTAKE_PARAMETERS,
                     option_names, options_from)
from ..core.adaptive_law import RobustConfig
from ..core.augmenter import DEFAULT_GAMMA
from ..core.checks import check_loop
from ..core.intake import THRUST_LIMIT
from ..core.land_detector import LandDetectorParams
from ..core.models import augmenter_robust, reference_input_offset
from ..core.plant import DEFAULT_THRUST_LIMITS
from ..core.runtime.augmenter import AugmenterConfig
from ..core.thrust_curve import ThrustCurve

LAND_PARAMETERS = tuple(option_names('land_detector', LandDetectorParams))


def declare_augmenter(node) -> None:
    """Declare every parameter of the augmenter node (descriptions, ranges, read-only)."""
    declare(node, 'adaptation_enabled', True,
            'Adaptive term on/off; false zeroes u_a from the next sample, true '
            're-engages from the current (frozen or reset) weights')
    declare(node, 'on_disable', 'freeze',
            "What the weights do while disabled: 'freeze' keeps them, 'reset' returns "
            'them to initial_weights', constraints="'freeze' or 'reset'")
    declare(node, 'gamma', [float(g) for g in DEFAULT_GAMMA],
            'Diagonal of the adaptation gain Gamma, order g, z, w, u_b, 1',
            constraints='5 values >= 0')
    declare(node, 'initial_weights', [0.0] * 5,
            'Initial weights What(0), order g, z, w, u_b, 1', read_only=True,
            constraints='5 values')
    declare_design(node, with_observer=True, with_baseline=False)
    declare(node, 'reference_model', 'nominal',
            "Reference model: 'nominal' (the nominal vehicle, k1 must be [0.0, 0.0]; the "
            'augmenter is fed u_b + m_nom g; any setpoint the thrust range allows) or '
            "'thesis' (Ar = A - Bo K1, a spring towards z = 0: the equilibrium u_b grows "
            'with the setpoint)',
            read_only=True, constraints="'thesis' or 'nominal'")
    declare(node, 'land_detector.enabled', False,
            'Freeze the weights while the land detector says landed (thrust below '
            'land_thrust_share of hover, no vertical motion); starts landed. Off as '
            "the simulator's default for the linear model (on for model: nonlinear)",
            read_only=True)
    declare_options(node, 'land_detector', LandDetectorParams, 'Land detector')
    declare(node, 'thrust_min', DEFAULT_THRUST_LIMITS[0],
            "Vehicle's lowest total thrust (N, up): the robust law does not adapt deeper "
            'into it and u_b + u_a stays within saturation_margin of it (model: '
            "nonlinear: the rotors' range, as the plant logs)", read_only=True,
            float_range=(0.0, THRUST_LIMIT))
    declare(node, 'thrust_max', DEFAULT_THRUST_LIMITS[1],
            "Vehicle's highest total thrust (N, up), as thrust_min; more than thrust_min",
            read_only=True, float_range=(0.0, THRUST_LIMIT))
    declare(node, 'mass_range', [0.0, 0.0],
            "Stated mass range [min, max] (kg) of the robust law's bounds ([0, 0]: 0.7 .. 2 "
            'x nominal_mass)', read_only=True, constraints='2 values, 0 < min <= max')
    declare(node, 'max_disturbance', RobustConfig.max_disturbance,
            "Largest external force |d| (N) of the robust law's bounds", read_only=True,
            float_range=(0.0, THRUST_LIMIT))
    declare(node, 'adaptive_thrust_limit', RobustConfig.adaptive_thrust_limit,
            '|u_a| <= this (N)', read_only=True, float_range=(1.0e-6, THRUST_LIMIT))
    declare(node, 'state_timeout', 0.1,
            'A gap between samples longer than this (s) restarts the observer at the '
            'measured state (weights kept) and is reported as stale; in real time so '
            'does this long (wall time) without answering a sample; after a gap u_a '
            'is held at what the plant applied until the guard re-engages it',
            float_range=(0.001, 60.0))
    declare_intake(node)
    declare(node, 'state_frame', topics.WORLD_FRAME,
            'Expected header.frame_id of state (empty: accept any)')
    declare(node, 'publish_command', False,
            'Also publish u_b + u_a on thrust/command for autopilots that take one '
            'thrust command')
    declare(node, 'thrust_curve_max', 0.0,
            'With publish_command, also publish u_b + u_a normalised (0..1) on '
            'thrust/command_normalised through T = thrust_curve_max ((1 - f) u + f u^2), '
            'f = thrust_curve_factor (N; 0: not published)', read_only=True,
            float_range=(0.0, THRUST_LIMIT))
    declare(node, 'thrust_curve_factor', 0.0,
            "The thrust curve's quadratic share f, as PX4's THR_MDL_FAC", read_only=True,
            float_range=(0.0, 1.0))
    declare(node, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
            read_only=True, float_range=(0.05, 60.0))
    declare(node, 'transition_time', 0.5,
            'Fade u_a in or out over this long (s) when adaptation is switched (the '
            'guard holds u_a instead; 0: instant switch)', read_only=True,
            float_range=(0.0, 60.0))
    declare(node, 'delay_margin', 0.0,
            'Answers applied later than this (s) hold u_a at its value and freeze '
            "adaptation (0: the design's delay margin)", float_range=(0.0, 10.0))
    declare(node, 'guard_trip_count', 3,
            'Late observations among the last guard_window that disengage u_a',
            read_only=True, int_range=(1, 1000))
    declare(node, 'guard_window', 25,
            'Recent observations (state ages and applied lags) the guard considers',
            read_only=True, int_range=(1, 1000))
    declare(node, 'guard_resume_after', 1.0,
            'Seconds (sample time) without a late observation before a held u_a goes on '
            'without a step (the weights adapt again, u_a still held, after half of it)',
            float_range=(0.0, 600.0))
    declare(node, 'weights_file', '',
            'Save What here every weights_save_period (atomic) and warm-start from it '
            "on start ('': no file)", read_only=True)
    declare(node, 'weights_overwrite', False,
            'Replace a weights_file that exists but is not a readable weights file '
            '(default: such a file is left untouched and nothing is saved)',
            read_only=True)
    declare(node, 'weights_save_period', 1.0,
            'Period (s, wall time) of saving What to weights_file', read_only=True,
            float_range=(0.05, 3600.0))
    declare(node, 'warm_start_wait', 0.0,
            'Without a usable weights_file, wait this long (s, wall time) for '
            'augmenter/weights of another publisher to warm-start from (0: cold start)',
            read_only=True, float_range=(0.0, 60.0))


def robust_bounds(node) -> RobustConfig:
    """Return the robust law's bounds from the parameters (ValueError for a bad mass_range)."""
    p = node.get_parameter
    masses = [float(v) for v in p('mass_range').value]
    if len(masses) != 2 or (masses != [0.0, 0.0] and not 0.0 < masses[0] <= masses[1]):
        raise ValueError(f'mass_range must be [min, max] with 0 < min <= max (or [0, 0]), '
                         f'got {masses}')
    return RobustConfig(mass_range=None if masses == [0.0, 0.0] else tuple(masses),
                        max_disturbance=p('max_disturbance').value,
                        adaptive_thrust_limit=p('adaptive_thrust_limit').value)


def checked_design(node, values: dict, rate_hz: float):
    """Design of parameter values, checked at the rate and with the robust law (core.checks)."""
    p = node.get_parameter
    design = design_from(values, rate_hz)
    robust = augmenter_robust(reference_input_offset(p('reference_model').value, design),
                              robust_bounds(node),
                              thrust_limits=(p('thrust_min').value, p('thrust_max').value))
    check_loop(design, reference_model=p('reference_model').value, robust=robust)
    return design


def thrust_curve(node) -> Optional[ThrustCurve]:
    """Return the thrust curve of thrust/command_normalised (None: thrust_curve_max is 0)."""
    curve_max = node.get_parameter('thrust_curve_max').value
    return (ThrustCurve(curve_max, node.get_parameter('thrust_curve_factor').value)
            if curve_max > 0.0 else None)


def augmenter_config(node) -> AugmenterConfig:
    """Return the augmenter runtime's configuration from the node's parameters."""
    p = node.get_parameter
    land = land_params(node)            # checked also while the detector is off
    return AugmenterConfig(
        design=design_from(current_values(node, DESIGN_PARAMETERS)),
        robust=robust_bounds(node),
        gamma=tuple(p('gamma').value), on_disable=p('on_disable').value,
        initial_weights=tuple(p('initial_weights').value),
        transition_time=p('transition_time').value,
        reference_model=p('reference_model').value,
        thrust_limits=(p('thrust_min').value, p('thrust_max').value),
        land_detector=land if p('land_detector.enabled').value else None,
        state_timeout=p('state_timeout').value,
        intake=intake_limits(current_values(node, INTAKE_PARAMETERS)),
        lockstep=bool(p('use_sim_time').value),
        adaptation_enabled=bool(p('adaptation_enabled').value),
        delay_margin=p('delay_margin').value, guard_trip_count=p('guard_trip_count').value,
        guard_window=p('guard_window').value,
        guard_resume_after=p('guard_resume_after').value)


def land_params(node, changes: Optional[dict] = None) -> LandDetectorParams:
    """Return the land detector's thresholds from the parameters (and pending changes)."""
    values = current_values(node, LAND_PARAMETERS)
    values.update({k: v for k, v in (changes or {}).items() if k in LAND_PARAMETERS})
    return options_from(values, 'land_detector', LandDetectorParams)
