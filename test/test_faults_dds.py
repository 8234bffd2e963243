"""
Faults over DDS in real time, with the recorder: CPU hog, augmenter kill, link cut.

Each test flies the thesis scenario (cut short after the push; the full flight
is bench/faults_dds.py) and compares against a run with adaptation off made in
the same test under the same conditions, since other work loads the machine.
"""

from fault_flights import (answered_between, augmenter_diagnostics, baseline_envelope, Flight,
                           Hog, largest_thrust_step, NETNS_ENV, peak_deviation, PUSH_AT,
                           scenario, VethPair)
import numpy as np
import pytest
from ros_harness import new_domain, stop_processes

pytestmark = [pytest.mark.dds, pytest.mark.slow]

FLIGHT_TIMEOUT = 60.0
KILL_AT, RESTART_AT = 8.0, 12.0
CUT_AT, CUT_FOR = 9.0, 2.0
JUMP_LIMIT = 2.0
"""Largest step (N) of the applied thrust between two samples when u_a re-engages."""
FROM_HOVER = ('-p', 'initial_altitude:=1.0')
"""Kill and link-cut flights start at the setpoint: the 1 m climb from the ground, late
answers and the plant's 0 N floor can wind the baseline's integrator up at the start of
a real-time flight, a fault of its own that these two tests are not about."""


def fly(flight: Flight, scenario_path: str, augmenter_args=(), during=None,
        plant_args=(), reference: bool = False) -> dict:
    """
    Fly one flight (``during(flight)`` runs while it flies); return the bag's columns.

    A ``reference`` flight (adaptation off) that cannot finish skips the test: the
    machine is then too loaded for the baseline itself, and there is nothing to
    compare against.
    """
    try:
        flight.start_loop(scenario_path, augmenter_args, plant_args)
        if during is not None:
            during(flight)
        code = flight.finish(FLIGHT_TIMEOUT)
    finally:
        stop_processes(flight.everything)
    if reference and code != 0:
        pytest.skip(f'the baseline alone did not finish the flight here (plant exit {code}): '
                    'the machine is too loaded for a real-time comparison')
    assert code == 0, f'plant exit {code}\n' + flight.log('plant')[-3000:]
    cols = flight.columns()
    assert np.all(np.isfinite(cols['altitude']))
    return cols


def report(name: str, **numbers) -> None:
    """Print the measured numbers (pytest -s shows them; the docs quote them)."""
    print(f'\n{name}: ' + ', '.join(f'{k} {v:.4g}' for k, v in numbers.items()))


def test_cpu_hog_no_divergence_and_no_worse_than_the_baseline(tmp_path):
    path = scenario(tmp_path, 13.0)
    peak, flown = {}, {}
    with Hog():
        for label, enabled in (('off', 'false'), ('on', 'true')):
            flight = Flight(tmp_path, new_domain(), f'hog_{label}')
            cols = fly(flight, path, ['-p', f'adaptation_enabled:={enabled}'],
                       reference=label == 'off')
            peak[label], flown[label] = peak_deviation(cols, PUSH_AT), (flight, cols)
            assert cols['t'][-1] > 12.9         # flew the whole scenario
    # The baseline alone "under the same load": the larger of its own flight's peak and
    # the offline baseline's with answers as late as the adaptive flight's were.
    envelope = baseline_envelope(flown['off'][1], flown['on'][0].bag, path, PUSH_AT)
    report('CPU hog peak deviation (m)', baseline_alone=peak['off'], adaptive=peak['on'],
           baseline_at_the_adaptive_flights_lateness=envelope)
    assert peak['off'] < 0.5                      # the baseline itself kept flying
    assert peak['on'] <= 1.10 * envelope


def reengaged_after(cols: dict, t0: float) -> float:
    """Return the first flight time after ``t0`` where u_a moved again (inf if never)."""
    sel = np.flatnonzero(cols['t'] >= t0)
    u_a = cols['thrust_adaptive'][sel]
    moved = np.flatnonzero(np.abs(np.diff(u_a)) > 1e-9)
    return float(cols['t'][sel[moved[0] + 1]]) if moved.size else np.inf


def check_interruption(base: dict, faulted: dict, flight: Flight, t_lost: float,
                       t_back: float, name: str, scenario_path: str) -> None:
    """Within the baseline's envelope while u_a is away; bumpless when it returns."""
    envelope = baseline_envelope(base, flight.bag, scenario_path, t_lost, t_back, 1.0)
    whole = baseline_envelope(base, flight.bag, scenario_path, PUSH_AT, initial_altitude=1.0)
    during = peak_deviation(faulted, t_lost, t_back)
    jump = largest_thrust_step(faulted, t_back)
    jump_base = largest_thrust_step(base, t_back)
    t_re = reengaged_after(faulted, t_back)
    diags = augmenter_diagnostics(flight.bag)
    authority = max([float(d.get('authority', 0.0)) for d in diags[-4:]] or [0.0])
    report(name, baseline_alone_peak=peak_deviation(base, t_lost, t_back),
           baseline_envelope=envelope, interrupted_peak=during,
           whole_flight_peak=peak_deviation(faulted, PUSH_AT), thrust_step_after_return=jump,
           baseline_thrust_step=jump_base, u_a_moved_at=t_re, final_authority=authority)
    assert during <= 1.10 * envelope + 0.005
    assert peak_deviation(faulted, PUSH_AT) <= 1.10 * whole + 0.005
    assert answered_between(flight.bag, t_back + 1.0) > 100, 'the augmenter did not answer again'
    # u_a re-engages only when the guard has seen timing within the delay margin for
    # guard_resume_after: on a loaded machine it may stay out, which is the guard's job;
    # whichever it does, the applied thrust moves by at most JUMP_LIMIT per sample.
    assert jump <= JUMP_LIMIT


def test_augmenter_kill_and_restart(tmp_path):
    # 13 s after the restart: beside a busy core the restarted process took 5.5 s to be
    # ready, and a 20 s flight left it 1.6 s of samples to answer.
    path = scenario(tmp_path, 25.0)
    weights = tmp_path / 'weights.json'
    args = ['-p', f'weights_file:={weights}', '-p', 'weights_save_period:=0.5']
    base = fly(Flight(tmp_path, new_domain(), 'kill_base'), path,
               ['-p', 'adaptation_enabled:=false'], plant_args=FROM_HOVER, reference=True)

    def kill_and_restart(flight):
        assert flight.wait_flight_time(KILL_AT, FLIGHT_TIMEOUT), flight.log('plant')[-2000:]
        flight.kill('augmenter')
        assert weights.exists(), 'no weights saved before the kill'
        assert flight.wait_flight_time(RESTART_AT, FLIGHT_TIMEOUT)
        flight.start_augmenter(*args)

    flight = Flight(tmp_path, new_domain(), 'kill')
    killed = fly(flight, path, args, kill_and_restart, FROM_HOVER)
    assert 'warm start from' in flight.log('augmenter'), flight.log('augmenter')[-2000:]
    check_interruption(base, killed, flight, KILL_AT, RESTART_AT, 'kill and restart', path)


reason = VethPair.available()


@pytest.mark.skipif(reason is not None, reason=f'link cut needs network namespaces: {reason}')
def test_link_cut_between_the_plant_and_the_augmenter(tmp_path):
    path = scenario(tmp_path, 15.0)         # 4 s after the link is back
    pair = VethPair(str(new_domain()))
    pair.create()
    try:
        netns = {name: pair.ns[0] for name in ('recorder', 'watch', 'plant', 'baseline')}
        netns['augmenter'] = pair.ns[1]
        base = fly(Flight(tmp_path, new_domain(), 'cut_base', netns, dict(NETNS_ENV)), path,
                   ['-p', 'adaptation_enabled:=false'], plant_args=FROM_HOVER, reference=True)

        def cut(flight):
            assert flight.wait_flight_time(CUT_AT, FLIGHT_TIMEOUT), flight.log('plant')[-2000:]
            pair.down()
            assert flight.wait_flight_time(CUT_AT + CUT_FOR, FLIGHT_TIMEOUT)
            pair.up()

        flight = Flight(tmp_path, new_domain(), 'cut', netns, dict(NETNS_ENV))
        cut_cols = fly(flight, path, (), cut, FROM_HOVER)
        # the augmenter's answers crossed the veth pair before the cut
        assert answered_between(flight.bag, 1.0, CUT_AT) > 50
    finally:
        pair.delete()
    check_interruption(base, cut_cols, flight, CUT_AT, CUT_AT + CUT_FOR, 'link cut', path)
