"""
Messages of the loop <-> core values, REP-103 ENU and SI; stamps <-> nanoseconds.

Conversions to the core's NED go through ``core.frames`` only.
"""

import math
from typing import Optional, Union

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, TimeReference
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

from . import cdr
from .topics import BODY_FRAME, WORLD_FRAME
from ..core.design import REGRESSOR_LABELS
from ..core.intake import (check_stamp, check_value, offer_state, StateIntake, StateSample,
                           THRUST_LIMIT)
from ..core.units import NS_PER_S


class RejectedMessage(ValueError):
    """A message refused at a subscription; the text is the reason for diagnostics."""


# --- time ------------------------------------------------------------------
def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(t_ns // NS_PER_S), nanosec=int(t_ns % NS_PER_S))


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# --- message <-> values (ENU) ---------------------------------------------------
def _stamp(msg, t_ns: int) -> None:
    """Set msg.header.stamp to ``t_ns`` in place."""
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = divmod(int(t_ns), NS_PER_S)


def make_state(t_ns: int, altitude: float, vertical_speed: float,
               altitude_var: float = 0.0, speed_var: float = 0.0,
               frame_id: str = WORLD_FRAME, child_frame_id: str = BODY_FRAME,
               out: Optional[Odometry] = None) -> Odometry:
    """
    Odometry with altitude (m, up) and vertical speed (m/s, up) at a sample time.

    ``out``: a message to fill in place and return (a node's per-sample path
    reuses one message per publisher rather than building a new one).
    """
    msg = Odometry() if out is None else out
    _stamp(msg, t_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.z = float(altitude)
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.z = float(vertical_speed)
    msg.pose.covariance[14] = float(altitude_var)
    msg.twist.covariance[14] = float(speed_var)
    return msg


def parse_state(msg: Odometry, frame_id: str = WORLD_FRAME) -> tuple:
    """Odometry -> (t_ns, altitude m, vertical speed m/s); RejectedMessage if unusable."""
    return _state(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                  msg.pose.pose.position.z, msg.twist.twist.linear.z, frame_id)


def _state(t_ns: int, frame: str, alt: float, vz: float, frame_id: str) -> tuple:
    if frame_id and frame != frame_id:
        raise RejectedMessage(f"frame_id '{frame}', expected '{frame_id}'")
    if not _finite(alt, vz):
        raise RejectedMessage('non-finite altitude or vertical speed')
    return t_ns, float(alt), float(vz)


def parse_state_data(data: bytes, frame_id: str = WORLD_FRAME) -> tuple:
    """``parse_state`` of a serialized Odometry (a raw subscription's message)."""
    fields = cdr.odometry_fields(data)
    if fields is None:
        return parse_state(deserialize_message(data, Odometry), frame_id)
    return _state(*fields, frame_id)


def receive_state(node, msg: Union[Odometry, bytes], intake: StateIntake,
                  health) -> Optional[StateSample]:
    """
    Parse one state message (or its serialized bytes) and pass it through a StateIntake.

    Returns the accepted StateSample (kind NEW or REPEAT), or None after counting
    and logging (throttled) a rejection; a re-anchor is logged with its reason.
    """
    try:
        parse = parse_state_data if isinstance(msg, bytes) else parse_state
        t_ns, altitude, speed = parse(msg, node.get_parameter('state_frame').value)
    except RejectedMessage as exc:
        intake.refused()
        health.reject(node.get_logger(), 'state', str(exc))
        return None
    return offer_state(intake, t_ns, altitude, speed, node.get_clock().now().nanoseconds,
                       health, node.get_logger())


def make_imu(t_ns: int, specific_force_up: float, variance: float = 0.0,
             frame_id: str = BODY_FRAME, out: Optional[Imu] = None) -> Imu:
    """
    Make (or fill ``out``) an Imu: the vertical specific force (m/s^2, up) at a sample time.

    REP-145: linear_acceleration is the specific force in a body-level ENU frame,
    +GRAVITY up at rest.  Only z is measured: orientation and angular velocity
    are marked unknown (covariance[0] = -1), x and y read 0.
    """
    msg = Imu() if out is None else out
    _stamp(msg, t_ns)
    msg.header.frame_id = frame_id
    msg.orientation.w = 1.0
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration.z = float(specific_force_up)
    msg.linear_acceleration_covariance[8] = float(variance)
    return msg


def parse_imu(msg: Imu) -> tuple:
    """Imu -> (t_ns, vertical specific force m/s^2 up); RejectedMessage if not finite."""
    return _imu(stamp_to_ns(msg.header.stamp), msg.linear_acceleration.z)


def _imu(t_ns: int, f: float) -> tuple:
    if not _finite(f):
        raise RejectedMessage('non-finite linear_acceleration.z')
    return t_ns, float(f)


def parse_imu_data(data: bytes) -> tuple:
    """``parse_imu`` of a serialized Imu (a raw subscription's message)."""
    fields = cdr.imu_fields(data)
    if fields is None:
        return parse_imu(deserialize_message(data, Imu))
    return _imu(fields[0], fields[2])


def make_altitude_pose(t_ns: int, altitude: float, frame_id: str = WORLD_FRAME,
                       out: Optional[PoseStamped] = None) -> PoseStamped:
    """Make (or fill ``out``) a PoseStamped: the motion capture's altitude (m, up)."""
    msg = PoseStamped() if out is None else out
    _stamp(msg, t_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.z = float(altitude)
    msg.pose.orientation.w = 1.0
    return msg


def parse_altitude_pose(msg: PoseStamped, frame_id: str = WORLD_FRAME) -> tuple:
    """Parse a PoseStamped into (t_ns, altitude m up); RejectedMessage if unusable."""
    return _altitude(stamp_to_ns(msg.header.stamp), msg.header.frame_id, msg.pose.position.z,
                     frame_id)


def _altitude(t_ns: int, frame: str, z: float, frame_id: str) -> tuple:
    if frame_id and frame != frame_id:
        raise RejectedMessage(f"frame_id '{frame}', expected '{frame_id}'")
    if not _finite(z):
        raise RejectedMessage('non-finite altitude')
    return t_ns, float(z)


def parse_altitude_pose_data(data: bytes, frame_id: str = WORLD_FRAME) -> tuple:
    """``parse_altitude_pose`` of a serialized PoseStamped (a raw subscription's message)."""
    fields = cdr.pose_fields(data)
    if fields is None:
        return parse_altitude_pose(deserialize_message(data, PoseStamped), frame_id)
    return _altitude(*fields, frame_id)


def make_force(t_ns: int, force_up: float, frame_id: str,
               out: Optional[WrenchStamped] = None) -> WrenchStamped:
    """Make (or fill ``out``) a WrenchStamped: vertical force (N, up) at its sample time."""
    msg = WrenchStamped() if out is None else out
    _stamp(msg, t_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.z = float(force_up)
    return msg


def parse_force(msg: WrenchStamped, limit: float = THRUST_LIMIT) -> tuple:
    """
    Parse a WrenchStamped into (t_ns, force N up).

    RejectedMessage if the force is not finite within +-``limit`` N or the stamp
    is zero or negative.
    """
    return _force(stamp_to_ns(msg.header.stamp), msg.wrench.force.z, limit)


def _force(t_ns: int, force: float, limit: float) -> tuple:
    reason = check_value('force', force, limit) or check_stamp(t_ns, 0, 0)
    if reason:
        raise RejectedMessage(reason)
    return t_ns, float(force)


def parse_force_data(data: bytes, limit: float = THRUST_LIMIT) -> tuple:
    """``parse_force`` of a serialized WrenchStamped (a raw subscription's message)."""
    fields = cdr.wrench_fields(data)
    if fields is None:
        return parse_force(deserialize_message(data, WrenchStamped), limit)
    return _force(*fields, limit)


def make_time_reference(t_ns: int, ref_ns: int, source: str,
                        out: Optional[TimeReference] = None) -> TimeReference:
    """Make (or fill ``out``) a TimeReference: stamp t_ns, time_ref ref_ns, source a label."""
    msg = TimeReference() if out is None else out
    _stamp(msg, t_ns)
    ref = msg.time_ref
    ref.sec, ref.nanosec = divmod(int(ref_ns), NS_PER_S)
    msg.source = source
    return msg


def make_setpoint(t_ns: int, altitude: float) -> PointStamped:
    """Make a PointStamped altitude setpoint (m, up) in the world frame."""
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.point.z = float(altitude)
    return msg


def parse_setpoint(msg: PointStamped, frame_id: str = WORLD_FRAME) -> tuple:
    """Parse a PointStamped into (t_ns, altitude m); RejectedMessage if unusable."""
    if frame_id and msg.header.frame_id not in (frame_id, ''):
        raise RejectedMessage(f"frame_id '{msg.header.frame_id}', expected '{frame_id}'")
    z = msg.point.z
    if not _finite(z):
        raise RejectedMessage('non-finite setpoint')
    return stamp_to_ns(msg.header.stamp), float(z)


def make_weights(weights, out: Optional[Float64MultiArray] = None) -> Float64MultiArray:
    """Make What a Float64MultiArray (or refill ``out``, one made here); dim names the order."""
    msg = out
    if msg is None:
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=','.join(REGRESSOR_LABELS),
                                              size=len(REGRESSOR_LABELS),
                                              stride=len(REGRESSOR_LABELS))]
    msg.data = [float(w) for w in weights]
    return msg


def make_bool(value: bool) -> Bool:
    """std_msgs/Bool."""
    return Bool(data=bool(value))


def make_float(value: float, out: Optional[Float64] = None) -> Float64:
    """std_msgs/Float64 (or ``out`` refilled)."""
    if out is None:
        return Float64(data=float(value))
    out.data = float(value)
    return out
