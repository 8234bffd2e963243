"""
Four vehicle specs through ``design`` and flown on the nonlinear vehicle scaled to each.

    python bench/vehicles.py [--quick]

Per vehicle, rate (250, 100 Hz) and answer latency (0, 1, 2 samples late): the
design's delay margins, and the peak altitude deviation after a 30 % mass ramp
(5-7 s) and after a push of 20 % of the weight (10 s), adaptation off and on.
Then, per vehicle and rate, the design's delay margin at the nominal mass beside a
delay sweep of ``simulate`` (the first count of late samples that diverges, on the
linear vehicle the margin linearises).  Prints Markdown tables (docs/YOUR_VEHICLE.md
quotes them) and the load.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from mrac_altitude.core.vehicle_design import (design_vehicle,  # noqa: E402
                                               parse_vehicle_spec, SpecError)
from mrac_altitude.core.vehicle_flights import (diverges_late, fly_design,  # noqa: E402
                                                VEHICLE_SPECS)


def main() -> int:
    """Run the matrix and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--quick', action='store_true', help='250 Hz, 1 sample late only')
    ns = p.parse_args()
    rates = (250.0,) if ns.quick else (250.0, 100.0)
    lates = (1,) if ns.quick else (0, 1, 2)
    print('| vehicle | rate | late | reference | Gamma | margin on / off (samples) | '
          'ramp peak off / on (mm) | push peak off / on (mm) | on/off |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name, spec in VEHICLE_SPECS.items():
        for rate in rates:
            for late in lates:
                s = parse_vehicle_spec(dict(spec, rate_hz=rate, latency=late / rate))
                try:
                    d = design_vehicle(s)
                except SpecError as exc:
                    print(f'| {name} | {rate:g} Hz | {late} | refused: {exc} |||||||')
                    continue
                f = fly_design(d)
                m_on = min(m.adaptive for m in d.margins)
                m_off = min(m.baseline for m in d.margins)
                ratio = max(f.ramp_on / f.ramp_off, f.push_on / f.push_off)
                print(f'| {name} | {rate:g} Hz | {late} | {d.reference_model} | '
                      f'{d.gamma:.4g} | {m_on} / {m_off} | {1e3 * f.ramp_off:.2f} / '
                      f'{1e3 * f.ramp_on:.2f} | {1e3 * f.push_off:.2f} / {1e3 * f.push_on:.2f} '
                      f'| {ratio:.2f} |', flush=True)
    print('\n| vehicle | rate | margin at m_nom on / off | simulate: first late count that '
          'diverges on / off |')
    print('|---|---|---|---|')
    for name, spec in VEHICLE_SPECS.items():
        for rate in rates:
            d = design_vehicle(parse_vehicle_spec(dict(spec, rate_hz=rate)))
            m = [m for m in d.margins if m.mass == d.spec.nominal_mass][0]
            first = []
            for on, margin in ((True, m.adaptive), (False, m.baseline)):
                late = max(margin - 1, 0)
                while not diverges_late(d, late, m.mass, adaptation=on) and late < margin + 5:
                    late += 1
                first.append(late)
            print(f'| {name} | {rate:g} Hz | {m.adaptive} / {m.baseline} | {first[0]} / '
                  f'{first[1]} |', flush=True)
    print(f'\nload: {os.getloadavg()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
