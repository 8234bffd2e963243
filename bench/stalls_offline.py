"""
Stalls offline: the loop's core objects with one node's answers withheld for a while.

    PYTHONPATH=. python bench/stalls_offline.py [--rate 250]

The thesis scenario (core.simulation's objects, one per node, in the same order)
with, from ``at`` for ``seconds`` of sample time, one of:

* ``baseline``: no u_b and so no u_a (the augmenter waits for u_b): the plant's
  answer rule holds the last pair whole (core.answers rule 4);
* ``augmenter``: no u_a; the baseline flies on, the rule holds, then fades the
  last pair's u_a;
* ``guard``: the augmenter answers but its timing guard holds u_a out
  (core.augmenter ``set_held``; the weights frozen the first half, as
  core.supervisor's warm-up), as on answers later than the delay margin, then
  releases it;
* ``late start``: the guard holds u_a out from the first sample until the end
  of the stall, as a real-time augmenter that waits for good timing at its
  start under load (the weights learn at the hover, not in the climb).

After a baseline or augmenter stall the augmenter, back, holds u_a while
its weights catch up (the guard's warm-up, as the node does after a gap in
the samples).  A stalled plant freezes the vehicle and its clock with it: in
sample time nothing happens, and the augmenter node goes on as if it had not
stalled (nothing missed), so it has no row here.  Prints the peak |altitude - setpoint| (mm) over
3 s from the stall (ending at the 10 s push for a stall before it) for the
baseline alone and the default, and whether the default is within the
baseline alone's + 10 %.
"""

import argparse
import math
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mrac_altitude.core.answers import AnswerRule  # noqa: E402
from mrac_altitude.core.augmenter import DEFAULT_GAMMA, MracObaAugmenter  # noqa: E402
from mrac_altitude.core.frames import altitude_to_ned_z  # noqa: E402
from mrac_altitude.core.models import (baseline_limits, make_baseline,  # noqa: E402
                                       make_scenario_plant, plant_step, scenario_robust)
from mrac_altitude.core.scenario import parse_scenario  # noqa: E402
from mrac_altitude.core.simulation import sample_period_ns  # noqa: E402
from mrac_altitude.core.supervisor import GuardConfig  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

KINDS = ('baseline', 'augmenter', 'guard', 'late start')
MOMENTS = {'early': 3.0, 'mass change': 6.0, 'after push': 10.5}
PUSH_AT = 10.0


def fly(scenario, kind: str, at: float, seconds: float, adaptation: bool) -> np.ndarray:
    """Return |altitude - setpoint| (m) per sample of one flight with the stall."""
    design = scenario.models.design()
    models = scenario.models
    dt = scenario.sample_time
    period_ns = sample_period_ns(scenario.rate_hz)
    baseline = make_baseline(models, design, *baseline_limits(models, scenario.thrust_limits))
    plant = make_scenario_plant(models, scenario.mass, scenario.disturbance,
                                thrust_limits=scenario.thrust_limits)
    augmenter = MracObaAugmenter(design, gamma=DEFAULT_GAMMA, enabled=adaptation,
                                 robust=scenario_robust(models, design, scenario.thrust_limits))
    offset = models.augmenter_input_offset(design)      # as core.simulation: nominal m_nom g
    rule = AnswerRule()
    k0, k1 = int(round(at / dt)), int(round((at + seconds) / dt))
    if kind == 'late start':
        kind, k0 = 'guard', 0
    warm = k0 + (k1 - k0) // 2
    resume = int(round(GuardConfig(delay_margin=1.0).resume_after / dt))
    error = np.zeros(scenario.num_samples)
    applied = None
    last = None
    for k in range(scenario.num_samples):
        t_ns = k * period_ns
        t = k * dt
        x = plant.x.copy()
        rule.publish(t_ns)
        z_ref = altitude_to_ned_z(scenario.setpoint(t))
        error[k] = abs(x[0] - z_ref)
        stalled = k0 <= k < k1
        if kind == 'guard' and adaptation:
            augmenter.set_held(k0 <= k < k1)
            augmenter.set_frozen(k0 <= k < warm)
        elif kind != 'guard' and adaptation and k >= k1:
            # Back from an interruption: the guard's warm-up (core.supervisor), u_a held
            # at what the plant applied, the weights frozen, then adapting, then on.
            augmenter.set_held(k < k1 + resume)
            augmenter.set_frozen(k < k1 + resume // 2)
        if kind == 'baseline' and stalled:
            choice = rule.select(t_ns)
            applied = plant_step(plant, choice.thrust_baseline, choice.thrust_adaptive, dt)
            continue
        u_b = baseline.step(x, z_ref, dt)
        rule.offer_baseline(t_ns, u_b)
        if not (kind == 'augmenter' and stalled):
            step_dt = dt if last is None else (k - last) * dt
            if last is not None and k - last > 1:
                augmenter.reset()          # a gap: the observer restarts (weights kept)
            out = augmenter.step(x, u_b + offset, step_dt,
                                 thrust_applied_ned=None if applied is None else applied + offset)
            last = k
            rule.offer_adaptive(t_ns, out.thrust_adaptive)
        choice = rule.select(t_ns)
        applied = plant_step(plant, choice.thrust_baseline, choice.thrust_adaptive, dt)
    return error


def window(at: float, length: float = 3.0) -> tuple:
    """Flight times [t0, t1) over which a stall is judged (as fault_flights.stall_window)."""
    end = at + length
    return at, (min(end, PUSH_AT) if at < PUSH_AT else end)


def main(args=None) -> None:
    """Fly the offline matrix and print it as a markdown table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--kinds', nargs='+', default=list(KINDS), choices=KINDS)
    p.add_argument('--seconds', nargs='+', type=float, default=[0.1, 0.5, 2.0])
    p.add_argument('--moments', nargs='+', default=list(MOMENTS), choices=MOMENTS)
    p.add_argument('--reference-model', choices=('nominal', 'thesis'), default='nominal',
                   help='the reference model of both controllers (default: the package default)')
    ns = p.parse_args(args)
    data = yaml.safe_load((ROOT / 'config' / 'scenarios' / 'thesis.yaml').read_text())
    scenario = parse_scenario(dict(data, duration=13.0, reference_model=ns.reference_model))
    print(f'reference_model: {ns.reference_model}\n')
    t = np.arange(scenario.num_samples) * scenario.sample_time
    print('| stalled | for | at | baseline alone (mm) | new default (mm) | within + 10 % |')
    print('|---|---|---|---|---|---|')
    ok = 0
    rows = 0
    for seconds in ns.seconds:
        for kind in ns.kinds:
            for moment in ns.moments:
                at = MOMENTS[moment]
                t0, t1 = window(at)
                sel = (t >= t0) & (t < t1)
                peaks = []
                for adaptation in (False, True):
                    if kind in ('guard', 'late start') and not adaptation:
                        error = fly(scenario, 'guard', at, 0.0, False)
                    else:
                        error = fly(scenario, kind, at, seconds, adaptation)
                    peaks.append(float(np.max(error[sel])) if np.all(np.isfinite(error))
                                 else math.inf)
                good = peaks[1] <= 1.1 * peaks[0] + 1e-3
                ok += good
                rows += 1
                print(f'| {kind} | {seconds:g} s | {moment} ({at:g} s) | {1e3 * peaks[0]:.1f} | '
                      f'{1e3 * peaks[1]:.1f} | {"ok" if good else "WORSE"} |', flush=True)
    print(f'\n{ok} of {rows} within the baseline alone + 10 %')


if __name__ == '__main__':
    main()
