"""
Offline closed loop: plant + baseline + MRAC-OBA augmenter at the controller rate.

Per sample k (t_k = k / rate_hz): measure x_k, the baseline computes u_b[k],
the augmenter computes u_a[k] from (x_k, u_b[k]), and the plant integrates
with u_b[k] + u_a[k] held until t_{k+1} (RK4 with substeps).  The ROS nodes
call exactly these core objects, one per node, in the same order.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .augmenter import DEFAULT_GAMMA, MracObaAugmenter
from .baseline import BaselineController
from .design import Design, ideal_weights, make_design, regressor
from .frames import altitude_to_ned_z, force_up_to_ned
from .plant import SensorNoise, VerticalPlant
from .scenario import Scenario


@dataclass
class SimulationResult:
    """Per-sample arrays of one run, NED and SI (converted to ENU outside the core)."""

    t: np.ndarray
    x: np.ndarray
    """Plant state [z, w] (N x 2)."""
    x_ref: np.ndarray
    """Observer / reference-model state (N x 2)."""
    thrust_baseline: np.ndarray
    thrust_adaptive: np.ndarray
    thrust_applied: np.ndarray
    mass: np.ndarray
    disturbance: np.ndarray
    """True external force (N, NED)."""
    setpoint_z: np.ndarray
    weights: np.ndarray
    """What per sample (N x 5)."""
    matched_uncertainty: np.ndarray
    """Estimated What^T f (N, NED)."""
    true_matched_uncertainty: np.ndarray
    """Ideal W^T f for the true mass and disturbance (N, NED)."""
    adaptation_enabled: np.ndarray


def simulate(scenario: Scenario, design: Optional[Design] = None,
             adaptation: Optional[bool] = None, gamma: Optional[Sequence[float]] = None,
             on_disable: str = 'freeze', substeps: int = 4,
             initial_altitude: float = 0.0,
             thrust_min_up: float = 0.0, thrust_max_up: float = float('inf'),
             adaptation_schedule: Optional[Sequence[tuple]] = None,
             noise: Optional[SensorNoise] = None,
             augmenter: Optional[MracObaAugmenter] = None) -> SimulationResult:
    """
    Run a scenario in closed loop and return per-sample arrays (NED).

    ``adaptation`` and ``gamma`` override the scenario's; ``adaptation_schedule``
    is an optional list of (t, enabled) switches applied at the first sample at
    or after t, as a live parameter change would.  ``noise`` corrupts the
    measurement the controllers see (the recorded x is the true state).  A
    ready-made ``augmenter`` replaces the default one (for comparisons).
    """
    design = design or make_design()
    enabled = scenario.adaptation if adaptation is None else bool(adaptation)
    gains = gamma if gamma is not None else (scenario.gamma or DEFAULT_GAMMA)
    dt = scenario.sample_time
    n = scenario.num_samples
    baseline = BaselineController(
        design, thrust_min_up=None if thrust_min_up <= 0.0 else thrust_min_up,
        thrust_max_up=None if not np.isfinite(thrust_max_up) else thrust_max_up)
    if augmenter is None:
        augmenter = MracObaAugmenter(design, gamma=gains, on_disable=on_disable,
                                     enabled=enabled)
    plant = VerticalPlant(scenario.mass, lambda t: force_up_to_ned(scenario.disturbance(t)),
                          x0_ned=(altitude_to_ned_z(initial_altitude), 0.0),
                          substeps=substeps, thrust_min_up=thrust_min_up,
                          thrust_max_up=thrust_max_up)
    switches = sorted(adaptation_schedule or [])
    noise = noise or SensorNoise()

    rec = {name: np.zeros(n) for name in (
        't', 'thrust_baseline', 'thrust_adaptive', 'thrust_applied', 'mass', 'disturbance',
        'setpoint_z', 'matched_uncertainty', 'true_matched_uncertainty')}
    rec_x = np.zeros((n, 2))
    rec_ref = np.zeros((n, 2))
    rec_w = np.zeros((n, 5))
    rec_en = np.zeros(n, dtype=bool)
    applied = None          # total thrust over the interval that ended at sample k
    for k in range(n):
        t = k * dt
        while switches and switches[0][0] <= t + 1e-12:
            augmenter.set_enabled(switches.pop(0)[1])
        x = plant.x.copy()
        y = noise.measure(x)
        z_ref = altitude_to_ned_z(scenario.setpoint(t))
        u_b = baseline.step(y, z_ref, dt)
        out = augmenter.step(y, u_b, dt, thrust_applied_ned=applied)
        u = plant.applied_thrust(u_b, out.thrust_adaptive)
        applied = u
        m = scenario.mass(t)
        d_ned = force_up_to_ned(scenario.disturbance(t))
        rec['t'][k] = t
        rec_x[k] = x
        rec_ref[k] = out.x_ref
        rec_w[k] = out.weights
        rec_en[k] = out.enabled
        rec['thrust_baseline'][k] = u_b
        rec['thrust_adaptive'][k] = out.thrust_adaptive
        rec['thrust_applied'][k] = u
        rec['mass'][k] = m
        rec['disturbance'][k] = d_ned
        rec['setpoint_z'][k] = z_ref
        rec['matched_uncertainty'][k] = out.matched_uncertainty
        rec['true_matched_uncertainty'][k] = ideal_weights(design, m, d_ned) @ regressor(x, u_b)
        if k + 1 < n:
            plant.step(u, dt)
    return SimulationResult(x=rec_x, x_ref=rec_ref, weights=rec_w, adaptation_enabled=rec_en,
                            **rec)
