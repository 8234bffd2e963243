"""
The replayed hover-thrust estimate against PX4's on sample_px4_events.ulg, by rate and Gamma.

    source scripts/env.sh     # from the repository root
    python bench/replay_px4.py [--ulog PATH]

For each replay rate (the log's vehicle_local_position is at 9.6 Hz; above it
the replay interpolates) and each Gamma, replays the airborne segment with the
nominal reference model (tools/replay's ULog defaults) and prints the final
normalised hover-thrust estimate, its difference from PX4's hover_thrust_estimate
at the end of the segment, the time (from the segment's start) each estimate
takes to come within 0.02 of its final value, and the largest difference while
both are in the air (PX4's estimate valid, before the touchdown at 25.7 s), and
the times to within 0.02 of the value each has at the touchdown.  At
10 Hz the thesis's design is refused by the rate checks, so that row uses
slower poles that pass them (named in the row).
"""

import argparse
from pathlib import Path

from mrac_altitude.core.replay import replay_flight, time_within
from mrac_altitude.io.ulog import load_ulog, thrust_normalised
from mrac_altitude.tools.replay import DEFAULTS, make_config, ULOG_DEFAULTS
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TOUCHDOWN = 25.7
"""s: the log's altitude stops falling and the thrust drops below hover (the ground)."""
SLOW_POLES = {'observer_design': 'poles', 'observer_poles': [-40.0, -100.0],
              'poles': [-2.5, -5.0, -10.0]}
"""Poles that pass the rate checks at 10 Hz (|observer pole| dt <= 10, baseline <= 1)."""


def row(path: Path, rate: float, gamma: float, extra: dict) -> str:
    """Replay once; one table row."""
    mass = 1.51
    u = load_ulog(path, rate, mass)
    values = dict(DEFAULTS, **ULOG_DEFAULTS, nominal_mass=mass, thrust_min=0.0,
                  thrust_max=mass * 9.81 / u.hover_share, gamma=gamma, **extra)
    result = replay_flight(u.flight, make_config(values, rate))
    ours = thrust_normalised(result.hover_thrust, u.hover_share, mass)
    start, end = u.segment
    inside = (u.px4_hover_t >= start) & (u.px4_hover_t <= end)
    px4_t, px4 = u.px4_hover_t[inside], u.px4_hover[inside]
    final_px4 = px4[np.isfinite(px4)][-1]
    t_ours = time_within(result.t, ours, 0.02) - start
    t_px4 = time_within(px4_t, px4, 0.02) - start
    air = np.isfinite(px4) & (px4_t < TOUCHDOWN)
    in_air = np.max(np.abs(np.interp(px4_t[air], result.t, ours) - px4[air]))
    before = result.t <= TOUCHDOWN
    t_ours_air = time_within(result.t[before], ours[before], 0.02) - start
    px4_before = px4_t <= TOUCHDOWN
    t_px4_air = time_within(px4_t[px4_before], px4[px4_before], 0.02) - start
    design = 'slow poles' if extra else 'thesis'
    return (f'| {rate:g} | {gamma:g} | {design} | {ours[-1]:.4f} | {final_px4:.4f} | '
            f'{ours[-1] - final_px4:+.4f} | {t_ours:.2f} | {t_px4:.2f} | {in_air:.4f} | '
            f'{t_ours_air:.2f} | {t_px4_air:.2f} |')


def main() -> None:
    """Print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--ulog', type=Path,
                   default=ROOT.parent / 'shared' / 'realulogs' / 'sample_px4_events.ulg')
    ns = p.parse_args()
    print('| rate (Hz) | Gamma | design | final, replayed | final, PX4 | difference | '
          'to 0.02, replayed (s) | to 0.02, PX4 (s) | max difference in the air | '
          'in the air to 0.02, replayed (s) | in the air to 0.02, PX4 (s) |')
    print('|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|')
    for rate, extra in ((10.0, SLOW_POLES), (20.0, {}), (100.0, {}), (250.0, {})):
        for gamma in (1.7e4, 300.0, 30.0, 10.0):
            print(row(ns.ulog, rate, gamma, extra), flush=True)


if __name__ == '__main__':
    main()
