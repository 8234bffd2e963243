"""
Node start-up and live parameters: bad values give one line and exit 2, or a refusal.

Covers issue 11 item 2 (every node: NodeStartError, one line, exit 2 for bad input)
and issue 12 item 3 (values that would wreck the loop are refused, also while unused).
"""

import os
import signal
import subprocess
import sys
import time

from mrac_altitude.core.augmenter import DEFAULT_GAMMA
from mrac_altitude.core.units import seconds_to_ns
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import pytest
from ros_harness import new_domain, PARAMS, Probe, Processes, ros_env

pytestmark = pytest.mark.dds


@pytest.mark.parametrize('executable, override, words', [
    ('augmenter', 'gamma:=[-1.0, 1.0, 1.0, 1.0, 1.0]', 'gamma values must lie'),
    ('augmenter', 'gamma:=[1.0e+308, 1.0, 1.0, 1.0, 1.0]', 'gamma values must lie'),
    ('augmenter', 'observer_poles:=[.nan, .nan]', 'observer_poles must be finite'),
    ('augmenter', 'max_future:=-1.0', "parameter 'max_future'"),
    ('baseline', 'gains:=[1.0]', 'gains must have 3 values'),
    ('baseline', 'poles:=[-100000.0, -200000.0, -300000.0]', 'too fast'),
    ('baseline', 'state_timeout:=abc', "parameter 'state_timeout'"),
    ('baseline', 'controller:=pid', 'controller must be one of thesis, cascade'),
    ('baseline', 'cascade.speed_max_up:=0.0', 'cascade.speed_max_up: must be > 0'),
    ('augmenter', 'reference_model:=nominal', 'k1 must be [0.0, 0.0]'),
    ('augmenter', 'land_detector.land_thrust_share:=2.0',
     'land_thrust_share must not exceed takeoff_thrust_share'),
    ('plant', 'rate_hz:=0.0', "parameter 'rate_hz'"),
    ('plant', 'scenario:=NOT_UTF8', 'not UTF-8'),
    ('plant', 'scenario:=DEEP', 'nested deeper'),
    ('plant', 'scenario:=ALIAS', 'aliases'),
    ('plant', 'scenario:=HUGE_ROTORS', 'vehicle.rotor_count'),
    ('plant', 'scenario:=FAST_ROTORS', 'vehicle.rotor_speed_max'),
    ('plant', 'scenario:=STIFF_FILTER', 'state_filter.altitude_std'),
    ('augmenter', 'land_detector.trigger_time:=1.0e+300', "'land_detector.trigger_time'"),
])
def test_a_bad_start_up_override_gives_one_line_and_exit_2(tmp_path, executable, override,
                                                           words):
    bad = tmp_path / 'latin1.yaml'
    bad.write_bytes(b'duration: 1.0  # \xe9\n')
    override = override.replace('NOT_UTF8', str(bad))
    base = ('duration: 1.0\nrate_hz: 250.0\nsetpoint: [[0.0, 1.0]]\nmass: [[0.0, 1.5]]\n'
            'disturbance: [[0.0, 0.0]]\n')
    for name, text in {'DEEP': base + 'noise: ' + '[' * 5000 + ']' * 5000 + '\n',
                       'ALIAS': base.replace('[[0.0, 1.0]]', '&a [[0.0, 1.0]]') + 'x: *a\n',
                       'HUGE_ROTORS': base + f'model: nonlinear\nvehicle: {{rotor_count: '
                                             f'{10 ** 400}}}\n',
                       'FAST_ROTORS': base + 'model: nonlinear\nvehicle: {rotor_speed_max: '
                                             '1.0e+200}\n',
                       'STIFF_FILTER': base + 'state_filter: {altitude_std: 1.0e+300, '
                                              'acceleration_std: 1.0e-300}\n'}.items():
        if name in override:
            (tmp_path / f'{name}.yaml').write_text(text)
            override = override.replace(name, str(tmp_path / f'{name}.yaml'))
    done = subprocess.run([sys.executable, '-m', 'mrac_altitude', executable, '--ros-args',
                           '--params-file', PARAMS, '-p', override],
                          env=ros_env(new_domain()), capture_output=True, text=True,
                          timeout=60, start_new_session=True)
    out = done.stdout + done.stderr
    assert done.returncode == 2, out
    assert 'Traceback' not in out and words in out, out
    assert len([line for line in out.splitlines() if line.strip()]) == 1, out


@pytest.mark.parametrize('overwrite, words', [
    (False, 'left untouched and the weights are not saved'),
    (True, 'replaced at the first save (weights_overwrite is true)'),
])
def test_a_weights_file_that_is_not_weights_is_left_untouched(tmp_path, overwrite, words):
    foreign = tmp_path / 'passwd'
    foreign.write_text('root:x:0:0:root:/root:/bin/bash\n')
    log = tmp_path / 'augmenter.log'
    with log.open('w') as out:
        proc = subprocess.Popen([sys.executable, '-m', 'mrac_altitude', 'augmenter',
                                 '--ros-args', '--params-file', PARAMS,
                                 '-p', f'weights_file:={foreign}',
                                 '-p', f'weights_overwrite:={str(overwrite).lower()}',
                                 '-p', 'weights_save_period:=0.05'],
                                env=ros_env(new_domain()), stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and words not in log.read_text():
            assert proc.poll() is None, log.read_text()
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20.0)
    text = log.read_text()
    assert words in text and 'is not JSON' in text and 'Traceback' not in text, text
    # no sample came, so nothing was due: the file is the user's either way
    assert foreign.read_text() == 'root:x:0:0:root:/root:/bin/bash\n'


@pytest.fixture
def nodes(tmp_path):
    """Yield the two controllers and a probe on a fresh domain; all ended afterwards."""
    domain = new_domain()
    procs = Processes(domain, tmp_path)
    probe = Probe(domain)
    procs.start('baseline')
    procs.start('augmenter')
    yield procs, probe
    probe.close()
    procs.close()


WAIT = 60.0
"""Bounded wait for a node's parameter service (a loaded machine starts Python slowly)."""


def refused(probe, node: str, values: dict) -> str:
    results = probe.set_parameters(node, values, timeout=WAIT)
    assert not all(r.successful for r in results), values
    return ' '.join(r.reason for r in results)


def test_live_values_that_would_wreck_the_loop_are_refused(nodes):
    procs, probe = nodes
    assert 'gamma values must lie' in refused(probe, '/augmenter', {'gamma': [1.0e308] * 5})
    # [] arrives as an empty byte array: rclpy refuses its type; the rest our checks.
    refused(probe, '/augmenter', {'observer_poles': []})
    refused(probe, '/baseline', {'gains': []})
    for value in ([float('nan')] * 2, [-1.0] * 100000):
        assert 'observer_poles' in refused(probe, '/augmenter', {'observer_poles': value})
        assert 'gains' in refused(probe, '/baseline', {'gains': value})
    # The cascade's gains and the land detector's thresholds are checked while unused,
    # by the core's option rules; the choice of controller and reference model is fixed.
    assert 'cascade.speed_max_down: must be > 0' in refused(
        probe, '/baseline', {'cascade.speed_max_down': 0.0})
    refused(probe, '/baseline', {'controller': 'cascade'})
    refused(probe, '/augmenter', {'reference_model': 'nominal'})
    assert 'must not exceed' in refused(probe, '/augmenter',
                                        {'land_detector.takeoff_thrust_share': 0.1})
    # Unknown rate: poles no supported rate can take are refused at once.
    assert 'too fast for 10000 Hz' in refused(
        probe, '/baseline', {'poles': [-1.0e5, -2.0e5, -3.0e5]})
    # Once samples arrive at 250 Hz, poles too fast for 250 Hz are refused.
    pub = probe.node.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 2, WAIT)
    t0 = probe.node.get_clock().now().nanoseconds
    for k in range(5):
        pub.publish(msgs.make_state(t0 + k * seconds_to_ns(0.004), 0.0, 0.0))
        probe.spin_for(0.05)
    probe.spin_for(0.5)
    assert 'too fast for 250 Hz' in refused(probe, '/baseline',
                                            {'poles': [-300.0, -400.0, -500.0]})
    assert 'too fast for 250 Hz' in refused(probe, '/augmenter', {
        'observer_design': 'poles', 'observer_poles': [-40.0, -5000.0]})
    # The running values stay, and a good change is still taken.
    assert probe.get_parameters('/augmenter', ['gamma'], WAIT) == [list(DEFAULT_GAMMA)]
    assert probe.get_parameters('/baseline', ['poles'], WAIT) == [[-5.0, -10.0, -20.0]]
    assert all(r.successful for r in probe.set_parameters(
        '/baseline', {'poles': [-4.0, -8.0, -16.0]}, WAIT))
    assert probe.get_parameters('/baseline', ['poles'], WAIT) == [[-4.0, -8.0, -16.0]]
    assert probe.get_parameters('/baseline', ['controller', 'cascade.speed_max_down'],
                                WAIT) == ['thesis', 1.5]
    assert all(r.successful for r in probe.set_parameters(
        '/baseline', {'cascade.speed_p': 5.0}, WAIT))


def test_live_values_a_check_of_the_design_refuses_name_the_check(nodes):
    procs, probe = nodes
    # With the thesis's reference model u_b settles at 60.4 N per metre: 20 m asks 1208 N.
    assert "check 'reference-model thrust'" in refused(probe, '/baseline', {'setpoint': 20.0})
    assert all(r.successful for r in probe.set_parameters('/baseline', {'setpoint': 10.0},
                                                          WAIT))
    # The thesis's K1 on a 0.5 kg design places a negative speed gain.
    assert "check 'baseline gain sign'" in refused(probe, '/baseline', {'nominal_mass': 0.5})
    assert "check 'baseline gain sign'" in refused(probe, '/augmenter', {'nominal_mass': 0.5})
