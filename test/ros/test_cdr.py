"""Reading the loop's serialized messages gives what the typed messages give, or falls back."""

import math

from geometry_msgs.msg import PoseStamped, WrenchStamped
from mrac_altitude.ros import cdr
from mrac_altitude.ros import messages as msgs
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

FRAMES = ['', 'w', 'odom', 'map', 'world_', 'base_link', 'ünïcode_frame', 'x' * 33]


def _outcome(parse, *args):
    """Return what a parser returns, or the text of the RejectedMessage it raises."""
    try:
        return parse(*args)
    except msgs.RejectedMessage as exc:
        return f'rejected: {exc}'


def test_state_bytes_read_as_the_typed_message_for_every_frame_length_and_value():
    rng = np.random.default_rng(3)
    values = [math.nan, math.inf, -0.0, 1e300] + list(rng.normal(0.0, 10.0, 12))
    kinds = set()
    for i, frame in enumerate(FRAMES):
        for child in FRAMES[i % 3::3]:
            alt, speed = values[i % len(values)], values[(i * 7 + len(child)) % len(values)]
            msg = msgs.make_state(int(rng.integers(0, 2**31 * 10**9)), alt, speed, 0.1, 0.2,
                                  frame_id=frame, child_frame_id=child)
            data = serialize_message(msg)
            fields = cdr.odometry_fields(data)
            assert fields is not None, (frame, child)
            assert fields[:2] == (msgs.stamp_to_ns(msg.header.stamp), frame)
            for expected in ('odom', ''):
                typed = _outcome(msgs.parse_state, msg, expected)
                assert repr(_outcome(msgs.parse_state_data, data, expected)) == repr(typed)
                kinds.add(typed.split(':')[0] if isinstance(typed, str) else 'accepted')
    assert kinds == {'accepted', 'rejected'}     # both outcomes were compared


def test_force_bytes_read_as_the_typed_message():
    for frame in FRAMES:
        for t_ns, force in ((5_000_000_001, 10.0), (1, -123.25), (0, 1.0), (7, math.nan),
                            (9, 1e9), (-4_000_000_000, 2.0)):
            msg = msgs.make_force(t_ns, force, frame)
            data = serialize_message(msg)
            assert cdr.wrench_fields(data) is not None
            assert repr(_outcome(msgs.parse_force_data, data)) == \
                repr(_outcome(msgs.parse_force, msg))


def test_sensor_bytes_read_as_the_typed_messages_for_every_frame_and_value():
    # the estimator's inputs: the IMU's vertical specific force, the mocap's altitude
    values = (9.81, -123.25, 0.0, -0.0, math.nan, math.inf, 1e300)
    kinds = set()
    for frame in FRAMES:
        for i, value in enumerate(values):
            t_ns = 5_000_000_001 * i + 1
            imu = msgs.make_imu(t_ns, value, 0.01)
            imu.header.frame_id = frame
            imu.linear_acceleration.x, imu.orientation_covariance[8] = 3.0, 7.0   # not read
            data = serialize_message(imu)
            assert cdr.imu_fields(data) is not None, frame
            assert repr(_outcome(msgs.parse_imu_data, data)) == \
                repr(_outcome(msgs.parse_imu, imu))
            pose = msgs.make_altitude_pose(t_ns, value, frame_id=frame)
            pose.pose.position.x, pose.pose.orientation.z = 2.0, 0.5                # not read
            data = serialize_message(pose)
            assert cdr.pose_fields(data) is not None, frame
            for expected in ('odom', ''):
                typed = _outcome(msgs.parse_altitude_pose, pose, expected)
                assert repr(_outcome(msgs.parse_altitude_pose_data, data, expected)) == \
                    repr(typed)
                kinds.add(typed.split(':')[0] if isinstance(typed, str) else 'accepted')
    assert kinds == {'accepted', 'rejected'}
    imu = serialize_message(msgs.make_imu(1, 9.81))
    pose = serialize_message(msgs.make_altitude_pose(1, 1.0))
    for short in (imu[:-8], imu + bytes(8), b'\x00\x00' + imu[2:], pose):
        assert cdr.imu_fields(short) is None
    for short in (pose[:-8], pose + bytes(8), b'\x00\x00' + pose[2:], imu):
        assert cdr.pose_fields(short) is None


def test_other_encodings_and_sizes_fall_back_to_deserializing():
    state = serialize_message(msgs.make_state(123, 1.5, -0.5, frame_id='odom'))
    force = serialize_message(msgs.make_force(123, 4.0, 'base_link'))
    big_endian = b'\x00\x00' + state[2:]
    for data in (big_endian, state[:-8], state + bytes(8), state[:10], b''):
        assert cdr.odometry_fields(data) is None
    assert cdr.wrench_fields(force[:-1]) is None and cdr.wrench_fields(state) is None
    assert cdr.odometry_fields(force) is None
    bad_utf8 = bytearray(state)
    bad_utf8[16] = 0xff         # the first byte of 'odom'
    assert cdr.odometry_fields(bytes(bad_utf8)) is None
    # The fallback is the typed path: a size the layout does not fit is not misread.
    with pytest.raises(Exception):
        msgs.parse_state_data(state[:-8])
    assert msgs.parse_state_data(state, 'odom') == (123, 1.5, -0.5)


def test_the_loop_messages_types_are_the_ones_read():
    # The layouts above are those of these types: a change of the interface shows here.
    assert len(serialize_message(Odometry())) == 4 + 8 + 4 + 1 + 3 + 4 + 1 + 3 + 8 * 85
    assert len(serialize_message(WrenchStamped())) == 4 + 8 + 4 + 1 + 3 + 8 * 6
    assert len(serialize_message(Imu())) == 4 + 8 + 4 + 1 + 3 + 8 * 37
    assert len(serialize_message(PoseStamped())) == 4 + 8 + 4 + 1 + 3 + 8 * 7
