"""
RotorPy's multirotor as the plant (``model: rotorpy``): speed, accuracy, off / on tables.

1. Speed: wall time of a 20 s offline ``simulate`` of the shipped Hummingbird
   scenario, beside the same scenario on the package's own nonlinear vehicle, in
   this invocation, with the load (``uptime``).
2. Accuracy of the integrator settings: the altitude of that flight with RotorPy's
   default integration (rk4, one step per 4 ms sample) and others, against scipy's
   DOP853 at rtol 1e-10, atol 1e-12.
3. Off / on per airframe and wind (docs/ROTORPY.md): peak deviation over the mass
   ramp and after the push, RMS error, largest thrust.
4. 60 s of moderate Dryden gusts per airframe: no divergence, RMS error on vs off,
   thrust within the rotors' range.

    PYTHONPATH=. python bench/rotorpy_plant.py [speed|accuracy|table|gusts ...]
"""

import copy
import dataclasses
import os
from pathlib import Path
import sys
import time

from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {'hummingbird': 'rotorpy_hummingbird.yaml', 'crazyflie': 'rotorpy_crazyflie.yaml'}
WINDS = {'none': None, 'constant [3, 0, -0.5] m/s': {'constant': [3.0, 0.0, -0.5]},
         'Dryden, mean [2, 0, 0], sigma 1.5 m/s': {
             'dryden': {'mean': [2.0, 0.0, 0.0], 'sigma': [1.5, 1.5, 1.5], 'seed': 1}}}
GUSTS = {'dryden': {'mean': [2.0, 0.0, 0.0], 'sigma': [1.5, 1.5, 1.5], 'seed': 1}}


def load(name: str) -> dict:
    """Return a shipped scenario mapping."""
    return yaml.safe_load((ROOT / 'config' / 'scenarios' / SCENARIOS[name]).read_text())


def with_rotorpy(data: dict, **keys) -> dict:
    """Return the mapping with keys set in its rotorpy section."""
    out = copy.deepcopy(data)
    out['rotorpy'].update(keys)
    return out


def fly(data: dict, adaptation: bool = True):
    """Simulate a scenario mapping; return (result, wall seconds)."""
    scenario = dataclasses.replace(parse_scenario(data), adaptation=adaptation)
    start = time.perf_counter()
    result = simulate(scenario)
    return result, time.perf_counter() - start


def load_line() -> str:
    """Return the machine's load averages (1, 5, 15 min) and core count."""
    one, five, fifteen = os.getloadavg()
    return f'load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores'


def speed() -> None:
    """Section 1."""
    data = load('hummingbird')
    nonlinear = {k: v for k, v in data.items() if k != 'rotorpy'}
    nonlinear['model'] = 'nonlinear'
    print(f'## Speed: 20 s flight offline ({load_line()})\n')
    print('| plant | wall time (s) | ratio to the nonlinear vehicle |\n|---|---:|---:|')
    _, base = fly(nonlinear)
    for label, spec in (('nonlinear vehicle (core.vehicle)', None),
                        ('RotorPy Hummingbird, rk4 x 1 per sample (default)', {}),
                        ('RotorPy Hummingbird, solve_ivp RK45 (RotorPy default)',
                         {'integrator': {'method': 'RK45', 'rtol': 1e-3, 'atol': 1e-6}})):
        seconds = base if spec is None else fly(with_rotorpy(data, **spec))[1]
        print(f'| {label} | {seconds:.2f} | {seconds / base:.2f} |')
    print(f'\n(after the runs: {load_line()})\n')


def accuracy() -> None:
    """Section 2."""
    data = load('hummingbird')
    reference, _ = fly(with_rotorpy(data, integrator={'method': 'DOP853', 'rtol': 1e-10,
                                                      'atol': 1e-12}))
    print('## Accuracy of the integrator settings (20 s Hummingbird flight, against DOP853 '
          'at rtol 1e-10)\n')
    print('| integrator | largest altitude difference (m) | largest thrust difference (N) | '
          'wall time (s) |\n|---|---:|---:|---:|')
    for label, spec in (('rk4, 1 step per sample (default)', {'method': 'rk4', 'steps': 1}),
                        ('rk4, 4 steps per sample', {'method': 'rk4', 'steps': 4}),
                        ('RK45, rtol 1e-3, atol 1e-6',
                         {'method': 'RK45', 'rtol': 1e-3, 'atol': 1e-6})):
        result, seconds = fly(with_rotorpy(data, integrator=spec))
        dz = np.max(np.abs(result.x[:, 0] - reference.x[:, 0]))
        du = np.max(np.abs(result.thrust_applied - reference.thrust_applied))
        print(f'| {label} | {dz:.2e} | {du:.2e} | {seconds:.2f} |')
    print()


def table() -> None:
    """Section 3."""
    print(f'## Off / on per airframe and wind ({load_line()})\n')
    print('| airframe | wind | mass ramp: peak 5-10 s (mm) off / on | push: peak after 10 s '
          '(mm) off / on | RMS error 3-20 s (mm) off / on | largest thrust (N) off / on |')
    print('|---|---|---:|---:|---:|---:|')
    for name in SCENARIOS:
        base = load(name)
        setpoint = base['setpoint'][0][1]
        for label, wind in WINDS.items():
            data = with_rotorpy(base, **({'wind': wind} if wind else {}))
            cells = [[], [], [], []]
            for adaptation in (False, True):
                r, _ = fly(data, adaptation)
                err = 1e3 * np.abs(-r.x[:, 0] - setpoint)
                cells[0].append(err[(r.t >= 5.0) & (r.t < 10.0)].max())
                cells[1].append(err[r.t >= 10.0].max())
                cells[2].append(np.sqrt(np.mean(err[r.t >= 3.0] ** 2)))
                cells[3].append((-r.thrust_applied).max())
            print(f'| {name} | {label} | ' + ' | '.join(
                f'{a:.2f} / {b:.2f}' if i < 3 else f'{a:.3f} / {b:.3f}'
                for i, (a, b) in enumerate(cells)) + ' |')
    print()


def gusts() -> None:
    """Section 4."""
    print(f'## 60 s of Dryden gusts, mean [2, 0, 0] m/s, sigma 1.5 m/s ({load_line()})\n')
    print('| airframe | RMS error 3-60 s (mm) off / on | largest |error| (mm) off / on | '
          'thrust range (N) on | rotors (N) |\n|---|---:|---:|---:|---:|')
    for name in SCENARIOS:
        data = with_rotorpy(load(name), wind=GUSTS)
        data.update(duration=60.0)
        setpoint = data['setpoint'][0][1]
        rows = []
        for adaptation in (False, True):
            r, _ = fly(data, adaptation)
            err = 1e3 * np.abs(-r.x[:, 0] - setpoint)
            rows.append((np.sqrt(np.mean(err[r.t >= 3.0] ** 2)), err[r.t >= 3.0].max(),
                         (-r.thrust_applied).min(), (-r.thrust_applied).max()))
        rotors = parse_scenario(data).models.rotorpy
        (rms_off, peak_off, _, _), (rms_on, peak_on, lo, hi) = rows
        print(f'| {name} | {rms_off:.2f} / {rms_on:.2f} | {peak_off:.2f} / {peak_on:.2f} | '
              f'{lo:.3f} .. {hi:.3f} | {rotors.thrust_min_up:.3f} .. '
              f'{rotors.thrust_max_up:.3f} |')
    print()


if __name__ == '__main__':
    sections = {'speed': speed, 'accuracy': accuracy, 'table': table, 'gusts': gusts}
    for section in sys.argv[1:] or list(sections):
        sections[section]()
