"""
A lean noisy-hover loop for the 10-minute drift test and bench.

core.simulation.simulate records every sample through the answer rule and the
scenario's profiles, about 1 ms a sample here; a 10-minute run at 250 Hz is
150 000 samples.  With constant mass and no disturbance the plant's step has
a closed form, so this loop runs the same baseline and augmenter objects in a
tenth of the time.
"""

from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.baseline import BaselineController
from mrac_altitude.core.design import GRAVITY
import numpy as np


def noisy_hover(augmenter: MracObaAugmenter, duration: float, mass: float = 1.6,
                rate_hz: float = 250.0, altitude_std: float = 0.005,
                speed_std: float = 0.02, seed: int = 1,
                checkpoints=(10.0, 60.0, 300.0, 600.0)) -> dict:
    """
    Hover at 1 m with constant mass and sensor noise; |What| at checkpoints, maxima.

    The plant step is the exact solution for held thrust and constant mass (what RK4
    also gives here), written inline so a 10-minute run at 250 Hz stays quick.
    """
    design = augmenter.design
    dt = 1.0 / rate_hz
    baseline = BaselineController(design)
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
