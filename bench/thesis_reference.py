"""
Continuous-time reference of the thesis experiment: the numbers docs/THESIS.md quotes.

    python bench/thesis_reference.py [--gammas 1e3 1e4] [--scenario FILE]

Integrates the thesis's closed loop as ODEs, with no sampling at all: plant
(3.1-3.2), observer (3.18), update law (3.28), u_a (3.17) and the baseline
(4.2-4.8) with its integrator started at the nominal hover trim, as the core
does.  scipy's Radau (the loop is stiff: observer poles near -144 1/s and a fast
adaptive loop) is restarted at every breakpoint of the mass and disturbance
profiles.  Prints the peak altitude deviation after the disturbance step for
the baseline alone and for each Gamma = gamma I.  Offline, deterministic.
"""

import argparse
from pathlib import Path

from mrac_altitude.core.design import GRAVITY, make_design, regressor
from mrac_altitude.core.frames import altitude_to_ned_z, force_up_to_ned
from mrac_altitude.core.scenario import load_scenario
import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / 'config' / 'scenarios' / 'thesis.yaml'
STEP_TIME = 10.0
"""Time (s) of the thesis's 50 N disturbance step."""


def closed_loop(design, scenario, gamma: float, adaptation: bool):
    """Return the right-hand side of the continuous closed loop and its initial state."""
    kt = design.Kt
    pbo = (design.P @ design.Bo).ravel()
    gain = np.full(5, gamma)
    z_ref = altitude_to_ned_z(scenario.setpoint(0.0))

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        x, xhat, weights, r = s[0:2], s[2:4], s[4:9], s[9]
        u_b = -float(kt @ [x[0], x[1], r])
        f = regressor(x, u_b)
        u_a = -float(weights @ f) if adaptation else 0.0
        e = x - xhat
        force = u_b + u_a + force_up_to_ned(scenario.disturbance(t))
        dx = [x[1], GRAVITY + force / scenario.mass(t)]
        dxhat = design.Ar @ xhat + design.Br.ravel() * u_b + design.L @ (x - design.C @ xhat)
        dweights = gain * f * float(e @ pbo) if adaptation else np.zeros(5)
        return np.concatenate([dx, dxhat, dweights, [x[0] - z_ref]])

    x0 = np.array([altitude_to_ned_z(0.0), 0.0])
    r0 = (design.nominal_mass * GRAVITY - kt[0] * x0[0] - kt[1] * x0[1]) / kt[2]
    return rhs, np.concatenate([x0, x0, np.zeros(5), [r0]])


def peak_after_step(design, scenario, gamma: float, adaptation: bool) -> float:
    """Peak |altitude - setpoint| (m) from the disturbance step to the end."""
    rhs, state = closed_loop(design, scenario, gamma, adaptation)
    breaks = sorted({0.0, scenario.duration, STEP_TIME,
                     *[t for t in scenario.mass.times if 0.0 < t < scenario.duration],
                     *[t for t in scenario.disturbance.times if 0.0 < t < scenario.duration]})
    peak = 0.0
    z_ref = altitude_to_ned_z(scenario.setpoint(0.0))
    for t0, t1 in zip(breaks[:-1], breaks[1:]):
        # Evaluate the profiles just inside the interval, so a step at t0 applies.
        sol = solve_ivp(lambda t, s: rhs(min(max(t, t0 + 1e-12), t1 - 1e-12), s), (t0, t1),
                        state, method='Radau', rtol=1e-9, atol=1e-12, dense_output=True)
        if not sol.success:
            raise RuntimeError(f'integration failed on [{t0}, {t1}]: {sol.message}')
        if t0 >= STEP_TIME:
            grid = np.linspace(t0, t1, int((t1 - t0) * 1e4) + 1)
            peak = max(peak, float(np.max(np.abs(sol.sol(grid)[0] - z_ref))))
        state = sol.y[:, -1]
    return peak


def main() -> None:
    """Print the peak deviations of the continuous-time reference."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--gammas', type=float, nargs='+', default=[1e3, 1e4])
    p.add_argument('--scenario', type=Path, default=THESIS)
    ns = p.parse_args()
    design = make_design()
    scenario = load_scenario(ns.scenario)
    print('| case | peak altitude deviation after the step |')
    print('|---|---:|')
    base = peak_after_step(design, scenario, 0.0, adaptation=False)
    print(f'| baseline only (u_a = 0) | {1000 * base:.2f} mm |')
    for g in ns.gammas:
        peak = peak_after_step(design, scenario, g, adaptation=True)
        print(f'| MRAC, Gamma = {g:.0e} I | {1000 * peak:.2f} mm |')


if __name__ == '__main__':
    main()
