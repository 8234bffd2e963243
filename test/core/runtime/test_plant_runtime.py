"""The plant's ROS-free runtime: start-up wait, lockstep and real-time clocking, answer intake."""

from mrac_altitude.core.answers import AnswerRule
from mrac_altitude.core.models import make_scenario_plant, ModelOptions
from mrac_altitude.core.plant import SensorNoise
from mrac_altitude.core.runtime.plant import (Finish, Interval, LOCKSTEP_T0_NS, PlantRuntime,
                                              Sample, scenario_plant, StartWait)
from mrac_altitude.core.scenario import Faults, parse_scenario
from mrac_altitude.core.units import NS_PER_S
import pytest


class Graph:
    """A graph the test sets: matched state subscribers, unmatched topics, a recorder."""

    def __init__(self, have=2, unmatched=(), recorder=False):
        self.have, self.pending, self.recorder = have, list(unmatched), recorder

    def state_subscribers(self):
        return 'state', self.have

    def unmatched(self):
        return self.pending

    def recorder_on_graph(self):
        return self.recorder


class Wall:
    """A wall clock the test moves."""

    def __init__(self):
        self.now = 50.0

    def __call__(self):
        return self.now


def scenario(duration=0.1):
    return parse_scenario({'duration': duration, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
                           'mass': [[0.0, 1.51]], 'disturbance': [[0.0, 0.0]]})


def make_runtime(lockstep=True, graph=None, start_delay=0.0, **kwargs):
    wall = Wall()
    sc = scenario()
    plant = make_scenario_plant(ModelOptions(), sc.mass, sc.disturbance)
    wait = StartWait(graph or Graph(), 2, False, 10.0, start_delay, wall_s=wall)
    runtime = PlantRuntime(plant, SensorNoise(0.0, 0.0, 0), AnswerRule(Faults(), 0.1),
                           sc.rate_hz, lockstep, wait, sc, sc.disturbance, wall_s=wall,
                           **kwargs)
    return runtime, wall


def test_start_wait_names_what_it_waits_for_then_the_start_delay():
    graph = Graph(have=1)
    wait = StartWait(graph, 2, False, 10.0, 0.5, wall_s=Wall())
    assert wait.pending() == ['2 subscribers on state (have 1)']
    graph.have, graph.pending, graph.recorder = 2, [('thrust/total', 1)], True
    assert wait.pending() == ['thrust/total: 1 subscriber(s) on the graph not matched yet',
                              'a recorder to report recorder/ready']
    graph.pending = []
    wait.recorder_ready = True
    assert wait.pending() == [] and not wait.ready()       # start_delay not over
    wait.wall_s.now += 0.5
    assert wait.ready() and wait.ready()
    assert StartWait(Graph(), 2, True, 10.0, 0.0, wall_s=Wall()).pending() == [
        'a recorder (wait_for_recorder: none on the graph yet)']


def test_lockstep_flies_a_sample_once_both_answers_are_in_and_republishes_otherwise():
    runtime, wall = make_runtime(lockstep_retry=0.2)
    (first,) = runtime.watchdog()
    assert isinstance(first, Sample) and first.t_ns == LOCKSTEP_T0_NS and first.clock
    assert first.setpoint == 1.0 and first.truth[0] == 1.51
    runtime.published(first)
    assert runtime.watchdog() == []
    wall.now += 0.3
    (repeat,) = runtime.watchdog()
    assert repeat.t_ns == first.t_ns and repeat.truth is None and repeat.setpoint is None
    assert runtime.tally.counters['lockstep_retries'] == 1
    assert runtime.offer('thrust_baseline', first.t_ns, 15.0) == []
    interval, sample = runtime.offer('thrust_adaptive', first.t_ns, 0.5)
    assert interval == Interval(first.t_ns, 15.5, first.t_ns, interval.source)
    assert sample.t_ns == first.t_ns + NS_PER_S // 250 and runtime.k == 1


def test_answers_for_no_published_sample_are_rejected_with_the_reason():
    runtime, _ = make_runtime()
    (first,) = runtime.watchdog()
    assert runtime.offer('thrust_baseline', first.t_ns + 1000, 15.0) == []
    assert runtime.offer('thrust_adaptive', first.t_ns, 1e12) == []
    assert runtime.tally.counters['rejected_thrust_baseline'] == 1
    assert runtime.tally.counters['rejected_thrust_adaptive'] == 1
    assert 'beyond thrust_answer_limit' in runtime.tally.values['last_rejection']


def test_real_time_waits_for_start_holds_the_first_sample_then_ticks():
    graph = Graph(have=0)
    runtime, _ = make_runtime(lockstep=False, graph=graph)
    assert runtime.tick(5 * NS_PER_S) == []
    graph.have = 2
    (first,) = runtime.tick(5 * NS_PER_S)
    assert first.t_ns == 5 * NS_PER_S and not first.clock
    (held,) = runtime.tick(6 * NS_PER_S)
    assert held.t_ns == first.t_ns and held.truth is None
    assert runtime.offer('thrust_baseline', first.t_ns, 15.0) == []     # real time: no step
    assert runtime.offer('thrust_adaptive', first.t_ns, 0.0) == []
    interval, sample = runtime.tick(7 * NS_PER_S)
    assert interval.thrust_up == 15.0 and sample.t_ns == first.t_ns + runtime.period_ns
    interval, _ = runtime.tick(8 * NS_PER_S)          # no new answer: held
    assert interval.answered_ns == first.t_ns
    assert runtime.tally.counters['late_answers'] == 1
    runtime.report()
    assert runtime.tally.values['mode'] == 'real time' and runtime.tally.values['sample'] == 2


@pytest.mark.parametrize('exit_at_end', [True, False])
def test_the_scenario_ends_with_a_finish_only_when_asked(exit_at_end):
    runtime, _ = make_runtime(exit_at_end=exit_at_end)
    runtime.watchdog()
    runtime.k = runtime.scenario.num_samples - 1
    out = runtime._step()
    if exit_at_end:
        assert out[0].code == 0 and out[0].text.startswith(
            f'scenario finished after {runtime.scenario.num_samples} samples')
    else:
        assert isinstance(out[0], Interval) and isinstance(out[1], Sample)


def test_a_diverged_plant_finishes_with_code_3():
    runtime, _ = make_runtime()
    runtime.watchdog()
    runtime.plant.x[0] = float('nan')
    interval, end = runtime._step()
    assert end == Finish(3, 'plant state diverged; stopping')


def test_scenario_plant_without_a_scenario_takes_the_parameters():
    rate, plant, disturbance, model = scenario_plant(None, 100.0, 2.0, (0.0, 50.0), 1.0, 4)
    assert (rate, model, plant.mass(0.0), disturbance(3.0)) == (100.0, 'linear', 2.0, 0.0)
    with pytest.raises(ValueError, match='thrust_min must be below thrust_max, got 5 >= 5'):
        scenario_plant(None, 100.0, 2.0, (5.0, 5.0), 0.0, 4)
    assert scenario_plant(scenario(), 100.0, 2.0, (0.0, 50.0), 0.0, 4).rate_hz == 250.0
