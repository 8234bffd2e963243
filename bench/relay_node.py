"""
Bare rclpy relay of the loop's three hops, no maths: the reference for loop_latency.py.

    python bench/relay_node.py plant --rate 250     # Odometry on state, stamped now
    python bench/relay_node.py baseline             # state -> thrust/baseline, same stamp
    python bench/relay_node.py augmenter            # state + thrust/baseline -> thrust/adaptive
    python bench/relay_node.py plant --lockstep --samples 5001   # next state once both answered
    python bench/relay_node.py composed --lockstep [--record BAG]  # all three in one process

Same topics, types and QoS (qos.LOOP_QOS) as the real nodes, the same
spin (node_main.run), the same subscriptions on the hops the loop uses (the
relay plant takes both answers and keeps the latest, like the plant), and
nothing else: no parameters, telemetry, diagnostics or computation.  With
``--lockstep`` the plant publishes sample k+1 as soon as both answers to sample
k are in (republishing a sample unanswered for 0.2 s), like the lockstep
plant, and ends after ``--samples``; ``composed`` runs the three roles (and, with
``--record``, the package's recorder of the three topics) in one process on one
executor, like ``mrac_altitude loop``.  The relay plant logs its first and last
sample, so a benchmark can time the flight.
"""

import argparse
import sys
import time
from typing import Dict, List, Optional

from geometry_msgs.msg import WrenchStamped
from mrac_altitude.nodes.main import finish, run
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

LOCKSTEP_T0_NS = 1_000_000_000
PERIOD_NS = 4_000_000


def _answer(stamp) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = topics.BODY_FRAME
    return msg


class RelayPlant(Node):
    """Publish Odometry on state at the rate, stamped with the clock; keep the answers."""

    def __init__(self, rate_hz: float, lockstep: bool = False, samples: int = 0,
                 wait_recorder: bool = False) -> None:
        """Start the timer at ``rate_hz`` (or, in lockstep, once both relays listen)."""
        super().__init__('relay_plant')
        self.latest: Dict[str, Optional[WrenchStamped]] = {
            topics.THRUST_BASELINE: None, topics.THRUST_ADAPTIVE: None}
        self.pub_state = self.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
        for topic in self.latest:
            self.create_subscription(WrenchStamped, topic,
                                     lambda msg, topic=topic: self._keep(topic, msg),
                                     qos.LOOP_QOS)
        self.lockstep, self.samples, self.k = lockstep, samples, -1
        self.recorder_ready = not wait_recorder
        if wait_recorder:
            self.create_subscription(Bool, topics.RECORDER_READY, self._on_ready,
                                     qos.LATCHED_QOS)
        self.published_at = 0.0
        if lockstep:
            self.create_timer(0.02, self._watchdog)
        else:
            self.create_timer(1.0 / rate_hz, self._tick)

    def _on_ready(self, msg: Bool) -> None:
        self.recorder_ready = self.recorder_ready or msg.data

    def _keep(self, topic: str, msg: WrenchStamped) -> None:
        self.latest[topic] = msg
        if self.lockstep and self.k >= 0:
            t_ns = LOCKSTEP_T0_NS + self.k * PERIOD_NS
            if all(m is not None and msgs.stamp_to_ns(m.header.stamp) == t_ns
                   for m in self.latest.values()):
                if self.k + 1 >= self.samples:
                    self.get_logger().info(f'relay finished after {self.k + 1} samples')
                    finish(self, 0)
                    return
                self.k += 1
                self._publish()

    def _watchdog(self) -> None:
        if self.k < 0:
            if self.pub_state.get_subscription_count() >= 2 and self.recorder_ready:
                self.k = 0
                self.get_logger().info('relay first sample')
                self._publish()
        elif time.monotonic() - self.published_at > 0.2:
            self._publish()

    def _publish(self) -> None:
        msg = Odometry()
        msg.header.stamp = msgs.ns_to_stamp(LOCKSTEP_T0_NS + self.k * PERIOD_NS)
        msg.header.frame_id = topics.WORLD_FRAME
        msg.child_frame_id = topics.BODY_FRAME
        self.published_at = time.monotonic()
        self.pub_state.publish(msg)

    def _tick(self) -> None:
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = topics.WORLD_FRAME
        msg.child_frame_id = topics.BODY_FRAME
        self.pub_state.publish(msg)


class RelayBaseline(Node):
    """Answer every state with a WrenchStamped on thrust/baseline of the same stamp."""

    def __init__(self) -> None:
        """Wire state -> thrust/baseline."""
        super().__init__('relay_baseline')
        self.pub = self.create_publisher(WrenchStamped, topics.THRUST_BASELINE, qos.LOOP_QOS)
        self.create_subscription(Odometry, topics.STATE, self._on_state, qos.LOOP_QOS)

    def _on_state(self, msg: Odometry) -> None:
        self.pub.publish(_answer(msg.header.stamp))


class RelayAugmenter(Node):
    """Answer a stamp on thrust/adaptive once its state and its thrust/baseline are both in."""

    LIMIT = 50

    def __init__(self) -> None:
        """Wire state + thrust/baseline -> thrust/adaptive."""
        super().__init__('relay_augmenter')
        self.pending: Dict[str, dict] = {'state': {}, 'baseline': {}}
        self.done_ns = -1
        self.pub = self.create_publisher(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
        self.create_subscription(Odometry, topics.STATE,
                                 lambda msg: self._on('state', msg), qos.LOOP_QOS)
        self.create_subscription(WrenchStamped, topics.THRUST_BASELINE,
                                 lambda msg: self._on('baseline', msg), qos.LOOP_QOS)

    def _on(self, what: str, msg) -> None:
        t_ns = msgs.stamp_to_ns(msg.header.stamp)
        if t_ns <= self.done_ns:
            return
        self.pending[what][t_ns] = msg.header.stamp
        other = self.pending['baseline' if what == 'state' else 'state']
        if t_ns in other:
            self.pub.publish(_answer(msg.header.stamp))
            self.done_ns = t_ns
            for pending in self.pending.values():
                for t in [t for t in pending if t <= t_ns]:
                    del pending[t]
        for pending in self.pending.values():
            while len(pending) > self.LIMIT:
                del pending[min(pending)]


def main(args: Optional[List[str]] = None) -> int:
    """Run one relay role until Ctrl-C."""
    parser = argparse.ArgumentParser(prog='relay_node', description=__doc__.split('\n')[1])
    parser.add_argument('role', choices=('plant', 'baseline', 'augmenter', 'composed'))
    parser.add_argument('--rate', type=float, default=250.0, help='plant rate (Hz)')
    parser.add_argument('--lockstep', action='store_true', help='next state once answered')
    parser.add_argument('--samples', type=int, default=5001, help='lockstep samples')
    parser.add_argument('--record', help='composed: also record the three topics here')
    parser.add_argument('--wait-recorder', action='store_true',
                        help='plant: start once a recorder reports recorder/ready')
    ns, ros_args = parser.parse_known_args(args)

    def plant():
        return RelayPlant(ns.rate, ns.lockstep, ns.samples,
                          wait_recorder=ns.wait_recorder or bool(ns.record))

    def composed():
        nodes = []
        if ns.record:
            from mrac_altitude.nodes.recorder import RecorderNode
            nodes.append(RecorderNode(parameter_overrides=[
                Parameter('output', value=ns.record),
                Parameter('topics', value=list(RECORDED))]))
        return nodes + [RelayBaseline(), RelayAugmenter(), plant()]
    make = {'plant': plant, 'baseline': RelayBaseline, 'augmenter': RelayAugmenter,
            'composed': composed}[ns.role]
    argv = sys.argv[:1] if args is None else ['relay_node']
    return run(make, argv + ros_args)


RECORDED = (topics.STATE, topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE)
"""What the relay's recorder records (the relay has no other topics)."""


if __name__ == '__main__':
    raise SystemExit(main())
