"""
The thesis's reference model against the nominal one on the nonlinear vehicle, per setpoint.

    python bench/reference_models.py

Offline ``simulate``, ``model: nonlinear`` (rotors 0.6 .. 79.35 N), 1.51 -> 1.90 kg at
4-6 s, 10 N down at 9 s; altitude error at 16 s (mm), adaptation on / off, for
``reference_model: thesis`` (a spring towards z = 0: u_b settles at 60.4 N per metre)
and ``nominal`` (K1 = 0: the hover thrust at any altitude).  Prints a Markdown table
(docs/YOUR_VEHICLE.md) and the load.
"""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from mrac_altitude.core.scenario import parse_scenario  # noqa: E402
from mrac_altitude.core.simulation import simulate  # noqa: E402

SETPOINTS = (1.0, 1.2, 1.3, 1.5, 2.0)


def error_mm(reference: str, setpoint: float, adaptation: bool) -> float:
    """Altitude minus setpoint (mm) at the end of the flight."""
    result = simulate(parse_scenario({
        'duration': 16.0, 'rate_hz': 250.0, 'model': 'nonlinear',
        'reference_model': reference, 'adaptation': adaptation,
        'setpoint': [[0.0, setpoint]], 'mass': [[0.0, 1.51], [4.0, 1.51], [6.0, 1.90]],
        'disturbance': [[0.0, 0.0], [9.0, 0.0], [9.0, -10.0]]}))
    return 1e3 * float(-result.x[-1, 0] - setpoint)


def main() -> int:
    """Print the table."""
    print('| reference model, adaptation | ' + ' | '.join(f'{h:g} m' for h in SETPOINTS)
          + ' |')
    print('|---|' + '---|' * len(SETPOINTS))
    for reference in ('thesis', 'nominal'):
        for on in (True, False):
            cells = [f'{error_mm(reference, h, on):.0f}' for h in SETPOINTS]
            print(f'| {reference}, {"on" if on else "off"} | ' + ' | '.join(cells) + ' |',
                  flush=True)
    print(f'\nload: {os.getloadavg()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
