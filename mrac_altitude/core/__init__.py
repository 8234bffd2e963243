"""
ROS-free core of mrac_altitude: design, plant, controllers, scenarios, metrics (NED).

The public API is ``__all__``: ``from mrac_altitude.core import make_design,
simulate`` works.  Names are imported from their module on first use (PEP 562),
so ``import mrac_altitude.core.units`` does not pay for scipy.
"""

from importlib import import_module

_EXPORTS = {
    'design': ('Design', 'DesignError', 'GRAVITY', 'REGRESSOR_LABELS', 'WEIGHT_COLUMNS',
               'check_baseline', 'check_rate', 'ideal_weights', 'make_design', 'regressor',
               'true_matched_uncertainty'),
    'checks': ('check_loop', 'check_reference_thrust', 'check_robust_bounds',
               'reference_equilibrium_thrust', 'usable_setpoints'),
    'stack': ('ControllerStack', 'StackOutput'),
    'thrust_curve': ('ThrustCurve',),
    'plant': ('DEFAULT_THRUST_LIMITS', 'SensorNoise', 'VerticalPlant', 'clip_thrust_ned',
              'step_plant'),
    'baseline': ('BaselineController',),
    'observer': ('ReferenceObserver', 'discretise_observer'),
    'adaptive_law': ('NormalisedGradientLaw', 'RobustConfig'),
    'augmenter': ('AugmenterOutput', 'DEFAULT_GAMMA', 'DEFAULT_TRANSITION_TIME',
                  'MracObaAugmenter', 'ON_DISABLE_MODES', 'check_gamma'),
    'margins': ('DelayMargin', 'delay_margin', 'robust_report'),
    'answers': ('AnswerRule', 'AppliedAnswer', 'Verdict'),
    'scenario': ('Faults', 'Noise', 'Profile', 'Scenario', 'ScenarioError', 'load_scenario',
                 'parse_scenario'),
    'simulation': ('LoopConfig', 'SimulationResult', 'simulate'),
    'analysis': ('analyse_flight',),
    'metrics': ('DisturbanceMetrics', 'StepMetrics', 'disturbance_metrics', 'peak_abs', 'rms',
                'step_metrics'),
    'frames': ('altitude_to_ned_z', 'force_up_to_ned', 'ned_to_force_up', 'ned_z_to_altitude',
               'state_enu_to_ned', 'state_ned_to_enu'),
    'units': ('NS_PER_S', 'ns_to_seconds', 'seconds_to_ns'),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    """Import an exported name from its module on first access."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value


def __dir__():
    """List the exported names beside the module's own."""
    return sorted(set(globals()) | set(__all__))
