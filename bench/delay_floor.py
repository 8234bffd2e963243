"""
The floor of the peak after the thesis's 50 N step when the answers come late.

    PYTHONPATH=. python bench/delay_floor.py [--delays 0 1 2 3]

Columns, every one a deterministic run of core.simulation.simulate of
config/scenarios/thesis.yaml at 250 Hz with both answers d samples late
(``faults: {adaptive_delay, baseline_delay}``, applied by core/answers.py):

* **baseline alone**: ``adaptation: false``;
* **new default**: MracObaAugmenter's defaults, told the vehicle's thrust limits,
  as bench/robustness.py's column of that name;
* **new default, true mass ratio**: the same law told the true input effectiveness
  Lambda = m_nom / m at every sample (``KnownEffectiveness``): the observer takes
  Lambda u_a,applied instead of u_a,applied and u_a is divided by Lambda.  With the
  observer fed the applied thrust, the error then obeys e' = (Ar - L C) e +
  Bo Lambda (W - What / Lambda)^T f exactly, for any mass: what is left is the
  coupling (Lambda - 1) Bo u_a,applied of core/augmenter.py's docstring, which in
  the thesis scenario (1.9 kg at the step, Lambda = 0.79) slows the estimator
  down.  Lambda is not identifiable at a hover (g, u_b and 1 are collinear, and a
  steady push looks like mass), so this column shows what that coupling costs,
  not a law the package can run;
* **oracle, d late** and **oracle, d + 1 late**: an "augmenter" that knows the
  true mass and disturbance and answers u_a = -W^T f exactly (the matched
  uncertainty, core.design.true_matched_uncertainty), from the same sample.
  No adaptive law can do better than the first; a law that learns the step
  from the state it has caused (e = x - xhat) sees it one sample after it
  happened, so the second is the floor for any law driven by the state error.

Prints a markdown table of peak |z - z_ref| (mm) from 10 s on, with
bench/robustness.py's runs and cells (its baseline-alone and new-default
columns are these).
"""

import argparse
import dataclasses
import sys
import types

from mrac_altitude.core.adaptive_law import RobustConfig
from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.design import make_design, true_matched_uncertainty
from mrac_altitude.core.frames import force_up_to_ned
from mrac_altitude.core.plant import DEFAULT_THRUST_LIMITS
from mrac_altitude.core.scenario import Faults, load_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
from robustness import peak_after_step, run, THESIS   # bench/robustness.py: the same cells


class KnownEffectiveness(MracObaAugmenter):
    """The package's law told the true input effectiveness Lambda = m_nom / m (a bench probe)."""

    def __init__(self, scenario, design) -> None:
        """Build the default law (thrust limits as bench/robustness.py's) for a scenario."""
        limits = scenario.thrust_limits or DEFAULT_THRUST_LIMITS
        super().__init__(design, robust=dataclasses.replace(RobustConfig(),
                                                            thrust_limits=tuple(limits)))
        self.scenario = scenario
        self.k = 0
        self.previous_baseline = 0.0

    def step(self, y, thrust_baseline_input, dt, thrust_applied_ned=None):
        """Scale the applied u_a the observer sees by Lambda, and divide u_a by it."""
        ratio = self.design.nominal_mass / float(self.scenario.mass(self.k * dt))
        self.k += 1
        if thrust_applied_ned is not None:
            thrust_applied_ned = self.previous_baseline + ratio * (
                thrust_applied_ned - self.previous_baseline)
        self.previous_baseline = float(thrust_baseline_input)
        out = super().step(y, thrust_baseline_input, dt, thrust_applied_ned)
        return dataclasses.replace(out, thrust_adaptive=out.thrust_adaptive / ratio)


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


def main() -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--delays', type=int, nargs='+', default=[0, 1, 2, 3])
    a = ap.parse_args()
    thesis = dataclasses.replace(load_scenario(THESIS), rate_hz=250.0)
    print('| delay (samples) | baseline alone | new default | new default, true mass ratio '
          '| oracle, d late | oracle, d + 1 late |')
    print('|---|---|---|---|---|---|')
    for d in a.delays:
        delay = d / thesis.rate_hz
        sc = dataclasses.replace(thesis, adaptation=True,
                                 faults=Faults(adaptive_delay=delay, baseline_delay=delay))
        cells = [peak_after_step(run(column, sc))
                 for column in ('baseline alone', 'new default')]
        with np.errstate(all='ignore'):
            cells.append(peak_after_step(simulate(
                sc, augmenter=KnownEffectiveness(sc, make_design()))))
            cells += [peak_after_step(simulate(sc, augmenter=Oracle(sc, extra)))
                      for extra in (0, 1)]
        print(f'| {d} ({1000 * delay:g} ms) | ' + ' | '.join(cells) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
