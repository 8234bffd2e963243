"""
Bare rclpy relay of the loop's three hops, no maths: the reference for loop_latency.py.

    python bench/relay_node.py plant --rate 250     # Odometry on state, stamped now
    python bench/relay_node.py baseline             # state -> thrust/baseline, same stamp
    python bench/relay_node.py augmenter            # state + thrust/baseline -> thrust/adaptive

Same topics, types and QoS (qos.LOOP_QOS) as the real nodes, the same
spin (node_main.run), the same subscriptions on the hops the loop uses (the
relay plant takes both answers and keeps the latest, like the plant), and
nothing else: no parameters, telemetry, diagnostics or computation.
"""

import argparse
import sys
from typing import Dict, List, Optional

from geometry_msgs.msg import WrenchStamped
from mrac_altitude.nodes.main import run
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
from rclpy.node import Node


def _answer(stamp) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = topics.BODY_FRAME
    return msg


class RelayPlant(Node):
    """Publish Odometry on state at the rate, stamped with the clock; keep the answers."""

    def __init__(self, rate_hz: float) -> None:
        """Start the timer at ``rate_hz``."""
        super().__init__('relay_plant')
        self.latest: Dict[str, Optional[WrenchStamped]] = {
            topics.THRUST_BASELINE: None, topics.THRUST_ADAPTIVE: None}
        self.pub_state = self.create_publisher(Odometry, topics.STATE, qos.LOOP_QOS)
        for topic in self.latest:
            self.create_subscription(WrenchStamped, topic,
                                     lambda msg, topic=topic: self._keep(topic, msg),
                                     qos.LOOP_QOS)
        self.create_timer(1.0 / rate_hz, self._tick)

    def _keep(self, topic: str, msg: WrenchStamped) -> None:
        self.latest[topic] = msg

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
    parser.add_argument('role', choices=('plant', 'baseline', 'augmenter'))
    parser.add_argument('--rate', type=float, default=250.0, help='plant rate (Hz)')
    ns, ros_args = parser.parse_known_args(args)
    make = {'plant': lambda: RelayPlant(ns.rate), 'baseline': RelayBaseline,
            'augmenter': RelayAugmenter}[ns.role]
    return run(make, sys.argv[:1] + ros_args)


if __name__ == '__main__':
    raise SystemExit(main())
