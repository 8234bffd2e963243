"""
model: rotorpy over DDS: the plant node flies RotorPy's Hummingbird and Crazyflie in lockstep.

The plant node builds the scenario's plant with the core's factory, so a
lockstep flight of RotorPy's multirotor (its design told to the baseline and
augmenter nodes by their parameters) equals ``simulate`` sample for sample.
One short flight per airframe: takeoff, a mass step and a push.
"""

from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.frames import ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import write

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
