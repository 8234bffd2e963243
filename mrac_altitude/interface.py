"""
The ROS interface of the loop: QoS, message <-> core values, diagnostics.

Everything here is REP-103 ENU (altitude, speeds and forces positive up) and
SI.  Conversions to the core's NED go through ``core.frames`` only.  Topic
names and types live in ``topics`` (ROS-free) and are re-exported here.
"""

import math
import time
from typing import Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

from .core.design import REGRESSOR_LABELS
from .topics import (ADAPTATION_ENABLED, BODY_FRAME, CLOCK,  # noqa: F401 (re-exported)
                     DIAGNOSTICS, DISTURBANCE_ESTIMATE, PLANT_DISTURBANCE, PLANT_MASS,
                     RECORDER_READY, REFERENCE, SETPOINT, STATE, THRUST_ADAPTIVE,
                     THRUST_BASELINE, THRUST_COMMAND, THRUST_TOTAL, TOPIC_TYPES, WEIGHTS,
                     WORLD_FRAME)


# --- QoS ----------------------------------------------------------------------
def _reliable(depth: int, latched: bool = False) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


LOOP_QOS = _reliable(10)
"""state and thrust/*: reliable, small queue, no history for late joiners."""
SETPOINT_QOS = _reliable(1, latched=True)
"""altitude_setpoint: the latest setpoint reaches a controller that starts late."""
TELEMETRY_QOS = _reliable(10)
"""augmenter/* estimates and plant/* ground truth: reliable, for recording."""
LATCHED_QOS = _reliable(1, latched=True)
"""augmenter/adaptation_enabled: a late subscriber or a bag sees the state."""
DIAGNOSTICS_QOS = _reliable(10)
"""/diagnostics: reliable, as diagnostic_updater publishes."""
CLOCK_QOS = _reliable(1)
"""/clock from the lockstep plant; reliable, compatible with best-effort readers."""


TOPIC_QOS = {
    STATE: LOOP_QOS, SETPOINT: SETPOINT_QOS, THRUST_BASELINE: LOOP_QOS,
    THRUST_ADAPTIVE: LOOP_QOS, THRUST_TOTAL: LOOP_QOS, THRUST_COMMAND: LOOP_QOS,
    REFERENCE: TELEMETRY_QOS, DISTURBANCE_ESTIMATE: TELEMETRY_QOS, WEIGHTS: TELEMETRY_QOS,
    ADAPTATION_ENABLED: LATCHED_QOS, PLANT_MASS: TELEMETRY_QOS,
    PLANT_DISTURBANCE: TELEMETRY_QOS, DIAGNOSTICS: DIAGNOSTICS_QOS,
}


def quiet_publisher(node, msg_type, topic: str, qos: QoSProfile):
    """
    Create a publisher without rclpy's default QoS event handlers.

    rclpy gives every publisher and subscription incompatible-QoS/type event
    handlers, and each is a waitable the single-threaded executor re-adds to
    its wait set on every spin: with the loop's ~25 endpoints that was a third
    of a lockstep sample's time (the 20 s thesis flight: 31 s -> 21 s here).
    The baseline's two inputs (state, altitude_setpoint), where users connect
    their own nodes, keep them, so a mismatched QoS there is still reported.
    """
    return node.create_publisher(msg_type, topic, qos,
                                 event_callbacks=PublisherEventCallbacks(
                                     use_default_callbacks=False))


def quiet_subscription(node, msg_type, topic: str, callback, qos: QoSProfile):
    """Create a subscription without rclpy's default QoS event handlers (see above)."""
    return node.create_subscription(msg_type, topic, callback, qos,
                                    event_callbacks=SubscriptionEventCallbacks(
                                        use_default_callbacks=False))


class RejectedMessage(ValueError):
    """A message refused at a subscription; the text is the reason for diagnostics."""


# --- time ------------------------------------------------------------------
def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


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
            raise RejectedMessage(f'stamped {1e-9 * (t_ns - now_ns):.3f} s in the future')
        if self.last_ns is not None:
            if t_ns == self.last_ns:
                return 'repeat'
            if t_ns < self.last_ns:
                raise RejectedMessage(f'out of order by {1e-9 * (self.last_ns - t_ns):.6f} s')
        return 'new'

    def accept(self, t_ns: int) -> None:
        """Record a processed stamp."""
        self.last_ns = int(t_ns)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# --- message <-> values (ENU) ---------------------------------------------------
def make_state(t_ns: int, altitude: float, vertical_speed: float,
               altitude_var: float = 0.0, speed_var: float = 0.0,
               frame_id: str = WORLD_FRAME, child_frame_id: str = BODY_FRAME) -> Odometry:
    """Odometry with altitude (m, up) and vertical speed (m/s, up) at a sample time."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(t_ns)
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


def receive_state(node, msg: Odometry, gate: StampGate, health: 'Health') -> Optional[tuple]:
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


def make_force(t_ns: int, force_up: float, frame_id: str) -> WrenchStamped:
    """Make a WrenchStamped: vertical force (N, up) stamped with its sample time."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.z = float(force_up)
    return msg


def parse_force(msg: WrenchStamped) -> tuple:
    """Parse a WrenchStamped into (t_ns, force N up); RejectedMessage if non-finite."""
    fz = msg.wrench.force.z
    if not _finite(fz):
        raise RejectedMessage('non-finite force')
    return stamp_to_ns(msg.header.stamp), float(fz)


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
    msg.layout.dim = [MultiArrayDimension(label='g,z,w,u_b,1', size=len(REGRESSOR_LABELS),
                                          stride=len(REGRESSOR_LABELS))]
    msg.data = [float(w) for w in weights]
    return msg


def make_bool(value: bool) -> Bool:
    """std_msgs/Bool."""
    return Bool(data=bool(value))


def make_float(value: float) -> Float64:
    """std_msgs/Float64."""
    return Float64(data=float(value))


# --- diagnostics ---------------------------------------------------------------
class Health:
    """Counters and flags of one node, published as a DiagnosticStatus."""

    def __init__(self, name: str, hardware_id: str) -> None:
        """Health record named ``name`` (the node's fully qualified name)."""
        self.name = name
        self.hardware_id = hardware_id
        self.counters: dict = {}
        self.values: dict = {}
        self.warnings: dict = {}
        self._logged_at: dict = {}
        self._processed_at = -math.inf
        self._processed_since_report = 0

    def count(self, key: str, n: int = 1) -> None:
        """Increase a counter."""
        self.counters[key] = self.counters.get(key, 0) + n

    def put(self, key: str, value) -> None:
        """Set a reported value."""
        self.values[key] = value

    def reject(self, logger, what: str, reason: str) -> None:
        """
        Count and log (at most once a second per input) a rejected message.

        Own throttling rather than the logger's: rclpy's throttle inspects the
        caller's frame on every call, which a flood of bad messages makes costly.
        """
        self.count(f'rejected_{what}')
        self.put('last_rejection', f'{what}: {reason}')
        now = time.monotonic()
        if now - self._logged_at.get(what, -math.inf) >= 1.0:
            self._logged_at[what] = now
            logger.warn(f'rejected {what}: {reason}')

    def sample_processed(self) -> None:
        """Note one state sample answered (for rate and staleness)."""
        self._processed_at = time.monotonic()
        self._processed_since_report += 1

    def report_samples(self, period: float, timeout: float, text: str) -> None:
        """Put the answered-sample rate over ``period`` (s); warn if none within ``timeout``."""
        self.put('rate_hz', round(self._processed_since_report / period, 1))
        self._processed_since_report = 0
        self.warn('state', time.monotonic() - self._processed_at > timeout, text)

    def warn(self, key: str, active: bool, text: str = '') -> None:
        """Raise or clear a warning condition."""
        if active:
            self.warnings[key] = text or key
        else:
            self.warnings.pop(key, None)

    def status(self) -> DiagnosticStatus:
        """Return the current DiagnosticStatus (WARN while any warning is active)."""
        level = DiagnosticStatus.WARN if self.warnings else DiagnosticStatus.OK
        message = '; '.join(self.warnings.values()) if self.warnings else 'OK'
        pairs = [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        pairs += [KeyValue(key=k, value=str(v)) for k, v in sorted(self.values.items())]
        return DiagnosticStatus(level=level, name=self.name, message=message,
                                hardware_id=self.hardware_id, values=pairs)

    def array(self, t_ns: int) -> DiagnosticArray:
        """Return a DiagnosticArray holding this status, stamped t_ns."""
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_stamp(t_ns)
        msg.status = [self.status()]
        return msg
