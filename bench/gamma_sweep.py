"""
Stability and disturbance rejection of the sampled MRAC-OBA over rate and Gamma.

    python bench/gamma_sweep.py [--out docs/GAMMA_SWEEP.md]

Runs the thesis scenario offline (core.simulation) for each rate and Gamma = g I,
with the nominal mass profile and with one ending 34 % below nominal, and reports
the peak altitude deviation after the 50 N step, or 'unstable' when the run does
not settle.  Also runs the two simplest alternatives the core's docstring argues
against (forward Euler for observer and weights; the plain zero-order hold of y),
so the choice is measured, not asserted.  The alternatives are passed in as
another observer or update law (MracObaAugmenter's ``observer`` and ``law``).
"""

import argparse
import dataclasses
from pathlib import Path
import time

from mrac_altitude.core.adaptive_law import NormalisedGradientLaw, RobustConfig
from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.design import make_design
from mrac_altitude.core.observer import ReferenceObserver
from mrac_altitude.core.scenario import load_scenario, Profile
from mrac_altitude.core.simulation import simulate
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RATES = (50.0, 100.0, 250.0, 1000.0)
GAMMAS = (1e3, 3e3, 1e4, 1.7e4, 1e5, 1e6, 1e8, 1e10)


def verdict(result) -> str:
    """Peak deviation after the step in mm, or 'unstable'."""
    if not np.all(np.isfinite(result.x)):
        return 'unstable'
    # A diverging u_a is refused by the plant's answer rule (answer_limit), which then
    # flies the baseline alone: still the law's failure.
    if (not np.all(np.isfinite(result.thrust_adaptive))
            or np.max(np.abs(result.thrust_adaptive)) > 1e4):
        return 'unstable'
    tail = result.t >= result.t[-1] - 2.0
    if (np.max(np.abs(result.x[tail, 0] - result.setpoint_z[tail])) > 2e-3
            or np.ptp(result.thrust_adaptive[tail]) > 0.5):
        return 'unstable'
    after = result.t >= 10.0
    return f'{1000 * np.max(np.abs(result.x[after, 0] - result.setpoint_z[after])):.2f}'


class EulerObserver(ReferenceObserver):
    """Forward Euler for the observer (for comparison only)."""

    def advance(self, y, dt, matched_input=0.0):
        """Advance xhat by one forward-Euler step of the continuous observer."""
        if self.x_ref is None:
            self.x_ref = y.copy()
            return self.x_ref
        d = self.design
        xdot = (d.error_matrix @ self.x_ref + d.Br.ravel() * self._held_u_b
                + d.L @ self._held_y + d.Bo.ravel() * matched_input)
        self.x_ref = self.x_ref + dt * xdot
        return self.x_ref

    def hold(self, y, thrust_baseline_ned):
        """Keep y and u_b for the next Euler step."""
        super().hold(y, thrust_baseline_ned)
        self._held_y, self._held_u_b = y, thrust_baseline_ned


class EulerLaw(NormalisedGradientLaw):
    """Forward Euler for the weights: the last sample's e and f, no normalisation."""

    def __init__(self, robust):
        """Law without the robust terms of ``robust`` beyond what it names."""
        super().__init__(robust)
        self._e, self._f = np.zeros(2), None

    def update(self, weights, f, error, dt, gamma, pbo, g_e, target, push=0):
        """What[k] = What[k-1] + dt Gamma f[k-1] e[k-1]^T P Bo."""
        f_prev = f if self._f is None else self._f
        new = weights + dt * gamma * f_prev * float(self._e @ pbo)
        self._e, self._f = error.copy(), f.copy()
        return new, 0.0


class ZohObserver(ReferenceObserver):
    """The package's observer but y held constant between samples (for comparison only)."""

    def discrete(self, dt):
        """Matrices without the first-order hold of y."""
        d = super().discrete(dt)
        return dataclasses.replace(d, g_y1=np.zeros_like(d.g_y1))


def package(robust=RobustConfig()):
    """Make the package's augmenter with ``robust`` (default: the package's defaults)."""
    return lambda design, gamma: MracObaAugmenter(design, gamma=gamma, robust=robust)


def thesis_with(observer_cls=None, law_cls=None):
    """Make augmenters with the thesis's law as printed and another observer or law."""
    def make(design, gamma):
        robust = RobustConfig.thesis()
        return MracObaAugmenter(
            design, gamma=gamma, robust=robust,
            observer=observer_cls(design) if observer_cls else None,
            law=law_cls(robust) if law_cls else None)
    return make


def run_table(scenario, make_augmenter=package()) -> dict:
    """Verdicts per (rate, gamma)."""
    table = {}
    for rate in RATES:
        for g in GAMMAS:
            with np.errstate(all='ignore'):
                r = simulate(dataclasses.replace(scenario, rate_hz=rate),
                             augmenter=make_augmenter(make_design(), [g] * 5))
            table[(rate, g)] = verdict(r)
    return table


def markdown(title: str, table: dict) -> str:
    """One markdown table: rows Gamma, columns rates."""
    lines = [f'### {title}', '', '| Gamma | ' + ' | '.join(f'{r:g} Hz' for r in RATES) + ' |',
             '|---|' + '---|' * len(RATES)]
    for g in GAMMAS:
        lines.append(f'| {g:.2g} I | ' + ' | '.join(table[(r, g)] for r in RATES) + ' |')
    return '\n'.join(lines) + '\n'


def main() -> None:
    """Run the sweep and write the markdown report."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'GAMMA_SWEEP.md')
    ns = p.parse_args()
    start = time.monotonic()
    thesis = load_scenario(ROOT / 'config' / 'scenarios' / 'thesis.yaml')
    light = dataclasses.replace(thesis, mass=Profile([0.0, 5.0, 7.0], [1.51, 1.51, 1.0]))
    baseline = {r: verdict(simulate(dataclasses.replace(thesis, rate_hz=r, adaptation=False)))
                for r in RATES}
    parts = [
        '# Gamma sweep of the sampled MRAC-OBA', '',
        'Peak altitude deviation (mm) after the 50 N step of the thesis scenario, or',
        "'unstable' (not settled within 2 mm, or u_a still moving, in the last 2 s).",
        'Command: `python bench/gamma_sweep.py` (offline, deterministic).', '',
        'Baseline alone: ' + ', '.join(f'{r:g} Hz {v} mm' for r, v in baseline.items()), '',
        markdown('The package (defaults: applied-thrust observer, projection, limits)',
                 run_table(thesis)),
        markdown('The package, mass ending at 1.0 kg (34 % below nominal)', run_table(light)),
        "The tables below fly the thesis's law as printed (`RobustConfig.thesis()`:",
        "commanded observer, no projection, no limits) with the package's exact",
        'sampled observer and normalised semi-implicit step, or one of the alternatives.',
        '',
        markdown("The thesis's law, exact sampled observer, semi-implicit normalised update",
                 run_table(thesis, thesis_with())),
        markdown('For comparison: y held constant between samples, mass ending at 1.0 kg',
                 run_table(light, thesis_with(observer_cls=ZohObserver))),
        markdown('For comparison: forward Euler for observer and weights', run_table(
            thesis, thesis_with(EulerObserver, EulerLaw))),
        f'Run time: {time.monotonic() - start:.0f} s.', '',
    ]
    ns.out.write_text('\n'.join(parts))
    print('\n'.join(parts))


if __name__ == '__main__':
    main()
