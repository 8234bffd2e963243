"""
Offline robustness tables: delay, drop, noise and saturation, three laws side by side.

    python bench/robustness.py [--only delay|delay50|drop|noise|saturation ...]
                               [--hover-duration 120] [--out docs/ROBUSTNESS.md]

Every cell is one deterministic run of core.simulation.simulate with the fault
given as scenario data (``faults``, ``noise``, ``thrust_limits``), so the plant's
answer rule (core/answers.py) applies it exactly as the plant node does in
lockstep.  The columns:

* **baseline alone**: the scenario with ``adaptation: false``;
* **thesis law as printed**: the MRAC-OBA with no protection (when the
  augmenter has a ``RobustConfig``, ``RobustConfig.thesis()``: no projection,
  no limits, the thesis's commanded-input observer; before that, the package's
  augmenter, which is the thesis's law with the sampled, normalised step);
* **new default**: ``MracObaAugmenter``'s defaults, told the vehicle's thrust
  limits (as a user sets the augmenter's limits to the vehicle's), or
  "pending" while the augmenter has no ``RobustConfig``.

The script rewrites only its own tables, each between two marker lines (it
creates the file when there is none), so sections written by hand or by other
benchmarks (CPU hog, kill and restart, link cut) stay as they are.
"""

import argparse
import dataclasses
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional

from mrac_altitude.core import augmenter as aug
from mrac_altitude.core.design import make_design
from mrac_altitude.core.plant import DEFAULT_THRUST_LIMITS
from mrac_altitude.core.scenario import Faults, load_scenario, Noise, parse_scenario
from mrac_altitude.core.simulation import LoopConfig, simulate
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / 'config' / 'scenarios' / 'thesis.yaml'
BEGIN = '<!-- BEGIN bench/robustness.py {name}: generated, edit the script instead -->'
END = '<!-- END bench/robustness.py {name} -->'
RobustConfig = getattr(aug, 'RobustConfig', None)
COLUMNS = ('baseline alone', 'thesis law as printed', 'new default')
STEP_T = 10.0
"""Time of the thesis's 50 N step (s)."""
NOISE_X1 = (0.005, 0.02)
"""Sensor noise x1: 5 mm and 0.02 m/s (standard deviations)."""

SATURATION_LOW = {
    'duration': 10.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]], 'mass': [[0.0, 1.3]],
    'disturbance': [[0.0, 0.0], [4.0, 0.0], [4.0, 15.0], [5.0, 15.0], [5.0, 0.0]],
}
"""Needs less than zero thrust for a second: 1.3 kg (12.75 N) pushed up by 15 N."""

HOVER = {'duration': 120.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
         'mass': [[0.0, 1.6]], 'disturbance': [[0.0, 0.0]]}


def law(column: str, scenario) -> Optional[aug.MracObaAugmenter]:
    """Return the augmenter of a column for a scenario (None: adaptation off)."""
    design = make_design()
    gamma = scenario.gamma or aug.DEFAULT_GAMMA
    if column == 'baseline alone':
        return None
    if column == 'thesis law as printed':
        if RobustConfig is None:
            return aug.MracObaAugmenter(design, gamma=gamma)
        return aug.MracObaAugmenter(design, gamma=gamma, robust=RobustConfig.thesis(),
                                    transition_time=0.0)
    limits = scenario.thrust_limits or DEFAULT_THRUST_LIMITS
    robust = dataclasses.replace(RobustConfig(), thrust_limits=tuple(limits))
    return aug.MracObaAugmenter(design, gamma=gamma, robust=robust)


def run(column: str, scenario, loop: LoopConfig = LoopConfig()):
    """One run, or None for a pending column."""
    if column == 'new default' and RobustConfig is None:
        return None
    augmenter = law(column, scenario)
    sc = dataclasses.replace(scenario, adaptation=augmenter is not None)
    with np.errstate(all='ignore'):
        return simulate(sc, augmenter=augmenter, loop=loop)


def deviation(r) -> np.ndarray:
    """|altitude - setpoint| of the true state (m)."""
    return np.abs(r.x[:, 0] - r.setpoint_z)


def settled(r, tail: float = 2.0, tolerance: float = 0.05) -> bool:
    """Finite, and within tolerance (m) of the setpoint over the last ``tail`` s."""
    if not (np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.thrust_applied))):
        return False
    return bool(np.max(deviation(r)[r.t >= r.t[-1] - tail]) < tolerance)


def unsettled(r) -> Optional[str]:
    """None if the run settled; else 'diverges' or how far off it still is."""
    if settled(r):
        return None
    tail = deviation(r)[r.t >= r.t[-1] - 2.0]
    if not np.all(np.isfinite(tail)) or np.max(tail) > 1.0:
        return 'diverges'
    return f'not settled ({1000 * np.max(tail):.0f} mm in the last 2 s)'


def peak_after_step(r) -> str:
    """Peak deviation after the step (mm), or why there is none."""
    if r is None:
        return 'pending'
    return unsettled(r) or f'{1000 * np.max(deviation(r)[r.t >= STEP_T]):.1f}'


# --- tables -------------------------------------------------------------------------
def delay_table(rate_hz: float, samples: range) -> dict:
    """Answers (u_b and u_a) applied d samples late: peak deviation after the step."""
    thesis = dataclasses.replace(load_scenario(THESIS), rate_hz=rate_hz)
    rows = {}
    for d in samples:
        delay = d / rate_hz
        sc = dataclasses.replace(thesis, faults=Faults(adaptive_delay=delay,
                                                       baseline_delay=delay))
        rows[f'{d} ({1000 * delay:g} ms)'] = [peak_after_step(run(c, sc)) for c in COLUMNS]
    return {
        'title': f'Answers applied late, {rate_hz:g} Hz',
        'what': ('u_b and u_a both take effect d samples after the state sample they '
                 'answer (`faults: {adaptive_delay: d/rate, baseline_delay: d/rate}`); '
                 "peak altitude deviation (mm) after the thesis's 50 N step, or why there is "
                 "none (not back within 5 cm in the last 2 s). The plant's command_timeout "
                 '(50 ms) still applies: without a pair within it the plant flies the '
                 "newest u_b with the last pair's u_a, held, then faded (core.answers rule "
                 '4).'),
        'header': 'delay (samples)', 'rows': rows,
        'cell': f'rate_hz: {rate_hz:g}\nfaults: {{adaptive_delay: D, baseline_delay: D}}',
    }


def drop_table(shares=(0.0, 0.1, 0.2, 0.3, 0.4, 0.5)) -> dict:
    """Tabulate a share of the u_a answers lost: the plant holds the previous pair."""
    thesis = load_scenario(THESIS)
    rows = {}
    for p in shares:
        sc = dataclasses.replace(thesis, faults=Faults(adaptive_drop=p, seed=1))
        rows[f'{100 * p:g} %'] = [peak_after_step(run(c, sc)) for c in COLUMNS]
    return {
        'title': 'u_a answers lost',
        'what': ('A share of the u_a answers is lost (`faults: {adaptive_drop: p, seed: 1}`); '
                 'the plant then holds the previous pair (u_b included) until the next '
                 'complete one, or, after command_timeout, the newest u_b with that u_a '
                 'held, then faded (core.answers rule 4). Peak deviation (mm) after the '
                 '50 N step.'),
        'header': 'lost', 'rows': rows,
        'cell': 'faults: {adaptive_drop: P, seed: 1}',
    }


def noise_table(hover_duration: float) -> dict:
    """Sensor noise x1 and x4: thesis flight and a long hover."""
    thesis = load_scenario(THESIS)
    hover = parse_scenario(dict(HOVER, duration=hover_duration))
    rows = {}
    for scale in (1, 4):
        noise = Noise(NOISE_X1[0] * scale, NOISE_X1[1] * scale, seed=2)
        flight = [run(c, dataclasses.replace(thesis, noise=noise)) for c in COLUMNS]
        rest = [run(c, dataclasses.replace(hover, noise=noise)) for c in COLUMNS]
        cells = []
        for r, h in zip(flight, rest):
            if r is None:
                cells.append('pending')
                continue
            if not settled(r, tolerance=0.2) or not settled(h, tolerance=0.2):
                cells.append(unsettled(r) or unsettled(h) or 'not settled')
                continue
            after = r.t >= STEP_T
            rms = 1000 * np.sqrt(np.mean(deviation(r)[after] ** 2))
            thrust_sd = np.std(np.diff(-h.thrust_applied)) / np.sqrt(2.0)
            cells.append(f'{rms:.1f} mm / {thrust_sd:.1f} N / '
                         f'{np.linalg.norm(h.weights[-1]):.1f}')
        rows[f'x{scale} ({1000 * noise.altitude_std:g} mm, {noise.vertical_speed_std:g} m/s)'] \
            = cells
    return {
        'title': 'Sensor noise',
        'what': ('Gaussian noise on the measured altitude and vertical speed '
                 '(`noise: {altitude_std, vertical_speed_std, seed: 2}`). Each cell: RMS '
                 'altitude error after the 50 N step in the thesis flight / sample-to-sample '
                 f"thrust noise (std of the applied total thrust's increments / sqrt 2) in a "
                 f'{hover_duration:g} s hover at 1 m with 1.6 kg / |What| at the end of that '
                 'hover; otherwise why not (either run more than 20 cm off in its last 2 s).'),
        'header': 'noise', 'rows': rows,
        'cell': 'noise: {altitude_std: 0.005, vertical_speed_std: 0.02, seed: 2}',
    }


def saturation_table() -> dict:
    """Thrust limits reached: below (needs < 0 N) and above (thrust_max 70 N)."""
    low = parse_scenario(SATURATION_LOW)
    high = dataclasses.replace(load_scenario(THESIS), thrust_limits=(0.0, 70.0))
    rows = {}
    unlimited = dataclasses.replace(low.models, baseline_thrust_limits='unlimited')
    for label, sc, end in (('thrust min 0 N: 1.3 kg, +15 N for 4-5 s', low, 5.0),
                           ("thrust min 0 N, the thesis's unlimited baseline "
                            '(`baseline_thrust_limits: unlimited`)',
                            dataclasses.replace(low, models=unlimited), 5.0),
                           ('thrust max 70 N: thesis flight', high, None)):
        cells = []
        for c in COLUMNS:
            r = run(c, sc)
            if r is None:
                cells.append('pending')
                continue
            if unsettled(r):
                cells.append(unsettled(r))
                continue
            commanded = -(r.thrust_baseline + r.thrust_adaptive)
            if end is not None:
                after = r.t >= end
                out = np.flatnonzero(deviation(r)[after] > 0.05)
                back = 0.0 if out.size == 0 else r.t[after][out[-1]] - end + r.t[1]
                peak = 1000 * np.max(deviation(r)[r.t >= 4.0])
                cells.append(f'{peak:.0f} mm / {back:.2f} s / {np.min(commanded) + 0.0:.0f} N')
            else:
                after = r.t >= STEP_T
                out = np.flatnonzero(deviation(r)[after] > 0.05)
                back = 0.0 if out.size == 0 else r.t[after][out[-1]] - STEP_T + r.t[1]
                peak = 1000 * np.max(deviation(r)[after])
                cells.append(f'{peak:.0f} mm / {back:.2f} s / {np.max(commanded):.0f} N')
        rows[label] = cells
    return {
        'title': 'Thrust saturation',
        'what': ('`thrust_limits` reached; the baseline knows the same limits by default '
                 "(its clamping anti-windup; the node's `thrust_limits_enabled`, "
                 "`thrust_min`/`thrust_max`); with the thesis's unlimited baseline "
                 '(`baseline_thrust_limits: unlimited`) the baseline alone winds up and never '
                 'recovers. Each cell: peak deviation (mm) '
                 'after the push (or the step) / time after the push ends (or the step) '
                 'until the altitude is back within 5 cm for good / the most extreme '
                 'commanded total u_b + u_a (N up: below the minimum, or above the '
                 'maximum, is windup).'),
        'header': 'case', 'rows': rows, 'cell': None,
    }


TABLES: Dict[str, Callable[[argparse.Namespace], dict]] = {
    'delay': lambda ns: delay_table(250.0, range(0, 13)),
    'delay50': lambda ns: delay_table(50.0, range(0, 4)),
    'drop': lambda ns: drop_table(),
    'noise': lambda ns: noise_table(ns.hover_duration),
    'saturation': lambda ns: saturation_table(),
}


def markdown(name: str, table: dict) -> str:
    """One table as markdown with the commands that reproduce it."""
    lines = [f'### {table["title"]}', '', table['what'], '',
             f'| {table["header"]} | ' + ' | '.join(COLUMNS) + ' |',
             '|---|' + '---|' * len(COLUMNS)]
    for label, cells in table['rows'].items():
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    lines += ['', f'Reproduce: `python bench/robustness.py --only {name}`.']
    if table['cell'] is not None:
        lines[-1] += (' One cell of the baseline-alone column with the simulator: append to '
                      'a copy of `config/scenarios/thesis.yaml`')
        lines += ['', '```yaml', table['cell'], '```', '',
                  'and run `python -m mrac_altitude simulate COPY.yaml --csv out.csv '
                  "--adaptation off` (`--adaptation on`: the augmenter's defaults, the new "
                  'default column where the thrust limits are not reached).']
    lines.append('')
    return '\n'.join(lines)


def write(out: Path, blocks: Dict[str, str]) -> None:
    """Replace each named generated block of ``out``; create the file if there is none."""
    if not out.exists():
        skeleton = ['# Robustness', '', INTRO, '', '## Offline faults (bench/robustness.py)', '']
        skeleton += [f'{BEGIN.format(name=n)}\n{END.format(name=n)}\n' for n in TABLES]
        skeleton += ['## CPU hog', '', '(pending)', '', '## Kill and restart', '',
                     '(pending)', '', '## Link cut', '', '(pending)', '']
        out.write_text('\n'.join(skeleton))
    text = out.read_text()
    for name, body in blocks.items():
        begin, end = BEGIN.format(name=name), END.format(name=name)
        block = f'{begin}\n{body}\n{end}'
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            text = head + block + rest.split(end, 1)[1]
        else:
            marker = '## CPU hog'
            text = (text.replace(marker, block + '\n\n' + marker, 1) if marker in text
                    else text.rstrip('\n') + '\n\n' + block + '\n')
    out.write_text(text)


def gamma_label(gamma: float) -> str:
    """Return a diagonal Gamma as the docs write it: 1e4 I, 1.7e4 I."""
    return f'{gamma:.2g} I'.replace('e+0', 'e')


DEFAULT_GAMMA_TEXT = gamma_label(aug.DEFAULT_GAMMA[0])
INTRO = ('Deterministic offline runs (core.simulation) of the thesis scenario at 250 Hz '
         f'unless stated, Gamma = {DEFAULT_GAMMA_TEXT} (the default), the fault given '
         'as scenario data and applied by '
         "the plant's answer rule (core/answers.py) exactly as the plant node applies it in "
         "lockstep. Columns: the baseline alone; the thesis's law as printed, with no "
         "protection; the new default (MracObaAugmenter's defaults, told the vehicle's "
         'thrust limits).')


def main(args: Optional[List[str]] = None) -> None:
    """Run the selected tables and write them into the report."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--only', nargs='+', choices=sorted(TABLES), default=list(TABLES))
    p.add_argument('--hover-duration', type=float, default=120.0,
                   help='length of the noisy hover (s); the issue asks about 600')
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'ROBUSTNESS.md')
    ns = p.parse_args(args)
    start = time.monotonic()
    blocks = {}
    for name in ns.only:
        t0 = time.monotonic()
        body = markdown(name, TABLES[name](ns))
        if RobustConfig is None:
            body += ('\nThe new default column is pending: this augmenter has no '
                     'RobustConfig yet.\n')
        blocks[name] = body + f'\n({time.monotonic() - t0:.0f} s on this machine.)\n'
        print(blocks[name], flush=True)
    write(ns.out, blocks)
    print(f'wrote {ns.out} ({time.monotonic() - start:.0f} s)')


if __name__ == '__main__':
    main()
