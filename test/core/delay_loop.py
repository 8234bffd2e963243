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
                stop_beyond: float = 50.0, baseline_limits: bool = False) -> dict:
    """
    Fly ``scenario`` with answers ``delay`` samples late; per-sample arrays (NED).

    ``thrust_limits`` (N, up) clip the plant's thrust; the baseline gets them (and its
    clamping anti-windup) only with ``baseline_limits``, or, as core.simulation does,
    when the lower limit is above 0.
    """
    design = make_design()
    dt = scenario.sample_time
    n = scenario.num_samples
    if augmenter is None:
        augmenter = MracObaAugmenter(design, enabled=adaptation)
    lo, hi = thrust_limits
    limited = baseline_limits or lo > 0.0
    baseline = BaselineController(design, thrust_min_up=lo if limited else None,
                                  thrust_max_up=hi if limited and np.isfinite(hi) else None)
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


def noisy_hover(augmenter: MracObaAugmenter, duration: float, mass: float = 1.6,
                rate_hz: float = 250.0, altitude_std: float = 0.005,
                speed_std: float = 0.02, seed: int = 1,
                checkpoints=(10.0, 60.0, 300.0, 600.0)) -> dict:
    """
    Hover at 1 m with constant mass and sensor noise; |What| at checkpoints, maxima.

    The plant step is the exact solution for held thrust and constant mass (what RK4
    also gives here), written inline so a 10-minute run at 250 Hz stays quick.
    """
    from mrac_altitude.core.design import GRAVITY
    design = augmenter.design
    dt = 1.0 / rate_hz
    baseline = BaselineController(design, thrust_min_up=0.0)
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((int(round(duration * rate_hz)), 2)) * [altitude_std, speed_std]
    z, w = -1.0, 0.0
    applied = None
    marks = {int(round(t * rate_hz)): t for t in checkpoints}
    out = {'norm': {}, 'max_norm': 0.0, 'max_u_a': 0.0, 'max_dev': 0.0}
    for k in range(noise.shape[0]):
        y = np.array([z + noise[k, 0], w + noise[k, 1]])
        u_b = baseline.step(y, -1.0, dt)
        res = augmenter.step(y, u_b, dt, thrust_applied_ned=applied)
        u = min(u_b + res.thrust_adaptive, 0.0)         # thrust >= 0 N up
        applied = u
        norm = float(np.sqrt(res.weights @ res.weights))
        out['max_norm'] = max(out['max_norm'], norm)
        out['max_u_a'] = max(out['max_u_a'], abs(res.thrust_adaptive))
        out['max_dev'] = max(out['max_dev'], abs(z + 1.0))
        if k + 1 in marks:
            out['norm'][marks[k + 1]] = norm
        a = GRAVITY + u / mass
        z += w * dt + 0.5 * a * dt * dt
        w += a * dt
        if not abs(z) < 1e6:
            out['max_dev'] = float('inf')
            break
    return out
