"""
Integration: plant, baseline and augmenter as separate processes over real DDS.

Each test has its own ROS_DOMAIN_ID, LOCALHOST discovery, bounded waits, and
ends every process it started by pid.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.frames import ned_to_force_up, ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario, parse_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.units import NS_PER_S, ns_to_seconds
from mrac_altitude.core.vehicle import ground_effect_ratio
from mrac_altitude.nodes.plant import scenario_key_notes
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import published_samples, write
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool

pytestmark = pytest.mark.dds

HOLD_SCENARIO = """\
duration: 600.0
rate_hz: {rate}
reference_model: thesis
setpoint: [[0.0, {alt}]]
mass: [[0.0, 1.60]]
disturbance: [[0.0, -5.0]]
"""

LOCKSTEP_SCENARIO = """\
duration: 4.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0], [2.0, 1.0], [2.0, 1.5]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [3.0, 0.0], [3.0, -50.0]]
thrust_effectiveness: [[0.0, 1.0], [2.5, 1.0], [4.0, 0.9]]    # a battery sag
"""

NONLINEAR_SCENARIO = """\
duration: 3.0
rate_hz: 250.0
reference_model: thesis
model: nonlinear
land_detector: false
setpoint: [[0.0, 1.0], [2.0, 1.0], [2.0, 1.5]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [2.5, 0.0], [2.5, -20.0]]
thrust_effectiveness: [[0.0, 1.0], [1.0, 1.0], [3.0, 0.85]]   # a battery sag
"""
"""Take-off from the ground into the rotors' limit, a mass ramp, a setpoint step, a push."""

FAULTS = """\
thrust_limits: [0.0, 70.0]
noise: {altitude_std: 0.001, vertical_speed_std: 0.005, seed: 5}
faults: {adaptive_delay: 0.004, baseline_delay: 0.004, adaptive_drop: 0.2, seed: 3}
"""


def rotor_limits(vehicle) -> list:
    """Parameters telling a controller node the nonlinear vehicle's thrust range."""
    return ['-p', f'thrust_min:={vehicle.thrust_min_up!r}',
            '-p', f'thrust_max:={vehicle.thrust_max_up!r}']


def start_loop(procs, scenario: str, *, ns: str = '', extra_plant=(), extra_aug=()):
    remap = ['-r', f'__ns:={ns}'] if ns else []
    procs.start('plant', '-p', f'scenario:={scenario}', *remap, *extra_plant,
                name=f'plant{ns.replace("/", "_")}')
    sim = [a for a in extra_aug if 'use_sim_time' in a]
    procs.start('baseline', *remap, *(['-p', sim[0]] if sim else []),
                name=f'baseline{ns.replace("/", "_")}')
    procs.start('augmenter', *remap, *extra_aug, name=f'augmenter{ns.replace("/", "_")}')


SERVICE_TIMEOUT_S = 30.0
"""A parameter service call beside a real-time loop on a loaded machine may take this long (s)."""
SWITCH_MARGIN_NS = 500_000_000
"""Bound (ns) on how far the plant's stamps may run ahead of wall time (its first tick's lag)."""


def u_a_after(messages: list, t_ns: int) -> list:
    """Return (stamp ns, u_a N) of the messages stamped after ``t_ns``, in stamp order."""
    by_stamp = {msgs.stamp_to_ns(m.header.stamp): m.wrench.force.z for m in messages}
    return [(t, by_stamp[t]) for t in sorted(by_stamp) if t > t_ns]


def from_first(samples: list, switched) -> list:
    """Return the samples from the first one whose u_a satisfies ``switched`` on."""
    k = next((i for i, (_, v) in enumerate(samples) if switched(v)), len(samples))
    return samples[k:]


def newest_stamp(messages: list) -> int:
    """Return the newest stamp (ns) among the messages received so far."""
    return max(msgs.stamp_to_ns(m.header.stamp) for m in messages)


def test_loop_reaches_setpoint_and_adaptation_switches_at_runtime(loop):
    procs, probe, tmp = loop
    # Real time in Python on a shared 2-core machine adds samples of delay; the thesis's
    # Gamma = 1e4 I tolerates one sample at 250 Hz, 3e2 I six (docs/METHOD.md), so this
    # test flies 3e2 I: it checks the loop and the switch, not the tuning, at 100 Hz
    # (at 250 Hz a loaded machine left the augmenter too far behind the plant to answer
    # a parameter request within 30 s), and transition_time 0 keeps the instant
    # switch.  Nor the timing guard (test_faults_dds.py tests it): under load the
    # augmenter answers late, and the guard then holds u_a at 0 (answers the plant
    # counted as never applied trip it; a stall longer than state_timeout cuts it),
    # once for 100 samples after the switch.  Here it is kept out of the way: a delay
    # margin of 10 s, 1000 late answers of the last 1000 to trip, a 2 s stall to cut.
    start_loop(procs, write(tmp, 's.yaml', HOLD_SCENARIO.format(rate=100.0, alt=1.0)),
               extra_plant=['-p', 'initial_altitude:=0.8', '-p', 'wait_subscribers:=3'],
               extra_aug=['-p', 'gamma:=[300.0, 300.0, 300.0, 300.0, 300.0]',
                          '-p', 'delay_margin:=10.0', '-p', 'guard_resume_after:=0.0',
                          '-p', 'guard_trip_count:=1000', '-p', 'guard_window:=1000',
                          '-p', 'state_timeout:=2.0', '-p', 'transition_time:=0.0'])
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
    enabled = probe.record(Bool, topics.ADAPTATION_ENABLED, qos.LATCHED_QOS)
    assert probe.spin_until(lambda: len(adaptive) > 50, 20.0), procs.log('augmenter')
    # The loop climbs to 1 m and holds it through the mass change and the push.
    assert probe.spin_until(
        lambda: len(states) > 1100 and abs(states[-1].pose.pose.position.z - 1.0) < 0.01,
        60.0), f'altitude {states[-1].pose.pose.position.z if states else None}'
    assert enabled and enabled[-1].data is True
    assert all(math.isfinite(m.wrench.force.z) for m in adaptive)
    assert any(abs(m.wrench.force.z) > 1.0 for m in adaptive[-100:])

    # Judged by stamps, not by how many messages the probe had (it may lag the loop
    # by hundreds of samples): the augmenter took the switch before it answered the
    # request, so the first sample it answered after the switch is stamped at most
    # one period after what the plant had published by then, which is no later than
    # the wall time of the answer (plus SWITCH_MARGIN_NS).
    before = newest_stamp(adaptive)
    results = probe.set_parameters('/augmenter', {'adaptation_enabled': False},
                                   timeout=SERVICE_TIMEOUT_S)
    assert results[0].successful, results[0].reason
    t_off = probe.node.get_clock().now().nanoseconds + SWITCH_MARGIN_NS

    def off() -> list:
        return from_first(u_a_after(adaptive, before), lambda v: v == 0.0)
    assert probe.spin_until(lambda: len(off()) >= 100, 60.0), procs.log('augmenter')
    assert off()[0][0] <= t_off, 'the switch took effect late'
    assert all(v == 0.0 for _, v in off()), off()       # exactly zero from the switch on
    assert probe.spin_until(lambda: enabled[-1].data is False, 5.0)

    before = newest_stamp(adaptive)
    results = probe.set_parameters('/augmenter', {'adaptation_enabled': True},
                                   timeout=SERVICE_TIMEOUT_S)
    assert results[0].successful
    t_on = probe.node.get_clock().now().nanoseconds + SWITCH_MARGIN_NS

    def on() -> list:
        return from_first(u_a_after(adaptive, before), lambda v: v != 0.0)
    assert probe.spin_until(lambda: len(on()) >= 100, 60.0), procs.log('augmenter')
    # Engaged at once (the frozen weights' u_a), and it stays engaged.
    assert on()[0][0] <= t_on, 'adaptation re-engaged late'
    assert sum(v != 0.0 for _, v in on()) >= 0.9 * len(on()), on()
    assert probe.get_parameters('/augmenter', ['adaptation_enabled'],
                                timeout=SERVICE_TIMEOUT_S) == [True]
    assert abs(states[-1].pose.pose.position.z - 1.0) < 0.1


def test_invalid_gains_are_refused_with_a_reason_and_nothing_changes(loop):
    procs, probe, tmp = loop
    procs.start('augmenter')
    procs.start('baseline')
    bad_l = [-100.0, 0.0, 0.0, 0.0]      # Ar - L C not Hurwitz
    res = probe.set_parameters('/augmenter', {'observer_gain': bad_l})
    assert not res[0].successful and 'Hurwitz' in res[0].reason
    assert probe.get_parameters('/augmenter', ['observer_gain']) == [[40.0, -40.0, 1.0, 146.0]]
    res = probe.set_parameters('/augmenter', {'gamma': [1.0, 2.0]})
    assert not res[0].successful and 'gamma' in res[0].reason
    res = probe.set_parameters('/augmenter', {'nominal_mass': -1.0})     # out of range
    assert not res[0].successful
    res = probe.set_parameters('/augmenter', {'adaptation_enabled': 'yes'})  # wrong type
    assert not res[0].successful
    res = probe.set_parameters('/baseline', {'poles': [-5.0, -5.0, -5.0]})
    assert not res[0].successful and 'distinct' in res[0].reason
    assert probe.get_parameters('/baseline', ['poles']) == [[-5.0, -10.0, -20.0]]
    # A valid change is taken.
    res = probe.set_parameters('/augmenter', {'observer_design': 'poles',
                                              'observer_poles': [-40.0, -160.0]})
    assert res[0].successful and res[1].successful
    res = probe.set_parameters('/augmenter', {'initial_weights': [1.0] * 5})   # read-only
    assert not res[0].successful


@pytest.mark.parametrize('layout, executor', [
    ('separate', 'events'), ('separate', 'single'), ('composed', 'events')])
def test_lockstep_reproduces_the_offline_simulator(loop, layout, executor):
    # Both executors and both layouts (one process per node, or the composed loop)
    # must give the offline simulator's altitude to 1e-6 m at every sample.
    procs, probe, tmp = loop
    scenario = write(tmp, 'ls.yaml', LOCKSTEP_SCENARIO)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    exe = ('--executor', executor)
    if layout == 'composed':
        procs.start('loop', '-p', 'wait_subscribers:=3', '-p', 'start_delay:=1.0',
                    name='plant',
                    args=exe + ('--lockstep', '--exit-at-end', '--scenario', scenario))
    else:
        procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                    '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                    '-p', 'start_delay:=1.0', name='plant', args=exe)   # the probe matches
        procs.start('baseline', '-p', 'use_sim_time:=true', args=exe)
        procs.start('augmenter', '-p', 'use_sim_time:=true', args=exe)
    offline = simulate(load_scenario(scenario))
    n = len(offline.t)
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 60.0), \
        procs.log('plant')
    probe.drain(states, n)
    by_stamp = {}
    for m in states:
        by_stamp[msgs.stamp_to_ns(m.header.stamp)] = m.pose.pose.position.z
    stamps = sorted(by_stamp)
    assert len(stamps) == n, f'{len(stamps)} samples, offline {n}'
    altitude = np.array([by_stamp[s] for s in stamps])
    expected = ned_z_to_altitude(offline.x[:, 0])
    assert np.max(np.abs(altitude - expected)) < 1e-6
    assert np.isclose(ns_to_seconds(stamps[1] - stamps[0]), 0.004)
    assert procs.procs[0].returncode == 0, procs.log('plant')
    assert 'Exception in' not in procs.log('plant')     # a clean end, not a failed callback


def test_lockstep_flies_the_nonlinear_vehicle_as_the_offline_simulator(loop):
    # model: nonlinear over DDS: the plant node flies core.vehicle (rotor lag, k omega^2
    # within the rotors' limits, ground contact and effect, drag) with the simulator's
    # plant_step; the baseline gets the rotors' range for its anti-windup, as offline.
    procs, probe, tmp = loop
    scenario = write(tmp, 'nl.yaml', NONLINEAR_SCENARIO)
    vehicle = load_scenario(scenario).models.vehicle
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, topics.THRUST_TOTAL, qos.LOOP_QOS)
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                '-p', 'start_delay:=1.0', name='plant')
    procs.start('baseline', '-p', 'use_sim_time:=true', '-p', 'thrust_limits_enabled:=true',
                *rotor_limits(vehicle))
    procs.start('augmenter', '-p', 'use_sim_time:=true', *rotor_limits(vehicle))
    offline = simulate(load_scenario(scenario))
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 60.0), \
        procs.log('plant')
    probe.drain(states, len(offline.t))
    assert procs.procs[0].returncode == 0, procs.log('plant')
    log = procs.log('plant')
    assert 'model nonlinear' in log and 'thrust_limits_enabled:=true' in log, log
    by_stamp = {msgs.stamp_to_ns(m.header.stamp): m for m in states}
    stamps = sorted(by_stamp)
    assert len(stamps) == len(offline.t), f'{len(stamps)} samples, offline {len(offline.t)}'
    assert np.isclose(ns_to_seconds(stamps[1] - stamps[0]), 0.004)
    # Landed at altitude 0, at rest, in ENU; then the offline flight sample for sample.
    first = by_stamp[stamps[0]]
    assert first.pose.pose.position.z == 0.0 and first.twist.twist.linear.z == 0.0
    altitude = np.array([by_stamp[t].pose.pose.position.z for t in stamps])
    speed = np.array([by_stamp[t].twist.twist.linear.z for t in stamps])
    assert np.max(np.abs(altitude - ned_z_to_altitude(offline.x[:, 0]))) < 1e-6
    assert np.max(np.abs(speed + offline.x[:, 1])) < 1e-6
    assert altitude.max() > 1.2                                  # it flew
    total = {msgs.stamp_to_ns(m.header.stamp): m.wrench.force.z for m in totals}
    assert sorted(total) == stamps[:-1]
    np.testing.assert_allclose([total[t] for t in stamps[:-1]],
                               -offline.thrust_applied[:-1], atol=1e-6)
    # the augmenter, told the rotors' range, asks at most 1 N beyond it; what the rotors
    # delivered (thrust/total) lags what they were asked
    asked = -(offline.thrust_baseline + offline.thrust_adaptive)
    assert vehicle.thrust_max_up <= asked.max() <= vehicle.thrust_max_up + 1.0 + 1e-9
    assert max(total.values()) < asked.max() - 1.0


def test_real_time_plant_flies_the_nonlinear_vehicle(loop):
    # The same scenario in real time: landed at 0, takes off, the rotors' limit holds,
    # the plant reports its model and rotor speed (how close it flies to offline depends
    # on the machine's latency; Gamma 3e2 I as in the other real-time tests).
    procs, probe, tmp = loop
    scenario = write(tmp, 'nl_rt.yaml', NONLINEAR_SCENARIO)
    vehicle = load_scenario(scenario).models.vehicle
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, topics.THRUST_TOTAL, qos.LOOP_QOS)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'wait_subscribers:=3',
                '-p', 'exit_at_end:=true', '-p', 'start_delay:=1.0',
                '-p', 'diagnostics_period:=0.2', name='plant')
    procs.start('baseline', '-p', 'thrust_limits_enabled:=true', *rotor_limits(vehicle))
    procs.start('augmenter', '-p', 'gamma:=[300.0, 300.0, 300.0, 300.0, 300.0]',
                *rotor_limits(vehicle))
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 60.0), \
        procs.log('plant')
    probe.drain(states, published_samples(procs.log('plant')))
    assert procs.procs[0].returncode == 0, procs.log('plant')
    assert states, procs.log('plant')
    first = min(states, key=lambda m: msgs.stamp_to_ns(m.header.stamp))
    assert first.pose.pose.position.z == 0.0 and first.twist.twist.linear.z == 0.0
    altitude = [m.pose.pose.position.z for m in states]
    assert all(math.isfinite(a) and a >= 0.0 for a in altitude)
    assert max(altitude) > 0.8, max(altitude)
    # delivered thrust: within the rotors' range, ground effect included (largest landed)
    most = vehicle.thrust_max_up * ground_effect_ratio(0.0, vehicle)
    assert max(m.wrench.force.z for m in totals) <= most
    reports = [{kv.key: kv.value for kv in st.values} for d in diagnostics
               for st in d.status if st.name.endswith('plant')]
    assert reports and all(r['model'] == 'nonlinear' for r in reports)
    rotor = [float(r['rotor_speed_rad_s']) for r in reports]
    assert min(rotor) >= vehicle.rotor_speed_min and max(rotor) > 300.0, rotor


def test_lockstep_with_faults_and_a_rogue_answer_reproduces_the_offline_simulator(loop):
    # Delay, drops, noise and a thrust limit from the scenario act exactly as offline;
    # a rogue's future-stamped answers are counted and ignored, and never stall lockstep.
    # Adaptation off (u_a = 0 answers, still dropped and paired): the exact replay with
    # it on also needs the augmenter node to feed its observer from thrust/total.
    procs, probe, tmp = loop
    scenario = write(tmp, 'faults.yaml', LOCKSTEP_SCENARIO + FAULTS + 'adaptation: false\n')
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, topics.THRUST_TOTAL, qos.LOOP_QOS)
    applied = probe.record(TimeReference, topics.PLANT_APPLIED_ANSWER, qos.LOOP_QOS)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    rogue = {name: probe.node.create_publisher(WrenchStamped, name, qos.LOOP_QOS)
             for name in (topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE)}
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                '-p', 'diagnostics_period:=0.2', name='plant')
    procs.start('baseline', '-p', 'use_sim_time:=true')
    procs.start('augmenter', '-p', 'use_sim_time:=true', '-p', 'adaptation_enabled:=false')
    offline = simulate(load_scenario(scenario))
    assert probe.spin_until(lambda: len(states) > 10, 60.0), procs.log('plant')
    for pub in rogue.values():
        pub.publish(msgs.make_force(2_147_483_647 * NS_PER_S, 500.0, topics.BODY_FRAME))
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 60.0), \
        procs.log('plant')
    probe.drain(states, len(offline.t))
    assert procs.procs[0].returncode == 0, procs.log('plant')
    by_stamp = {msgs.stamp_to_ns(m.header.stamp): m.pose.pose.position.z for m in states}
    stamps = sorted(by_stamp)
    assert len(stamps) == len(offline.t)
    altitude = np.array([by_stamp[t] for t in stamps])     # measured, with the noise
    assert np.max(np.abs(altitude - ned_z_to_altitude(offline.x_measured[:, 0]))) < 1e-6
    assert np.max(np.abs(offline.x_measured[:, 0] - offline.x[:, 0])) > 1e-3
    # thrust/total is stamped with the start of its interval: the offline applied thrust.
    total = {msgs.stamp_to_ns(m.header.stamp): m.wrench.force.z for m in totals}
    assert sorted(total) == stamps[:-1]
    np.testing.assert_allclose([total[t] for t in stamps[:-1]],
                               -offline.thrust_applied[:-1], atol=1e-6)
    assert max(total.values()) == 70.0
    # plant/applied_answer says which sample's answers were applied: the lag offline.
    lag = {msgs.stamp_to_ns(m.header.stamp): msgs.stamp_to_ns(m.time_ref) for m in applied}
    np.testing.assert_allclose([1e-9 * (t - lag[t]) for t in stamps[:-1]],
                               offline.answer_lag[:-1], atol=1e-9)
    sources = {m.source for m in applied}
    assert sources <= {'pair', 'baseline'} and 'pair' in sources
    values = {kv.key: kv.value for d in diagnostics for s in d.status
              if s.name.endswith('plant') for kv in s.values}
    assert int(values['rejected_thrust_baseline']) >= 1
    # (the last report may precede the last samples)
    assert 0 < int(values['answers_adaptive_dropped']) <= offline.counts['adaptive_dropped']


def test_real_time_plant_applies_the_scenario_faults(loop):
    # Real time: every applied answer is at least the injected 8 ms old, and the drops
    # are counted (how well it flies then depends on the machine's own latency).
    procs, probe, tmp = loop
    faults = 'faults: {adaptive_delay: 0.008, baseline_delay: 0.008, adaptive_drop: 0.5}\n'
    start_loop(procs, write(tmp, 'rt.yaml', HOLD_SCENARIO.format(rate=250.0, alt=1.0) + faults),
               extra_plant=['-p', 'initial_altitude:=1.0', '-p', 'wait_subscribers:=3',
                            '-p', 'diagnostics_period:=0.2'],
               extra_aug=['-p', 'gamma:=[300.0, 300.0, 300.0, 300.0, 300.0]'])
    applied = probe.record(TimeReference, topics.PLANT_APPLIED_ANSWER, qos.LOOP_QOS)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    assert probe.spin_until(lambda: len(applied) > 500, 30.0), procs.log('plant')
    lags = [msgs.stamp_to_ns(m.header.stamp) - msgs.stamp_to_ns(m.time_ref)
            for m in applied[20:] if m.source != 'none']
    assert lags and min(lags) >= 8_000_000, min(lags)
    assert all(math.isfinite(m.pose.pose.position.z) for m in states)
    assert probe.spin_until(lambda: any(
        kv.key == 'answers_adaptive_dropped' and int(kv.value) > 100
        for d in diagnostics for st in d.status for kv in st.values), 10.0)


@pytest.mark.parametrize('extra, params, named', [
    ('faults: {adaptive_drop: 1.5}\n', (), 'faults.adaptive_drop'),
    # The nonlinear vehicle starts landed: another initial altitude is not ignored.
    ('model: nonlinear\nland_detector: false\n', ('-p', 'initial_altitude:=0.5'),
     'initial_altitude: 0.5 m cannot be flown with model: nonlinear'),
])
def test_plant_refuses_a_bad_scenario_key_with_exit_2(loop, extra, params, named):
    procs, probe, tmp = loop
    bad = write(tmp, 'bad.yaml', LOCKSTEP_SCENARIO + extra)
    procs.start('plant', '-p', f'scenario:={bad}', *params, name='plant')
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 30.0)
    assert procs.procs[0].returncode == 2, procs.log('plant')
    assert named in procs.log('plant')


@pytest.mark.parametrize('keys, refused, noted', [
    ({}, [], []),
    ({'state_filter': {}}, [], ['estimator']),
    ({'state_filter': False, 'land_detector': False}, [], []),
    ({'reference_model': 'nominal'}, [], []),
    ({'reference_model': 'thesis'}, [], ['reference_model:=thesis']),
    ({'land_detector': True}, [], ['land_detector.enabled:=true']),
    ({'baseline': 'cascade'}, [], ['controller:=cascade']),
    ({'adaptation': False, 'gamma': [1.0, 2.0, 3.0, 4.0, 5.0]}, [],
     ['adaptation_enabled:=false', 'gamma:=[1.0, 2.0, 3.0, 4.0, 5.0]']),
    ({'model': 'nonlinear'}, [], ['land_detector.enabled:=true', 'thrust_min:=0.6']),
    ({'thrust_limits': [0.0, 50.0]}, [], ['thrust_min:=0.0 thrust_max:=50.0']),
    ({'model': 'nonlinear', 'land_detector': False, 'thrust_limits': [0.0, 50.0]}, [],
     ['thrust_limits_enabled:=true thrust_min:=0.6 thrust_max:=79.35',
      'thrust_limits [0.0, 50.0] not applied']),
    ({'model': 'rotorpy', 'mass': [[0.0, 0.5]], 'reference_model': 'thesis',
      'design': {'nominal_mass': 0.5, 'k1': [20.0, 7.0], 'max_disturbance': 10.0}}, [],
     ['reference_model:=thesis', 'nominal_mass:=0.5 "k1:=[20.0, 7.0]"',
      'thrust_min:=0.0 thrust_max:=50.13']),
])
def test_scenario_keys_the_plant_does_not_fly_are_refused_or_logged(keys, refused, noted):
    # No ROS here: which keys refuse the scenario (no node flies them) and which are noted.
    refusals, notes = scenario_key_notes(parse_scenario(
        {'duration': 1.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]], 'mass': [[0.0, 1.51]],
         'disturbance': [[0.0, 0.0]], **keys}))
    assert [r.split(' (')[0] for r in refusals] == refused
    assert len(notes) == len(noted) and all(n in note for n, note in zip(noted, notes))


def test_namespaced_loop_runs_beside_the_default_one(loop):
    # Two lockstep loops on one graph, different setpoints: each must reproduce its
    # own offline run exactly, which no cross-talk would survive.
    procs, probe, tmp = loop
    files = {'': write(tmp, 'a.yaml', LOCKSTEP_SCENARIO),
             '/uav1': write(tmp, 'b.yaml', LOCKSTEP_SCENARIO.replace('1.5]]', '2.5]]'))}
    states = {ns: probe.record(Odometry, f'{ns}/state', qos.LOOP_QOS) for ns in files}
    adaptive = {ns: probe.record(WrenchStamped, f'{ns}/thrust/adaptive', qos.LOOP_QOS)
                for ns in files}
    # Two lockstep simulators are two clocks: the second loop's /clock is remapped into
    # its namespace (for its plant and its controllers' time source), as a user would.
    remaps = {ns: (['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock'] if ns else [])
              for ns in files}
    for ns in files:
        label, remap = ns.replace('/', '_'), remaps[ns]
        procs.start('baseline', *remap, '-p', 'use_sim_time:=true', name=f'baseline{label}')
        procs.start('augmenter', *remap, '-p', 'use_sim_time:=true',
                    name=f'augmenter{label}')
    # The probe must hear every sample and answer from the first on: it sees both
    # augmenters before any plant starts, and each plant gives the probe's readers a
    # second after its subscribers are there (KEEP_LAST 10 would not cover a late match).
    assert probe.spin_until(lambda: all(
        probe.node.count_publishers(f'{ns}/thrust/adaptive') >= 1 for ns in files), 30.0)
    plants = [procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                          '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                          '-p', 'start_delay:=1.0', *remaps[ns],
                          name=f'plant{ns.replace("/", "_")}')
              for ns, scenario in files.items()]
    assert probe.spin_until(lambda: all(p.poll() is not None for p in plants), 90.0)
    for ns, scenario in files.items():
        run = simulate(load_scenario(scenario))
        probe.drain(states[ns], len(run.t))
        offline = ned_z_to_altitude(run.x[:, 0])
        by_stamp = {msgs.stamp_to_ns(m.header.stamp): m.pose.pose.position.z
                    for m in states[ns]}
        altitude = np.array([by_stamp[t] for t in sorted(by_stamp)])
        assert altitude.shape == offline.shape, ns
        assert np.max(np.abs(altitude - offline)) < 1e-6, ns
        # Every sample of this loop was answered by its own augmenter, with the offline u_a.
        answers = {msgs.stamp_to_ns(m.header.stamp): m.wrench.force.z for m in adaptive[ns]}
        assert sorted(answers) == sorted(by_stamp), f'{ns}: {len(answers)} answers'
        u_a = np.array([answers[t] for t in sorted(answers)])
        assert np.max(np.abs(u_a - ned_to_force_up(run.thrust_adaptive))) < 1e-6, ns
    assert abs(states['/uav1'][-1].pose.pose.position.z - 2.5) < 0.05
    assert abs(states[''][-1].pose.pose.position.z - 1.5) < 0.05


def test_nan_on_state_never_reaches_a_thrust_topic(loop):
    procs, probe, tmp = loop
    procs.start('baseline')
    procs.start('augmenter')
    pub = probe.node.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
    base = probe.record(WrenchStamped, topics.THRUST_BASELINE, qos.LOOP_QOS)
    adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 2, 20.0)
    probe.spin_for(1.0)
    t0 = probe.node.get_clock().now().nanoseconds
    sent_good = []
    bad = {3: (math.nan, 0.0), 5: (0.0, math.inf), 7: (-math.inf, math.nan)}
    for k in range(12):
        t_ns = t0 + k * 4_000_000
        alt, speed = bad.get(k, (0.01 * k, 0.0))
        msg = msgs.make_state(t_ns, alt, speed)
        if k == 9:
            msg.header.frame_id = 'map'      # wrong frame: rejected too
        else:
            sent_good.extend([] if k in bad else [t_ns])
        pub.publish(msg)
        probe.spin_for(0.05)
    stale = msgs.make_state(t0 + 2 * 4_000_000 - 1, 0.0, 0.0)     # out of order
    pub.publish(stale)
    assert probe.spin_until(lambda: len(adaptive) >= len(sent_good), 10.0), \
        procs.log('augmenter')
    probe.spin_for(0.5)
    for store in (base, adaptive):
        assert all(math.isfinite(m.wrench.force.z) for m in store)
        assert sorted(msgs.stamp_to_ns(m.header.stamp) for m in store) == sent_good
    assert 'rejected state' in procs.log('baseline')
    assert 'non-finite' in procs.log('augmenter')


def test_a_late_answer_after_a_re_anchor_restarts_the_observer_not_the_node(loop):
    # Seen under a CPU hog: a state sample accepted, its baseline answer late; meanwhile
    # three samples 0.2 s ahead re-anchor the stream.  The late answer then completed a
    # sample with nothing processed since the re-anchor (dt 0), and the core's
    # ValueError killed the augmenter.  Now the observer restarts and the node answers on.
    procs, probe, tmp = loop
    procs.start('augmenter')
    state = probe.node.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
    baseline = probe.node.create_publisher(WrenchStamped, topics.THRUST_BASELINE, qos.LOOP_QOS)
    adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
    assert probe.spin_until(lambda: state.get_subscription_count() >= 1
                            and baseline.get_subscription_count() >= 1, 20.0), \
        'the augmenter never subscribed to state and thrust/baseline'
    probe.spin_for(1.0)
    period = 4_000_000
    t0 = probe.node.get_clock().now().nanoseconds - 10 * period

    def sample(t_ns, answer=True):
        state.publish(msgs.make_state(t_ns, 1.0, 0.0))
        probe.spin_for(0.05)
        if answer:
            baseline.publish(msgs.make_force(t_ns, 14.8, topics.BODY_FRAME))
            probe.spin_for(0.05)

    for k in range(3):
        sample(t0 + k * period)                      # the stream, answered
    late = t0 + 3 * period
    sample(late, answer=False)                       # accepted, its answer late
    ahead = late + 50 * period + period // 3          # off the grid: held back...
    for k in range(3):
        sample(ahead + k * period, answer=False)      # ...three re-anchor the stream
    baseline.publish(msgs.make_force(late, 14.8, topics.BODY_FRAME))     # the late answer
    probe.spin_for(0.2)
    last = ahead + 2 * period
    baseline.publish(msgs.make_force(last, 14.8, topics.BODY_FRAME))
    after = last + period
    sample(after)
    stamps = lambda: {msgs.stamp_to_ns(m.header.stamp) for m in adaptive}  # noqa: E731
    assert probe.spin_until(lambda: after in stamps(), 10.0), \
        'the augmenter stopped answering after the re-anchor\n' + procs.log('augmenter')
    log = procs.log('augmenter')
    assert 're-anchored' in log, log
    assert 'Traceback' not in log and 'FATAL' not in log, log
    assert all(math.isfinite(m.wrench.force.z) for m in adaptive)
