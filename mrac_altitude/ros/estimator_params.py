"""The estimator node's parameters, declared with their descriptors."""

import dataclasses

from .params import declare
from .topics import WORLD_FRAME
from ..core.runtime.estimator import EstimatorConfig
from ..core.state_filter import StateFilterParams

ESTIMATOR_DEFAULTS = EstimatorConfig(StateFilterParams.altitude_std,
                                     StateFilterParams.acceleration_std, 250.0)
"""The estimator's defaults: the scenario key ``state_filter``'s, at 250 Hz."""
LIVE = ('altitude_std', 'acceleration_std', 'imu_max_age', 'max_gap')
"""Parameters a live change applies to (the gain is redesigned, the estimate kept)."""


def _range(name: str) -> tuple:
    """Return the (min, max) of a StateFilterParams field, as the scenario checks it."""
    meta = {f.name: f.metadata for f in dataclasses.fields(StateFilterParams)}[name]
    return meta['minimum'], meta['maximum']


def declare_estimator(node) -> None:
    """Declare every parameter of the estimator node (descriptions, ranges, read-only)."""
    d = ESTIMATOR_DEFAULTS
    declare(node, 'scenario', '', "Scenario YAML (the plant's) whose rate_hz and "
            'state_filter (altitude_std, acceleration_std) take precedence (and are shown '
            "here); '': rate_hz, altitude_std and acceleration_std as set", read_only=True)
    declare(node, 'rate_hz', d.rate_hz, 'Sample rate (Hz) the gain is designed for (the '
            "plant's; a scenario's rate_hz takes precedence)", read_only=True,
            float_range=(1.0, 5000.0))
    declare(node, 'altitude_std', d.altitude_std, 'Altitude noise (m) the filter assumes (R)',
            float_range=_range('altitude_std'))
    declare(node, 'acceleration_std', d.acceleration_std, 'Accelerometer noise (m/s^2) the '
            'filter assumes (Q)', float_range=_range('acceleration_std'))
    declare(node, 'imu_max_age', d.imu_max_age, 'An altitude sample is filtered with the '
            'newest IMU sample at most this much older (s); else rejected',
            float_range=(0.0, 1.0))
    declare(node, 'max_gap', d.max_gap, 'A longer gap (s) between altitude samples restarts '
            'the filter at the next measurement', float_range=(0.0, 10.0))
    declare(node, 'state_frame', WORLD_FRAME, 'frame_id of sensors/altitude_pose (others are '
            'rejected) and of state', read_only=True)
    declare(node, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
            read_only=True, float_range=(0.05, 60.0))
