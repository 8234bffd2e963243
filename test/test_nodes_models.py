"""
The scenario's model keys in the nodes: the cascade baseline and the land detector.

Issue 10 items 2 and 3 over real DDS: the baseline node runs the PX4-style
cascade (``controller: cascade``) and the augmenter the nominal reference model
on top of it, in lockstep with the plant, sample for sample as ``simulate``; the
augmenter node runs the land detector (``land_detector.enabled``) on a vehicle
that sits on the ground for 5 s and then takes off.  Each test has its own
domain and ends every process it started by pid.
"""

import dataclasses

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.design import GRAVITY
from mrac_altitude.core.frames import (altitude_to_ned_z, force_up_to_ned, ned_to_force_up,
                                       ned_z_to_altitude, state_ned_to_enu)
from mrac_altitude.core.models import baseline_limits, make_baseline, make_plant, plant_step
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import LoopConfig, sample_period_ns, simulate
from mrac_altitude.core.units import NS_PER_S
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import Probe, write
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.dds, pytest.mark.slow]

CASCADE_SCENARIO = """\
duration: 4.0
rate_hz: 250.0
baseline: cascade        # the simulator's cascade; the nodes: controller / reference_model
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [0.5, 1.51], [1.5, 1.90]]
disturbance: [[0.0, 0.0], [2.0, 0.0], [2.0, -50.0]]
"""

TAKEOFF_SCENARIO = """\
duration: 7.0
rate_hz: 100.0
model: nonlinear         # starts landed; the land detector is on by default
baseline: cascade        # the nodes: reference_model nominal (see the test)
setpoint: [[0.0, -0.5], [5.0, -0.5], [5.0, 1.0]]
mass: [[0.0, 1.7]]
disturbance: [[0.0, 0.0]]
"""
GROUND_S = 5.0


def deviation(t, altitude, setpoint, t0, t1=np.inf) -> float:
    sel = (t >= t0) & (t < t1)
    return float(np.max(np.abs(altitude[sel] - setpoint[sel])))


def test_lockstep_cascade_with_mrac_reproduces_simulate_and_cancels_mass_and_push(loop):
    procs, probe, tmp = loop
    scenario = write(tmp, 'cascade.yaml', CASCADE_SCENARIO)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    baseline = probe.record(WrenchStamped, topics.THRUST_BASELINE, qos.LOOP_QOS)
    adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
    procs.start('baseline', '-p', 'use_sim_time:=true', '-p', 'controller:=cascade')
    procs.start('augmenter', '-p', 'use_sim_time:=true', '-p', 'reference_model:=nominal',
                '-p', 'k1:=[0.0, 0.0]')
    # The probe must hear every answer from the first sample on: it sees both
    # controllers before the plant starts, and the plant waits a second more.
    assert probe.spin_until(lambda: all(
        probe.node.count_publishers(topic) >= 1
        for topic in (topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE)), 60.0)
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'initial_altitude:=1.0', '-p', 'wait_subscribers:=3',
                '-p', 'exit_at_end:=true', '-p', 'start_delay:=1.0', name='plant')
    sc = load_scenario(scenario)
    assert sc.models.baseline == 'cascade' and sc.models.reference_model == 'nominal'
    start = LoopConfig(initial_altitude=1.0)
    offline = simulate(sc, loop=start)
    alone = simulate(dataclasses.replace(sc, adaptation=False), loop=start)
    plant = procs.procs[-1]
    assert probe.spin_until(lambda: plant.poll() is not None, 90.0), procs.log('plant')
    probe.spin_for(0.5)
    assert plant.returncode == 0, procs.log('plant')
    assert 'cascade' in procs.log('baseline')

    def by_stamp(store, value):
        return {msgs.stamp_to_ns(m.header.stamp): value(m) for m in store}

    altitude = by_stamp(states, lambda m: m.pose.pose.position.z)
    stamps = sorted(altitude)
    assert len(stamps) == len(offline.t)
    # Sample for sample the offline run: the same cascade, the same augmenter.
    z = np.array([altitude[s] for s in stamps])
    assert np.max(np.abs(z - ned_z_to_altitude(offline.x[:, 0]))) < 1e-6
    u_b = by_stamp(baseline, lambda m: m.wrench.force.z)
    u_a = by_stamp(adaptive, lambda m: m.wrench.force.z)
    np.testing.assert_allclose([u_b[s] for s in stamps],
                               ned_to_force_up(offline.thrust_baseline), atol=1e-6)
    np.testing.assert_allclose([u_a[s] for s in stamps],
                               ned_to_force_up(offline.thrust_adaptive), atol=1e-6)
    # The cascade is not the thesis's baseline: its hover feedforward answers 14.8 N at
    # the setpoint at rest (m_nom g), and u_a works on top of it.
    assert u_b[stamps[0]] == pytest.approx(1.51 * GRAVITY, abs=1e-6)
    assert max(abs(v) for v in u_a.values()) > 10.0
    # MRAC-OBA on the cascade cancels the mass ramp (0.5-1.5 s) and the 50 N push (2 s);
    # the cascade alone sags 0.30 m and falls away (its integrator holds |I| <= g).
    t = offline.t
    setpoint = ned_z_to_altitude(offline.setpoint_z)
    alone_z = ned_z_to_altitude(alone.x[:, 0])
    assert deviation(t, z, setpoint, 0.0, 2.0) < 0.03
    assert deviation(t, alone_z, setpoint, 0.0, 2.0) > 0.25
    assert deviation(t, z, setpoint, 2.0) < 0.3
    assert deviation(t, alone_z, setpoint, 2.0) > 5.0
    assert abs(z[-1] - 1.0) < 0.1


class LockstepDriver:
    """
    The test as plant and baseline of the augmenter node, in lockstep on sim time.

    Per sample k it publishes /clock, thrust/total of the interval before (stamped
    t_k-1), the state and the baseline's u_b, waits for u_a, and steps the
    scenario's vehicle with u_b + u_a: the offline simulator's loop with the
    augmenter out of process (core factories as simulate uses them).
    """

    T0_NS = NS_PER_S

    def __init__(self, probe: Probe, scenario) -> None:
        """Drive ``scenario`` (its model and baseline) from ``probe``."""
        self.probe = probe
        self.sc = scenario
        models = scenario.models
        design = models.design()
        self.baseline = make_baseline(models, design, *baseline_limits(models, None))
        self.plant = make_plant(models, scenario.mass,
                                lambda t: force_up_to_ned(scenario.disturbance(t)))
        node = probe.node
        self.pub_clock = node.create_publisher(Clock, topics.CLOCK, qos.CLOCK_QOS)
        self.pub_state = node.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
        self.pub_base = node.create_publisher(WrenchStamped, topics.THRUST_BASELINE,
                                              qos.LOOP_QOS)
        self.pub_total = node.create_publisher(WrenchStamped, topics.THRUST_TOTAL,
                                               qos.LOOP_QOS)
        self.adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
        self.period_ns = sample_period_ns(scenario.rate_hz)
        self.total_up = []
        self.asked_up = []

    def wait_for_augmenter(self) -> bool:
        """Wait until the augmenter hears every input and answers; publish a first clock."""
        pubs = (self.pub_state, self.pub_base, self.pub_total, self.pub_clock)

        def ready() -> bool:
            return (all(p.get_subscription_count() >= 1 for p in pubs)
                    and all(self.probe.node.count_publishers(topic) >= 1
                            for topic in (topics.THRUST_ADAPTIVE, topics.WEIGHTS)))

        ok = self.probe.spin_until(ready, 60.0)
        self.pub_clock.publish(Clock(clock=msgs.ns_to_stamp(self.T0_NS)))
        self.probe.spin_for(1.0)
        return ok

    def fly(self) -> None:
        """Fly the scenario; assert every sample is answered."""
        dt = self.sc.sample_time
        for k in range(self.sc.num_samples):
            t_ns = self.T0_NS + k * self.period_ns
            x = self.plant.x.copy()
            u_b = self.baseline.step(x, altitude_to_ned_z(self.sc.setpoint(k * dt)), dt)
            self.pub_clock.publish(Clock(clock=msgs.ns_to_stamp(t_ns)))
            if self.total_up:
                self.pub_total.publish(msgs.make_force(t_ns - self.period_ns,
                                                       self.total_up[-1], topics.BODY_FRAME))
            altitude, speed = state_ned_to_enu(x)
            self.pub_state.publish(msgs.make_state(t_ns, altitude, speed))
            self.pub_base.publish(msgs.make_force(t_ns, ned_to_force_up(u_b),
                                                  topics.BODY_FRAME))
            stamp = msgs.ns_to_stamp(t_ns)
            assert self.probe.spin_until(
                lambda: self.adaptive and self.adaptive[-1].header.stamp == stamp, 10.0), \
                f'no u_a for sample {k}'
            u_a = force_up_to_ned(self.adaptive[-1].wrench.force.z)
            self.asked_up.append(ned_to_force_up(self.plant.applied_thrust(u_b, u_a)))
            # the plant node's own step: the rotors' delivered thrust is thrust/total
            self.total_up.append(ned_to_force_up(plant_step(self.plant, u_b, u_a, dt)))


def test_augmenter_land_detector_freezes_weights_on_the_ground_and_takes_off_smoothly(loop):
    procs, probe, tmp = loop
    sc = load_scenario(write(tmp, 'takeoff.yaml', TAKEOFF_SCENARIO))
    assert sc.models.land_detector is not None
    offline = simulate(sc)
    alone = simulate(dataclasses.replace(sc, adaptation=False))
    no_detector = simulate(dataclasses.replace(
        sc, models=dataclasses.replace(sc.models, land_detector=None)))
    weights = probe.record(Float64MultiArray, topics.WEIGHTS, qos.TELEMETRY_QOS)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    # The cascade (the thesis's second experiment: a baseline the augmenter did not design).
    vehicle = sc.models.vehicle
    procs.start('augmenter', '-p', 'use_sim_time:=true', '-p', 'land_detector.enabled:=true',
                '-p', 'diagnostics_period:=0.5', '-p', 'reference_model:=nominal',
                '-p', 'k1:=[0.0, 0.0]', '-p', f'thrust_min:={vehicle.thrust_min_up!r}',
                '-p', f'thrust_max:={vehicle.thrust_max_up!r}')
    driver = LockstepDriver(probe, sc)
    assert driver.wait_for_augmenter(), procs.log('augmenter')
    driver.fly()
    n = sc.num_samples
    assert probe.spin_until(lambda: len(weights) >= n, 10.0), f'{len(weights)} weights of {n}'
    probe.spin_for(0.5)
    w = np.array([m.data for m in weights])
    t = offline.t
    ground = t < GROUND_S
    # On the ground (5 s, the vehicle at 0 m on its idle rotors) What stays as it started.
    assert offline.landed[ground].all() and np.all(offline.x[:, 0] <= 0.0)
    assert np.array_equal(w[ground], np.zeros((int(ground.sum()), 5)))
    assert np.array_equal(w[np.flatnonzero(ground)[-1]], w[0])
    # ... where without the detector the weights wind up (1.07 measured offline).
    assert np.abs(no_detector.weights[ground]).max() > 0.5
    # In the air it adapts (the mass is 1.7 kg, not 1.51), as simulate does.
    assert np.abs(w[-1]).max() > 0.1
    np.testing.assert_allclose(w, offline.weights, atol=1e-9)
    u_a = np.array([m.wrench.force.z for m in driver.adaptive])
    np.testing.assert_allclose(u_a, ned_to_force_up(offline.thrust_adaptive), atol=1e-6)
    # Take-off: no thrust spike beyond the baseline's own (that of the baseline alone:
    # 16.65 N vs 16.59 N measured); the wound-up weights would add 7 % (17.73 N).
    # The thrust asked of the rotors (u_b + u_a within their range): what they deliver adds
    # ground effect, which depends on the path.
    takeoff = t >= GROUND_S
    asked = np.array(driver.asked_up)

    def asked_peak(run):
        return ned_to_force_up(np.clip(run.thrust_baseline + run.thrust_adaptive,
                                       -vehicle.thrust_max_up, -vehicle.thrust_min_up)
                               )[takeoff].max()

    peak_alone = asked_peak(alone)
    assert asked[takeoff].max() <= peak_alone * 1.01
    assert asked_peak(no_detector) > peak_alone * 1.05
    assert np.max(np.abs(u_a[offline.landed])) == 0.0      # u_a from What = 0: nothing
    assert ned_z_to_altitude(driver.plant.x[0]) > 0.1      # it took off (the cascade climbs
    assert not offline.landed[-1]                          # slowly from its wound-down I)
    # /diagnostics says landed on the ground and in air after take-off.
    reports = [{kv.key: kv.value for kv in s.values} | {'stamp': msgs.stamp_to_ns(d.header.stamp)}
               for d in diagnostics for s in d.status if s.name.endswith('augmenter')]
    on_ground = [r['land_detector'] for r in reports
                 if r['stamp'] < driver.T0_NS + int(GROUND_S * NS_PER_S)]
    in_air = [r['land_detector'] for r in reports
              if r['stamp'] > driver.T0_NS + int((GROUND_S + 1.0) * NS_PER_S)]
    assert on_ground and set(on_ground) == {'landed'}, on_ground
    assert in_air and set(in_air) == {'in air'}, in_air
    assert 'land detector: in air' in procs.log('augmenter')
