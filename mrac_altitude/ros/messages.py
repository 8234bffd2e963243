"""
Messages of the loop <-> core values, REP-103 ENU and SI; stamps <-> nanoseconds.

Conversions to the core's NED go through ``core.frames`` only.
"""

import math
from typing import Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

from .topics import BODY_FRAME, WORLD_FRAME
from ..core.design import REGRESSOR_LABELS
from ..core.units import NS_PER_S, ns_to_seconds


class RejectedMessage(ValueError):
    """A message refused at a subscription; the text is the reason for diagnostics."""


# --- time ------------------------------------------------------------------
def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(t_ns // NS_PER_S), nanosec=int(t_ns % NS_PER_S))


class StampGate:
    """
    Orders samples by stamp: rejects out-of-order and future stamps.

    ``check`` returns 'new' for a sample to process and 'repeat' for the same
    stamp as the last accepted one (a retry: answer it again, do not
    integrate); anything else raises RejectedMessage.
    """

    def __init__(self, max_future_ns: int) -> None:
        """Accept stamps at most ``max_future_ns`` ahead of the node's clock."""
        self.max_future_ns = int(max_future_ns)
        self.last_ns: Optional[int] = None

    def check(self, t_ns: int, now_ns: int) -> str:
        """Classify a stamp against the last accepted one and the clock."""
        if t_ns <= 0:
            raise RejectedMessage('zero or negative stamp')
        if now_ns > 0 and t_ns > now_ns + self.max_future_ns:
            raise RejectedMessage(f'stamped {ns_to_seconds(t_ns - now_ns):.3f} s in the future')
        if self.last_ns is not None:
            if t_ns == self.last_ns:
                return 'repeat'
            if t_ns < self.last_ns:
                late = ns_to_seconds(self.last_ns - t_ns)
                raise RejectedMessage(f'out of order by {late:.6f} s')
        return 'new'

    def accept(self, t_ns: int) -> None:
        """Record a processed stamp."""
        self.last_ns = int(t_ns)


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
    if frame_id and msg.header.frame_id != frame_id:
        raise RejectedMessage(f"frame_id '{msg.header.frame_id}', expected '{frame_id}'")
    alt = msg.pose.pose.position.z
    vz = msg.twist.twist.linear.z
    if not _finite(alt, vz):
        raise RejectedMessage('non-finite altitude or vertical speed')
    return stamp_to_ns(msg.header.stamp), float(alt), float(vz)


def receive_state(node, msg: Odometry, gate: StampGate, health) -> Optional[tuple]:
    """
    Parse and order one state message for a controller node.

    Returns (kind, t_ns, altitude, speed), kind 'new' or 'repeat' (see
    StampGate), or None after counting and logging a rejection.
    """
    try:
        t_ns, altitude, speed = parse_state(msg, node.get_parameter('state_frame').value)
        return gate.check(t_ns, node.get_clock().now().nanoseconds), t_ns, altitude, speed
    except RejectedMessage as exc:
        health.reject(node.get_logger(), 'state', str(exc))
        return None


def make_force(t_ns: int, force_up: float, frame_id: str,
               out: Optional[WrenchStamped] = None) -> WrenchStamped:
    """Make (or fill ``out``) a WrenchStamped: vertical force (N, up) at its sample time."""
    msg = WrenchStamped() if out is None else out
    _stamp(msg, t_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.z = float(force_up)
    return msg


def parse_force(msg: WrenchStamped) -> tuple:
    """Parse a WrenchStamped into (t_ns, force N up); RejectedMessage if non-finite."""
    fz = msg.wrench.force.z
    if not _finite(fz):
        raise RejectedMessage('non-finite force')
    return stamp_to_ns(msg.header.stamp), float(fz)


def make_time_reference(t_ns: int, ref_ns: int, source: str) -> TimeReference:
    """Make a TimeReference: header stamp t_ns, time_ref ref_ns, source a short label."""
    msg = TimeReference()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.time_ref = ns_to_stamp(ref_ns)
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


def make_weights(weights) -> Float64MultiArray:
    """Make What a Float64MultiArray; the dim label names the regressor order."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=','.join(REGRESSOR_LABELS),
                                          size=len(REGRESSOR_LABELS),
                                          stride=len(REGRESSOR_LABELS))]
    msg.data = [float(w) for w in weights]
    return msg


def make_bool(value: bool) -> Bool:
    """std_msgs/Bool."""
    return Bool(data=bool(value))


def make_float(value: float) -> Float64:
    """std_msgs/Float64."""
    return Float64(data=float(value))
