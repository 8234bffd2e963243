"""
The vectorised batch simulator equals the scalar simulate, run by run.

Both call the same step functions (one kernel): ``simulate`` with floats, one
run; the batch with arrays, N runs.  These tests guard that one run and N runs
of it agree.
"""

import dataclasses

from mrac_altitude.core.batch import BatchRun, scalar_metrics, simulate_batch
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest


def random_runs(count: int, seed: int, duration: float = 4.0, faults: bool = True) -> list:
    """Draws over mass, disturbance, setpoint, Gamma, model, baseline, filter, noise, faults."""
    rng = np.random.default_rng(seed)
    fault_rng = np.random.default_rng([seed, 1])    # faults=False leaves the rest as is
    runs = []
    for i in range(count):
        m0, m1 = rng.uniform(1.2, 2.2, size=2)
        td = float(rng.uniform(1.0, 3.5))
        data = {'duration': duration, 'rate_hz': 250.0,
                'setpoint': [[0.0, 1.0], [1.5, 1.0], [2.0, float(rng.uniform(0.5, 2.0))]],
                'mass': [[0.0, float(m0)], [0.5, float(m0)], [2.5, float(m1)]],
                'disturbance': [[0.0, 0.0], [td, 0.0], [td, -float(rng.uniform(0.0, 60.0))]],
                'model': ['linear', 'nonlinear'][i % 2],
                'baseline': ['thesis', 'cascade'][(i // 2) % 2],
                'gamma': [float(rng.choice([1e3, 1e4, 3e4]))] * 5}
        if i % 3 == 0:
            data['state_filter'] = {'seed': i, 'acceleration_std': float(rng.uniform(0.05, 0.4))}
        if i % 5 == 1:
            data['vehicle'] = {'rotor_time_constant': float(rng.uniform(0.01, 0.05))}
        if i % 6 == 5:
            data['land_detector'] = {'trigger_time': 0.2}
        if i % 4 == 0 or i % 5 == 3:
            data['noise'] = {'altitude_std': float(rng.uniform(0.0, 0.01)),
                             'vertical_speed_std': float(rng.uniform(0.0, 0.05)), 'seed': i}
        if i % 5 == 2:
            data['thrust_limits'] = [0.0, float(rng.uniform(40.0, 80.0))]
        if faults and i % 4 != 3:
            # Delays within and beyond the 50 ms command_timeout, drops up to 1.0.
            longest = [0.012, 0.012, 0.08][i % 3]
            data['faults'] = {'adaptive_delay': float(fault_rng.uniform(0.0, longest)),
                              'baseline_delay': float(fault_rng.uniform(0.0, longest)),
                              'adaptive_drop': float(fault_rng.choice([0.0, 0.1, 0.5, 1.0])),
                              'seed': 100 + i}
        runs.append(BatchRun(parse_scenario(data), adaptation=bool(i % 7)))
    return runs


def test_twenty_random_draws_equal_the_scalar_simulator():
    runs = random_runs(20, seed=11)
    kinds = [r.scenario.faults for r in runs]
    assert sum(f.adaptive_drop > 0.0 for f in kinds) >= 4
    assert sum(f.adaptive_delay > 0.05 or f.baseline_delay > 0.05 for f in kinds) >= 2
    assert sum(r.scenario.noise is not None for r in runs) >= 4
    assert any(r.scenario.noise is not None and r.scenario.faults.active
               and r.scenario.models.model == 'nonlinear' for r in runs)
    assert sum(r.scenario.models.model == 'nonlinear' for r in runs) == 10
    batch = simulate_batch(runs, record=True)
    for i, run in enumerate(runs):
        scalar = simulate(dataclasses.replace(run.scenario, adaptation=run.adaptation))
        assert np.max(np.abs(scalar.x - batch.x[:, i, :])) <= 1e-9, f'run {i}'
        metrics = scalar_metrics(scalar, run.scenario)
        for name, value in metrics.items():
            assert batch.metrics[name][i] == pytest.approx(value, rel=1e-9, abs=1e-12,
                                                           nan_ok=True), (i, name)


def test_batch_refuses_mixed_rates_and_empty_batches():
    a = random_runs(1, seed=1)[0]
    b = BatchRun(parse_scenario({'duration': 4.0, 'rate_hz': 100.0, 'setpoint': [[0.0, 1.0]],
                                 'mass': [[0.0, 1.5]], 'disturbance': [[0.0, 0.0]]}))
    with pytest.raises(ValueError, match='rate_hz'):
        simulate_batch([a, b])
    with pytest.raises(ValueError, match='at least one'):
        simulate_batch([])


def test_a_diverging_run_is_flagged_and_does_not_spoil_the_others():
    good = random_runs(1, seed=2, duration=2.0)[0]
    # A push of 100 kN up (the largest accepted): beyond DIVERGED_ALTITUDE within the run.
    wild = BatchRun(parse_scenario({'duration': 2.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
                                    'mass': [[0.0, 1.5]], 'disturbance': [[0.0, 1e5]]}))
    alone = simulate_batch([good]).metrics
    both = simulate_batch([good, wild]).metrics
    assert both['diverged'][1] == 1.0
    for name in alone:
        assert both[name][0] == pytest.approx(alone[name][0], rel=1e-12, nan_ok=True)


def test_faults_change_the_batch_runs_as_they_change_simulate():
    # The same draws without faults fly differently: the faults are not ignored.
    with_faults = random_runs(8, seed=5, duration=2.0)
    without = random_runs(8, seed=5, duration=2.0, faults=False)
    a = simulate_batch(with_faults, record=True).x
    b = simulate_batch(without, record=True).x
    for i, run in enumerate(with_faults):
        if run.scenario.faults.active:
            assert np.max(np.abs(a[:, i] - b[:, i])) > 1e-6, f'run {i}'
        else:
            assert np.array_equal(a[:, i], b[:, i]), f'run {i}'


def test_a_run_alone_equals_the_run_in_a_batch():
    # Each run draws its drops from its own seed, whatever the batch around it.
    runs = random_runs(6, seed=9, duration=2.0)
    batch = simulate_batch(runs, record=True).x
    for i in (0, 4):
        alone = simulate_batch([runs[i]], record=True).x
        assert np.array_equal(alone[:, 0], batch[:, i]), f'run {i}'


def test_every_robust_modification_runs_in_the_batch_as_in_simulate(monkeypatch):
    # Leakage (sigma and e), dead-zone and the commanded-input observer: one law for
    # simulate and the batch, so the batch takes whatever robust config the scenario
    # resolves to (here two different ones within one batch).
    import mrac_altitude.core.batch as batch_module
    import mrac_altitude.core.simulation as simulation_module
    from mrac_altitude.core.models import scenario_robust

    def robust(options, design, thrust_limits=None):
        rb = scenario_robust(options, design, thrust_limits)
        if options.model == 'nonlinear':
            return dataclasses.replace(rb, leakage='sigma', leakage_gain=0.5,
                                       observer_input='commanded')
        return dataclasses.replace(rb, leakage='e', leakage_gain=2.0,
                                   dead_zone_noise=(0.002, 0.01))

    monkeypatch.setattr(batch_module, 'scenario_robust', robust)
    monkeypatch.setattr(simulation_module, 'scenario_robust', robust)
    runs = random_runs(8, seed=21, duration=2.0)
    batch = simulate_batch(runs, record=True)
    plain = simulate(dataclasses.replace(runs[1].scenario, adaptation=runs[1].adaptation))
    for i, run in enumerate(runs):
        scalar = simulate(dataclasses.replace(run.scenario, adaptation=run.adaptation))
        assert np.max(np.abs(scalar.x - batch.x[:, i, :])) <= 1e-9, f'run {i}'
    monkeypatch.undo()
    # The modifications acted: without them run 1 flies otherwise.
    changed = simulate(dataclasses.replace(runs[1].scenario, adaptation=runs[1].adaptation))
    assert np.max(np.abs(changed.weights - plain.weights)) > 1e-9
