"""
The estimator node over DDS: plant -> sensors -> estimator -> state -> controllers.

The node's subscriptions refuse bad messages (called directly, no flight).
A scenario with a ``state_filter`` (and altitude noise): the plant publishes the
seeded sensor readings ``simulate`` draws (sensors/imu, sensors/altitude_pose)
instead of the state, the estimator node filters them into ``state``, and the
baseline and augmenter fly on its estimate.  In lockstep the flight equals
``simulate`` sample for sample.  Separate processes, one short flight.
"""

from geometry_msgs.msg import PoseStamped, WrenchStamped
from mrac_altitude.core.frames import (ned_to_force_up, ned_w_to_vertical_speed,
                                       ned_z_to_altitude)
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from ros_harness import new_domain, write
from sensor_msgs.msg import Imu

pytestmark = pytest.mark.dds

FILTERED = """\
duration: 1.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [0.3, 1.51], [0.6, 1.8]]
disturbance: [[0.0, 0.0], [0.5, 0.0], [0.5, -5.0]]
noise: {altitude_std: 0.002, seed: 3}
state_filter: {acceleration_std: 0.2, seed: 5}
"""


@pytest.fixture
def estimator_node():
    """Yield an estimator node in a private context, its state publisher captured (no flight)."""
    import rclpy
    from rclpy.context import Context
    from mrac_altitude.nodes.estimator import EstimatorNode
    context = Context()
    rclpy.init(context=context, domain_id=new_domain())
    node = EstimatorNode(context=context)
    published = []
    node.pub_state.publish = lambda msg: published.append(
        (msgs.stamp_to_ns(msg.header.stamp), msg.pose.pose.position.z,
         msg.twist.twist.linear.z))
    yield node, published
    node.destroy_node()
    context.try_shutdown()


def test_bad_sensor_messages_are_rejected_and_never_reach_state(estimator_node):
    node, published = estimator_node

    def imu(t_ns, force):           # the raw subscriptions get the serialized bytes
        node._on_imu(serialize_message(msgs.make_imu(t_ns, force)))

    def pose(t_ns, altitude, frame='odom'):
        node._on_altitude(serialize_message(msgs.make_altitude_pose(t_ns, altitude, frame)))

    t0 = 10 ** 9
    imu(t0, 9.81)
    pose(t0, 1.0)
    assert published == [(t0, 1.0, 0.0)]
    imu(t0 + 4_000_000, float('nan'))
    pose(t0 + 4_000_000, float('inf'))
    pose(t0 + 4_000_000, 1.0, frame='map')
    pose(t0 - 4_000_000, 1.0)          # out of order
    imu(t0 + 4_000_000, 9.81)
    assert published == [(t0, 1.0, 0.0)]
    counts = node.health.counters
    assert (counts['rejected_imu'], counts['rejected_altitude']) == (1, 3)
    pose(t0 + 4_000_000, 1.001)
    assert len(published) == 2 and all(np.isfinite(v) for v in published[-1])
    assert 'out of order' in node.health.values['last_rejection']
    # R and Q are live: the gain is redesigned, the estimate kept.
    from rclpy.parameter import Parameter
    gain = node.runtime.filter.gain.copy()
    assert node.set_parameters([Parameter('altitude_std', value=0.05)])[0].successful
    assert node.runtime.filter.gain[0] < gain[0] and node.runtime.filter.started
    assert not node.set_parameters([Parameter('rate_hz', value=100.0)])[0].successful


def by_stamp(store, value) -> dict:
    return {msgs.stamp_to_ns(m.header.stamp): value(m) for m in store}


def test_lockstep_flight_through_the_estimator_equals_simulate(loop):
    procs, probe, tmp = loop
    scenario = write(tmp, 'filtered.yaml', FILTERED)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    truth = probe.record(Odometry, topics.PLANT_STATE, qos.TELEMETRY_QOS)
    imu = probe.record(Imu, topics.SENSOR_IMU, qos.LOOP_QOS)
    poses = probe.record(PoseStamped, topics.SENSOR_ALTITUDE, qos.LOOP_QOS)
    totals = probe.record(WrenchStamped, topics.THRUST_TOTAL, qos.LOOP_QOS)
    procs.start('estimator', '-p', 'use_sim_time:=true', '-p', f'scenario:={scenario}')
    procs.start('baseline', '-p', 'use_sim_time:=true')
    procs.start('augmenter', '-p', 'use_sim_time:=true')
    # The probe hears the estimate from the first sample on: it sees the estimator and
    # both controllers before the plant starts, and the plant waits a second more.
    assert probe.spin_until(lambda: probe.node.count_publishers(topics.STATE) >= 1 and all(
        probe.node.count_publishers(topic) >= 1
        for topic in (topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE)), 60.0), \
        procs.stacks()
    # wait_subscribers counts the readers of state on the graph (baseline, augmenter,
    # probe): the plant does not publish it.
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'wait_subscribers:=3', '-p', 'exit_at_end:=true',
                '-p', 'start_delay:=1.0', name='plant')
    offline = simulate(load_scenario(scenario))
    n = len(offline.t)
    plant = procs.procs[-1]
    assert probe.spin_until(lambda: plant.poll() is not None, 90.0), procs.stacks()
    probe.drain(states, n)
    assert plant.returncode == 0, procs.log('plant')
    assert 'state_filter is flown by the estimator node' in procs.log('plant')
    assert probe.node.count_publishers(topics.STATE) == 1         # the estimator alone
    estimate = by_stamp(states, lambda m: (m.pose.pose.position.z, m.twist.twist.linear.z))
    stamps = sorted(estimate)
    assert len(stamps) == n
    seen = np.array([estimate[t] for t in stamps])
    expected = np.column_stack([ned_z_to_altitude(offline.x_measured[:, 0]),
                                ned_w_to_vertical_speed(offline.x_measured[:, 1])])
    assert np.max(np.abs(seen - expected)) < 1e-9
    true = by_stamp(truth, lambda m: m.pose.pose.position.z)
    assert np.max(np.abs(np.array([true[t] for t in stamps])
                         - ned_z_to_altitude(offline.x[:, 0]))) < 1e-9
    assert np.max(np.abs(seen[:, 0] - ned_z_to_altitude(offline.x[:, 0]))) > 1e-4
    total = by_stamp(totals, lambda m: m.wrench.force.z)
    np.testing.assert_allclose([total[t] for t in stamps[:-1]],
                               ned_to_force_up(offline.thrust_applied[:-1]), atol=1e-9)
    # The raw sensors: one IMU and one altitude sample per state sample, +g at rest.
    assert sorted(by_stamp(imu, lambda m: 0)) == sorted(by_stamp(poses, lambda m: 0)) == stamps
    assert by_stamp(imu, lambda m: m.linear_acceleration.z)[stamps[0]] == pytest.approx(
        9.81, abs=1.0)
