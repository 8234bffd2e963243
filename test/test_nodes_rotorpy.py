"""
model: rotorpy over DDS: the plant node flies RotorPy's Hummingbird and Crazyflie.

The plant node builds the scenario's plant with the core's factory, so a
lockstep flight of RotorPy's multirotor (its design told to the baseline and
augmenter nodes by their parameters) equals ``simulate`` sample for sample.
One short flight per airframe: takeoff, a mass step and a push.  In real time,
the Hummingbird with its shipped parameter file, adaptation off and on.
"""

from pathlib import Path

from fault_flights import LATE_STEPS
from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.frames import ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import Processes, write

pytestmark = pytest.mark.dds

HUMMINGBIRD = """\
duration: 1.2
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 0.5], [0.4, 0.5], [0.6, 0.6]]
disturbance: [[0.0, 0.0], [0.8, 0.0], [0.8, -2.0]]
model: rotorpy
rotorpy: {airframe: hummingbird, start: ground, wind: {dryden: {sigma: [0.5, 0.5, 0.5]}}}
design: {nominal_mass: 0.5, k1: [20.0, 7.0], max_disturbance: 10.0}
"""
CRAZYFLIE = """\
duration: 1.2
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 0.3]]
mass: [[0.0, 0.03], [0.4, 0.03], [0.6, 0.036]]
disturbance: [[0.0, 0.0], [0.8, 0.0], [0.8, -0.03]]
model: rotorpy
rotorpy: {airframe: crazyflie, start: ground}
design: {nominal_mass: 0.03, k1: [1.2, 0.42], max_disturbance: 0.1,
         baseline_poles: [-2.0, -3.0, -30.0]}
"""
ROOT = Path(__file__).resolve().parents[1]
AIRFRAMES = {'hummingbird': (HUMMINGBIRD, 0.5), 'crazyflie': (CRAZYFLIE, 0.1)}
"""Scenario and the altitude (m) it must reach in its 1.2 s."""


@pytest.mark.parametrize('airframe', sorted(AIRFRAMES))
def test_lockstep_flies_rotorpy_as_the_offline_simulator(loop, airframe):
    procs, probe, tmp = loop
    text, climbed = AIRFRAMES[airframe]
    scenario = write(tmp, f'{airframe}.yaml', text)
    sc = load_scenario(scenario)
    lo, hi = sc.models.rotorpy.thrust_min_up, sc.models.rotorpy.thrust_max_up
    loop_design = sc.models.loop_design
    design = ['-p', f'nominal_mass:={loop_design.nominal_mass!r}',
              '-p', f'k1:={list(loop_design.k1)!r}',
              '-p', f'thrust_min:={lo!r}', '-p', f'thrust_max:={hi!r}']
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, topics.THRUST_TOTAL, qos.LOOP_QOS)
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                '-p', 'start_delay:=1.0', name='plant')
    procs.start('baseline', '-p', 'use_sim_time:=true', '-p', 'thrust_limits_enabled:=true',
                '-p', f'poles:={list(loop_design.baseline_poles)!r}',
                '-p', f'setpoint:={float(sc.setpoint(0.0))!r}', *design)
    procs.start('augmenter', '-p', 'use_sim_time:=true',
                '-p', f'max_disturbance:={loop_design.max_disturbance!r}', *design)
    offline = simulate(sc)
    assert probe.spin_until(lambda: procs.procs[0].poll() is not None, 120.0), \
        procs.log('plant')
    probe.drain(states, len(offline.t))
    assert procs.procs[0].returncode == 0, procs.log('plant')
    log = procs.log('plant')
    assert 'model rotorpy' in log, log
    assert f'max_disturbance:={loop_design.max_disturbance!r}' in log, log
    by_stamp = {msgs.stamp_to_ns(m.header.stamp): m for m in states}
    stamps = sorted(by_stamp)
    assert len(stamps) == len(offline.t)
    altitude = np.array([by_stamp[t].pose.pose.position.z for t in stamps])
    assert altitude[0] == 0.0 and altitude.max() > climbed          # took off
    assert np.max(np.abs(altitude - ned_z_to_altitude(offline.x[:, 0]))) < 1e-9
    total = {msgs.stamp_to_ns(m.header.stamp): m.wrench.force.z for m in totals}
    np.testing.assert_allclose([total[t] for t in stamps[:-1]],
                               -offline.thrust_applied[:-1], atol=1e-9)


REAL_TIME = """\
duration: 9.0
rate_hz: 250.0
setpoint: [[0.0, 1.0]]
mass: [[0.0, 0.5], [1.0, 0.5], [2.0, 0.6]]
disturbance: [[0.0, 0.0], [7.5, 0.0], [7.5, -2.0]]
model: rotorpy
rotorpy: {airframe: hummingbird, start: hover}
reference_model: thesis
design: {nominal_mass: 0.5, k1: [20.0, 7.0], max_disturbance: 10.0}
"""
"""The Hummingbird from a hover: a 20 % mass ramp at 1-2 s, a 2 N push at 7.5 s (by then the
timing guard has engaged u_a: it waits for good timing, then releases u_a over up to
core.augmenter.RELEASE_LONGEST); config/rotorpy_hummingbird.yaml is its node parameters."""
PUSH_AT = 7.5
TOO_LATE = 0.9
"""Share of steps with late answers beyond which the machine is too loaded for a real-time
comparison (the timing guard then rightly holds u_a out).  Late here is later than one
period, which the plant rides out on the held answers: at load 3.5-4, 49-65 % of the steps
were late and adaptation still cut the peak to 7.5 % of the baseline alone's."""


def fly_real_time(procs: Processes, probe, scenario: str, adaptation: bool, label: str):
    """Fly the three nodes at 250 Hz; return (altitude by stamp, total thrusts, late share)."""
    params = ['--params-file', str(ROOT / 'config' / 'rotorpy_hummingbird.yaml')]
    ns = ['-r', f'__ns:=/{label}']
    states = probe.record(Odometry, f'/{label}/{topics.STATE}', qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, f'/{label}/{topics.THRUST_TOTAL}', qos.LOOP_QOS)
    plant = procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'wait_subscribers:=3',
                        '-p', 'exit_at_end:=true', *ns, name=f'plant_{label}')
    procs.start('baseline', *params, *ns, name=f'baseline_{label}')
    procs.start('augmenter', *params, '-p', f'adaptation_enabled:={str(adaptation).lower()}',
                *ns, name=f'augmenter_{label}')
    assert probe.spin_until(lambda: plant.poll() is not None, 90.0), procs.stacks()
    probe.spin_for(0.5)
    log = procs.log(f'plant_{label}')
    assert plant.returncode == 0, log[-3000:]
    late = LATE_STEPS.search(log)
    assert late, log[-3000:]
    altitude = {msgs.stamp_to_ns(m.header.stamp): m.pose.pose.position.z for m in states}
    total = [m.wrench.force.z for m in totals]
    return altitude, np.array(total), int(late.group(1)) / int(late.group(2))


def test_real_time_hummingbird_cancels_the_push_within_its_rotors(loop):
    procs, probe, tmp = loop
    scenario = write(tmp, 'hummingbird_rt.yaml', REAL_TIME)
    sc = load_scenario(scenario)
    peaks, late = {}, {}
    for adaptation in (False, True):
        label = 'on' if adaptation else 'off'
        altitude, total, late[label] = fly_real_time(procs, probe, scenario, adaptation, label)
        stamps = np.array(sorted(altitude))
        assert len(stamps) == sc.num_samples, (label, len(stamps))
        t = 1e-9 * (stamps - stamps[0])
        z = np.array([altitude[s] for s in stamps])
        assert np.all(np.abs(z - 1.0) < 0.1), (label, float(np.max(np.abs(z - 1.0))))
        lo, hi = sc.models.rotorpy.thrust_min_up, sc.models.rotorpy.thrust_max_up
        within = (total >= lo - 1e-9) & (total <= hi + 1e-9)
        assert np.all(within), (label, total.min(), total.max())
        peaks[label] = float(np.max(np.abs(z[t >= PUSH_AT] - 1.0)))
    print(f'real-time Hummingbird, peak after the push: off {1e3 * peaks["off"]:.2f} mm, '
          f'on {1e3 * peaks["on"]:.2f} mm; late answers off {100 * late["off"]:.1f} %, '
          f'on {100 * late["on"]:.1f} %')
    assert peaks['off'] > 0.005                  # the push did push the vehicle
    if max(late.values()) > TOO_LATE:
        pytest.skip(f'machine too loaded for real time: answers late at '
                    f'{100 * max(late.values()):.0f} % of steps')
    assert peaks['on'] <= 0.2 * peaks['off'], peaks
