"""The vectorised batch simulator equals the scalar simulate, run by run."""

import dataclasses

from mrac_altitude.core.batch import BatchRun, scalar_metrics, simulate_batch
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest


def random_runs(count: int, seed: int, duration: float = 4.0) -> list:
    """Draws over mass, disturbance, setpoint, Gamma, model, baseline, filter, noise."""
    rng = np.random.default_rng(seed)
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
        if i % 4 == 0:
            data['noise'] = {'altitude_std': float(rng.uniform(0.0, 0.01)),
                             'vertical_speed_std': float(rng.uniform(0.0, 0.05)), 'seed': i}
        if i % 5 == 2:
            data['thrust_limits'] = [0.0, float(rng.uniform(40.0, 80.0))]
        runs.append(BatchRun(parse_scenario(data), adaptation=bool(i % 7)))
    return runs


def test_twenty_random_draws_equal_the_scalar_simulator():
    runs = random_runs(20, seed=11)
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
    # A push of 1 MN up: beyond DIVERGED_ALTITUDE within the run.
    wild = BatchRun(parse_scenario({'duration': 2.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
                                    'mass': [[0.0, 1.5]], 'disturbance': [[0.0, 1e6]]}))
    alone = simulate_batch([good]).metrics
    both = simulate_batch([good, wild]).metrics
    assert both['diverged'][1] == 1.0
    for name in alone:
        assert both[name][0] == pytest.approx(alone[name][0], rel=1e-12, nan_ok=True)
