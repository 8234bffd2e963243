"""
Recorder node: the loop's topics into a rosbag2 bag (MCAP or SQLite3).

    python -m mrac_altitude.recorder_node --ros-args -p output:=BAG -p storage:=mcap

Subscribes to every interface topic (relative names, so a namespace moves
them; ``/diagnostics`` stays global) as serialized messages and writes them
with rosbags, stamped with the node clock at reception (``use_sim_time``
respected).  Topics that appear later are subscribed when the 0.5 s graph
poll finds them.  SIGINT / SIGTERM close the bag with every message received.
"""

from collections import Counter
import datetime
import importlib
from pathlib import Path
import sys
from typing import Dict, List, Optional

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from std_msgs.msg import Bool

from .main import NodeStartError, run
from ..core.units import NS_PER_S
from ..ros.qos import LATCHED_QOS, LOOP_QOS, TOPIC_QOS
from ..ros.topics import RECORDER_READY, TOPIC_TYPES

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
GRAPH_POLL_S = 0.5
RECORD_DEPTH = 1000
"""Subscription queue depth: rides out stalls (first-message set-up, disk) without loss."""
BAG_VERSION = 9


class RecorderError(NodeStartError):
    """A configuration the recorder refuses (the message says why)."""


def default_output(now: Optional[datetime.datetime] = None) -> str:
    """Return rosbag2's default bag folder name, rosbag2_YYYY_MM_DD-HH_MM_SS."""
    return (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def _qos_time(duration) -> QosTime:
    return QosTime(*divmod(int(duration.nanoseconds), NS_PER_S))


def qos_to_rosbags(q: QoSProfile) -> Qos:
    """RCL QoS profile -> rosbags Qos (written as rosbag2's offered_qos_profiles)."""
    return Qos(QosHistory[q.history.name], int(q.depth), QosReliability[q.reliability.name],
               QosDurability[q.durability.name], _qos_time(q.deadline), _qos_time(q.lifespan),
               QosLiveliness[q.liveliness.name], _qos_time(q.liveliness_lease_duration),
               bool(q.avoid_ros_namespace_conventions))


def adapted_qos(offered: List[QoSProfile]) -> QoSProfile:
    """Subscription QoS matching every offered profile (as rosbag2 adapts it)."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def message_class(msgtype: str):
    """Return the Python class of 'pkg/msg/Name'."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class RecorderNode(Node):
    """Record the configured topics into one bag until shut down."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, open the bag and subscribe to the known topics."""
        super().__init__('recorder', **kwargs)
        output = self.declare_parameter('output', '', ParameterDescriptor(
            description='bag folder to create (default: rosbag2_<date-time> in the current '
                        'directory); an existing path is refused', read_only=True)).value
        storage = self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description="storage format: 'mcap' or 'sqlite3'", read_only=True)).value
        topics = self.declare_parameter('topics', list(TOPIC_TYPES), ParameterDescriptor(
            description='topics to record, resolved in the node namespace; types of '
                        'topics outside the interface come from the graph',
            read_only=True)).value
        if storage not in STORAGES:
            raise RecorderError(f"storage '{storage}' is not one of {', '.join(STORAGES)}")
        self.path = Path(output or default_output()).absolute()
        if self.path.exists() or self.path.is_symlink():
            raise RecorderError(f'output {self.path} exists already; not overwriting it')
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        # name in the bag -> (type or None until discovered, subscription QoS or None)
        self._wanted: Dict[str, tuple] = {}
        for name in topics:
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as exc:  # noqa: B902 - rclpy raises several types here
                raise RecorderError(f"topics: invalid topic name '{name}': {exc}") from exc
            self._wanted[resolved] = (TOPIC_TYPES.get(name), TOPIC_QOS.get(name))
        self._subs: Dict[str, object] = {}
        self._ready = False
        self._pub_ready = self.create_publisher(Bool, RECORDER_READY, LATCHED_QOS)
        self._connections: Dict[str, object] = {}
        self._skipped: set = set()
        self.counts: Counter = Counter()
        try:
            self._writer: Optional[Writer] = Writer(self.path, version=BAG_VERSION,
                                                    storage_plugin=STORAGES[storage])
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecorderError(f'cannot create {self.path}: {exc}') from exc
        try:
            self.get_logger().info(f'recording {len(self._wanted)} topics to {self.path} '
                                   f'({storage})')
            self._poll_graph()
            self._graph_timer = self.create_timer(
                GRAPH_POLL_S, self._poll_graph, clock=Clock(clock_type=ClockType.STEADY_TIME))
        except BaseException:
            self.close()        # e.g. a signal during start-up: still a valid (empty) bag
            raise

    def _poll_graph(self) -> None:
        """Subscribe to configured topics: known types at once, others once discovered."""
        self._announce_ready()
        pending = [t for t in self._wanted if t not in self._subs and t not in self._skipped]
        if not pending:
            return
        graph = None
        for topic in pending:
            msgtype, qos = self._wanted[topic]
            if msgtype is None:
                if graph is None:       # only for types not known from the interface
                    graph = dict(self.get_topic_names_and_types())
                types = graph.get(topic)
                if not types:
                    continue
                msgtype = types[0]
                qos = adapted_qos([i.qos_profile
                                   for i in self.get_publishers_info_by_topic(topic)])
                self._wanted[topic] = (msgtype, qos)
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self.get_logger().error(f'{topic}: type {msgtype} unavailable ({exc}); '
                                        'not recorded')
                self._skipped.add(topic)
                continue
            qos = qos or LOOP_QOS
            deep = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                              depth=max(RECORD_DEPTH, qos.depth),
                              reliability=qos.reliability, durability=qos.durability)
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, topic=topic: self._on_message(topic, data),
                deep, raw=True)

    def _announce_ready(self) -> None:
        """Publish recorder/ready (latched) once every topic has a matched publisher."""
        if self._ready or not self._subs or len(self._subs) + len(self._skipped) < len(
                self._wanted):
            return
        if all(sub.get_publisher_count() >= 1 for sub in self._subs.values()):
            self._ready = True
            self._pub_ready.publish(Bool(data=True))
            self.get_logger().info(f'all {len(self._subs)} topics have a publisher')

    def _connection(self, topic: str):
        """Bag connection of a topic, added at its first message with the offered QoS."""
        msgtype, qos = self._wanted[topic]
        offered = [qos_to_rosbags(i.qos_profile)
                   for i in self.get_publishers_info_by_topic(topic)]
        if not offered:
            offered = [qos_to_rosbags(self._subs[topic].qos_profile)]
        if msgtype not in self._typestore.fielddefs:
            self._register(msgtype)
        msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
        return self._writer.add_connection(topic, msgtype, msgdef=msgdef,
                                           rihs01=self._typestore.hash_rihs01(msgtype),
                                           offered_qos_profiles=offered)

    def _register(self, msgtype: str) -> None:
        """Add a type outside the Jazzy typestore from its installed .msg file."""
        from ament_index_python.packages import get_package_share_directory
        pkg, kind, name = msgtype.split('/')
        text = (Path(get_package_share_directory(pkg)) / kind / f'{name}.msg').read_text()
        self._typestore.register(get_types_from_msg(text, msgtype))

    def _on_message(self, topic: str, data: bytes) -> None:
        """Write one serialized message, stamped with the node clock now."""
        if self._writer is None:
            return
        stamp = self.get_clock().now().nanoseconds
        conn = self._connections.get(topic)
        if conn is None:
            try:
                conn = self._connections[topic] = self._connection(topic)
            except Exception as exc:  # noqa: B902 - one bad type must not stop recording
                self.get_logger().error(f'{topic}: cannot record {self._wanted[topic][0]}: '
                                        f'{exc}')
                self.destroy_subscription(self._subs[topic])
                self._skipped.add(topic)
                return
        self._writer.write(conn, stamp, data)
        self.counts[topic] += 1

    def close(self) -> None:
        """Close the bag (idempotent) and log the messages per topic."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close()
        per_topic = ', '.join(f'{t}: {n}' for t, n in sorted(self.counts.items())) or 'none'
        self.get_logger().info(f'closed {self.path}: {sum(self.counts.values())} messages '
                               f'({per_topic})')


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude recorder`: record until SIGINT / SIGTERM."""
    return run(RecorderNode, args, 'recorder')


if __name__ == '__main__':
    sys.exit(main())
