"""QoS of the loop's topics, named once; endpoints without the default event handlers."""

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .topics import (ADAPTATION_ENABLED, DIAGNOSTICS, DISTURBANCE_ESTIMATE,
                     PLANT_APPLIED_ANSWER, PLANT_DISTURBANCE, PLANT_MASS, REFERENCE, SETPOINT,
                     STATE, THRUST_ADAPTIVE, THRUST_BASELINE, THRUST_COMMAND,
                     THRUST_COMMAND_NORMALISED, THRUST_TOTAL,
                     WEIGHTS)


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
    THRUST_COMMAND_NORMALISED: LOOP_QOS,
    REFERENCE: TELEMETRY_QOS, DISTURBANCE_ESTIMATE: TELEMETRY_QOS, WEIGHTS: TELEMETRY_QOS,
    ADAPTATION_ENABLED: LATCHED_QOS, PLANT_MASS: TELEMETRY_QOS,
    PLANT_DISTURBANCE: TELEMETRY_QOS, PLANT_APPLIED_ANSWER: LOOP_QOS,
    DIAGNOSTICS: DIAGNOSTICS_QOS,
}


PUBLISHER_HISTORY = 1000
"""
Writer history (samples) of every stream publisher of the loop.

A reliable KEEP_LAST writer keeps only ``depth`` samples for a reader that has
not acknowledged them yet: with depth 10, a recorder that stalls for 10
samples (an fsync, a garbage collection; at 1 kHz in lockstep that is a few
milliseconds) loses messages.  The writer's depth does not take part in QoS
matching and does not slow the writer, so publishers keep 1000 while the
controllers' subscriptions keep their small queues.

These writers are also transient local: a reader that asks for it (the
recorder does, when every publisher of a topic offers it) gets those last
samples when its match completes late, as it may on a loaded machine after
the flight has started.  Volatile readers (the controllers) match them as
before and get no history.  Latched topics keep depth 1: a late joiner gets
only the latest value.
"""


def publisher_qos(qos: QoSProfile) -> QoSProfile:
    """Return ``qos`` made PUBLISHER_HISTORY deep and transient local, unless latched."""
    if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        return qos
    return QoSProfile(history=qos.history, depth=max(PUBLISHER_HISTORY, qos.depth),
                      reliability=qos.reliability,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def quiet_publisher(node, msg_type, topic: str, qos: QoSProfile):
    """
    Create a publisher without rclpy's default QoS event handlers.

    Its history is deepened by ``publisher_qos`` (a slow reader loses nothing).

    rclpy gives every publisher and subscription incompatible-QoS/type event
    handlers, and each is a waitable the single-threaded executor re-adds to
    its wait set on every spin: with the loop's ~25 endpoints that was a third
    of a lockstep sample's time (the 20 s thesis flight: 31 s -> 21 s here).
    The baseline's two inputs (state, altitude_setpoint), where users connect
    their own nodes, keep them, so a mismatched QoS there is still reported.
    """
    return node.create_publisher(msg_type, topic, publisher_qos(qos),
                                 event_callbacks=PublisherEventCallbacks(
                                     use_default_callbacks=False))


def quiet_subscription(node, msg_type, topic: str, callback, qos: QoSProfile,
                       raw: bool = False):
    """
    Create a subscription without rclpy's default QoS event handlers (see above).

    ``raw``: the callback gets the serialized message (bytes; ``ros.cdr``).
    """
    return node.create_subscription(msg_type, topic, callback, qos,
                                    event_callbacks=SubscriptionEventCallbacks(
                                        use_default_callbacks=False), raw=raw)
