"""
A small closed loop with answers applied late, for the delay tests and bench.

The plant applies u_b + u_a computed ``delay`` samples earlier (both answers
late, as a loaded machine delays them); the augmenter is told the thrust the
plant really applied over each interval.  Until the real simulator takes a
fault model, this is the tests' own harness (plant.step with a deque).
"""

from collections import deque
from typing import Optional

from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.baseline import BaselineController
from mrac_altitude.core.design import make_design
from mrac_altitude.core.frames import altitude_to_ned_z, force_up_to_ned
from mrac_altitude.core.plant import SensorNoise, VerticalPlant
import numpy as np


def run_delayed(scenario, delay: int, augmenter: Optional[MracObaAugmenter] = None,
                adaptation: bool = True, noise: Optional[SensorNoise] = None,
                tell_applied: bool = True, thrust_limits=(0.0, float('inf')),
                stop_beyond: float = 50.0) -> dict:
    """Fly ``scenario`` with answers ``delay`` samples late; per-sample arrays (NED)."""
    design = make_design()
    dt = scenario.sample_time
    n = scenario.num_samples
    if augmenter is None:
        augmenter = MracObaAugmenter(design, enabled=adaptation)
    lo, hi = thrust_limits
    baseline = BaselineController(design, thrust_min_up=lo if lo > 0.0 else None,
                                  thrust_max_up=hi if np.isfinite(hi) else None)
    plant = VerticalPlant(scenario.mass, lambda t: force_up_to_ned(scenario.disturbance(t)),
                          substeps=4, thrust_min_up=lo, thrust_max_up=hi)
    noise = noise or SensorNoise()
    line = deque()
    rec = {k: np.full(n, np.nan) for k in ('t', 'z', 'z_ref', 'u_b', 'u_a', 'applied')}
    rec['weights'] = np.full((n, 5), np.nan)
    applied = None
    for k in range(n):
        t = k * dt
        x = plant.x.copy()
        y = noise.measure(x)
        z_ref = altitude_to_ned_z(scenario.setpoint(t))
        u_b = baseline.step(y, z_ref, dt)
        out = augmenter.step(y, u_b, dt, thrust_applied_ned=applied if tell_applied else None)
        command = u_b + out.thrust_adaptive
        if not line:
            line.extend([command] * delay)
        line.append(command)
        u = plant.applied_thrust(line.popleft(), 0.0)
        applied = u
        rec['t'][k], rec['z'][k], rec['z_ref'][k] = t, x[0], z_ref
        rec['u_b'][k], rec['u_a'][k], rec['applied'][k] = u_b, out.thrust_adaptive, u
        rec['weights'][k] = out.weights
        if not abs(x[0] - z_ref) < stop_beyond:
            break
        if k + 1 < n:
            plant.step(u, dt)
    return rec


def peak_after(rec: dict, t0: float) -> float:
    """Largest |z - z_ref| (m) from t0 on; inf if the run diverged or stopped early."""
    if np.any(np.isnan(rec['z'])):
        return float('inf')
    sel = rec['t'] >= t0
    return float(np.max(np.abs(rec['z'][sel] - rec['z_ref'][sel])))


def settled(rec: dict, tail: float = 2.0, tol: float = 0.01) -> bool:
    """Return True if the run finished and the last ``tail`` seconds stay within ``tol`` m."""
    if np.any(np.isnan(rec['z'])):
        return False
    sel = rec['t'] >= rec['t'][-1] - tail
    return bool(np.max(np.abs(rec['z'][sel] - rec['z_ref'][sel])) < tol)
