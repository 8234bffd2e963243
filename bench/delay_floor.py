"""
The floor of the peak after the thesis's 50 N step when the answers come late.

    PYTHONPATH=. python bench/delay_floor.py [--delays 0 1 2 3]

Columns, every one a deterministic run of core.simulation.simulate of
config/scenarios/thesis.yaml at 250 Hz with both answers d samples late
(``faults: {adaptive_delay, baseline_delay}``, applied by core/answers.py):

* **baseline alone**: ``adaptation: false``;
* **new default**: MracObaAugmenter's defaults (Gamma 1e4 I), told the vehicle's
  thrust limits, as bench/robustness.py's column of that name;
* **oracle, d late** and **oracle, d + 1 late**: an "augmenter" that knows the
  true mass and disturbance and answers u_a = -W^T f exactly (the matched
  uncertainty, core.design.true_matched_uncertainty), from the same sample.
  No adaptive law can do better than the first; a law that learns the step
  from the state it has caused (e = x - xhat) sees it one sample after it
  happened, so the second is the floor for any law driven by the state error.

Prints a markdown table of peak |z - z_ref| (mm) from 10 s on.
"""

import argparse
from pathlib import Path
import sys
import types

from mrac_altitude.core.design import true_matched_uncertainty
from mrac_altitude.core.frames import force_up_to_ned
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]

THESIS = ROOT / 'config' / 'scenarios' / 'thesis.yaml'
STEP_T = 10.0
"""Time of the thesis's 50 N step (s)."""


class Oracle:
    """u_a = -W^T f with the true mass and disturbance: the best any augmenter could answer."""

    enabled = True

    def __init__(self, scenario, extra_delay: int = 0) -> None:
        """Answer from the true values ``extra_delay`` samples old (0: this sample's)."""
        self.scenario = scenario
        self.design = scenario.models.design()
        self.offset = scenario.models.augmenter_input_offset(self.design)
        self.extra_delay = extra_delay
        self.k = 0

    def set_enabled(self, enabled: bool) -> None:
        """Ignore the switch: the oracle is always on."""

    def set_frozen(self, frozen: bool) -> None:
        """Nothing to freeze."""

    def step(self, y, thrust_baseline_input, dt, thrust_applied_ned=None):
        """Answer the sample: u_a (N, NED) cancelling the true matched uncertainty."""
        t = max(self.k - self.extra_delay, 0) * dt
        self.k += 1
        mass = float(self.scenario.mass(t))
        disturbance = float(force_up_to_ned(float(self.scenario.disturbance(t))))
        w = true_matched_uncertainty(self.design, mass, disturbance, y,
                                     thrust_baseline_input) - self.offset
        return types.SimpleNamespace(thrust_adaptive=-w, x_ref=np.asarray(y), enabled=True,
                                     weights=np.zeros(5), matched_uncertainty=w)


def peak_mm(result) -> float:
    """Largest |z - z_ref| (mm) from the step on; inf if the run diverged."""
    err = result.x[result.t >= STEP_T, 0] - result.setpoint_z[result.t >= STEP_T]
    return float(np.max(np.abs(err))) * 1000.0 if np.all(np.isfinite(err)) else float('inf')


def main() -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--delays', type=int, nargs='+', default=[0, 1, 2, 3])
    a = ap.parse_args()
    base = yaml.safe_load(THESIS.read_text())
    print('| delay (samples) | baseline alone | new default | oracle, d late | '
          'oracle, d + 1 late |')
    print('|---|---|---|---|---|')
    for d in a.delays:
        faults = ({'adaptive_delay': d / 250.0, 'baseline_delay': d / 250.0} if d else None)

        def scenario(adaptation: bool):
            spec = dict(base, rate_hz=250.0, adaptation=adaptation)
            if faults:
                spec['faults'] = faults
            return parse_scenario(spec)

        with np.errstate(all='ignore'):
            cells = [peak_mm(simulate(scenario(False))), peak_mm(simulate(scenario(True)))]
            for extra in (0, 1):
                sc = scenario(True)
                cells.append(peak_mm(simulate(sc, augmenter=Oracle(sc, extra))))
        print(f'| {d} ({1000 * d / 250.0:g} ms) | ' + ' | '.join(f'{c:.1f}' for c in cells) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
