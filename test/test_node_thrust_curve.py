"""The augmenter's normalised thrust command (thrust/command_normalised) over DDS."""

from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.thrust_curve import ThrustCurve
from mrac_altitude.ros import qos, topics
import pytest
from ros_harness import write

pytestmark = pytest.mark.dds

SCENARIO = """\
duration: 0.4
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51]]
disturbance: [[0.0, 0.0]]
"""


def test_normalised_command_is_the_command_through_the_thrust_curve(loop):
    procs, probe, tmp = loop
    scenario = write(tmp, 'short.yaml', SCENARIO)
    command = probe.record(WrenchStamped, topics.THRUST_COMMAND, qos.LOOP_QOS)
    normalised = probe.record(WrenchStamped, topics.THRUST_COMMAND_NORMALISED, qos.LOOP_QOS)
    procs.start('baseline', '-p', 'use_sim_time:=true')
    procs.start('augmenter', '-p', 'use_sim_time:=true', '-p', 'publish_command:=true',
                '-p', 'thrust_curve_max:=40.0', '-p', 'thrust_curve_factor:=0.3')
    assert probe.spin_until(lambda: all(
        probe.node.count_publishers(topic) >= 1
        for topic in (topics.THRUST_BASELINE, topics.THRUST_COMMAND_NORMALISED)), 60.0)
    procs.start('plant', '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                '-p', 'initial_altitude:=1.0', '-p', 'exit_at_end:=true', name='plant')
    assert probe.spin_until(lambda: len(normalised) >= 50, 60.0), procs.log('augmenter')
    curve = ThrustCurve(40.0, 0.3)
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m.wrench.force.z
                for m in command}
    matched = 0
    for msg in normalised:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert 0.0 <= msg.wrench.force.z <= 1.0
        if stamp in by_stamp:
            assert msg.wrench.force.z == pytest.approx(curve.command(by_stamp[stamp]),
                                                       rel=1e-6)
            matched += 1
    assert matched >= 40
    assert all(m.header.frame_id == topics.BODY_FRAME for m in normalised)
