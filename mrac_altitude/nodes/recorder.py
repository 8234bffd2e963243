"""
Recorder node: the loop's topics into a rosbag2 bag (MCAP or SQLite3).

    python -m mrac_altitude recorder --ros-args -p output:=BAG -p storage:=mcap

Subscribes to every interface topic (relative names, so a namespace moves
them; ``/diagnostics`` stays global) as serialized messages and writes them
with rosbags, stamped with the node clock at reception (``use_sim_time``
respected).  Topics that appear later are subscribed when the 0.5 s graph
poll finds them.  SIGINT / SIGTERM close the bag with every message received.

Crash safety (``io.bag_writer.DurableWriter``): every ``flush_period`` of wall
time (0.25 s by default, at most 1 s) the bag is synced (MCAP chunk closed and
fsync-ed, SQLite3 transaction committed) and metadata.yaml refreshed, so a
SIGKILL or a power cut loses at most the last ``flush_period`` of messages
received (plus what DDS still queues for a recorder that lags: the default
leaves 0.75 s of the 1 s guarantee for that); the bag's connections are
created once every topic has a publisher, before the flight, not at each
topic's first message;
``recover`` rebuilds a readable bag from what is left.  A storage that fills up
(ENOSPC, a file-size limit) ends the recording: the bag is closed with what was
durable, the error logged, exit code 1.
"""

from collections import Counter
from pathlib import Path
import sys
import time
from typing import Dict, List, Optional

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.rosbag2 import WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import Bool

from .main import EXIT_BAD_INPUT, EXIT_COULD_NOT_START, NodeStartError, run
from ..io.bag_writer import BagWriteError, DurableWriter
from ..io.outputs import check_bag_output, OutputError
from ..ros.qos import LATCHED_QOS
from ..ros.recording import (adapted_qos, default_output, message_class, qos_to_rosbags,
                             register_type)
from ..ros.topics import RECORDER_READY, TOPIC_TYPES

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
GRAPH_POLL_S = 0.5
RECORD_DEPTH = 1000
"""Subscription queue depth: rides out stalls (first-message set-up, disk) without loss."""
BAG_VERSION = 9
FLUSH_PERIOD_S = 0.25
"""Default wall time between syncs of the bag: the most a crash can lose."""


class RecorderError(NodeStartError):
    """A configuration the recorder refuses (the message says why)."""


class RecorderNode(Node):
    """Record the configured topics into one bag until shut down."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, open the bag and subscribe to the known topics."""
        super().__init__('recorder', **kwargs)
        try:
            output, storage, topics = self._declare_parameters()
        except ParameterException as exc:
            raise RecorderError(f'bad parameter: {exc}', EXIT_BAD_INPUT) from exc
        if not topics:
            raise RecorderError('topics: names no topic; give at least one (default: every '
                                'topic of the interface)', EXIT_BAD_INPUT)
        if storage not in STORAGES:
            raise RecorderError(f"storage '{storage}' is not one of {', '.join(STORAGES)}",
                                EXIT_BAD_INPUT)
        self.path = Path(output or default_output()).absolute()
        try:
            check_bag_output(self.path)
        except OutputError as exc:
            raise RecorderError(str(exc), EXIT_BAD_INPUT) from None
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        # name in the bag -> type ('pkg/msg/Name'), None until discovered on the graph
        self._wanted: Dict[str, Optional[str]] = {}
        for name in topics:
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as exc:  # noqa: B902 - rclpy raises several types here
                raise RecorderError(f"topics: invalid topic name '{name}': {exc}",
                                    EXIT_BAD_INPUT) from exc
            self._wanted[resolved] = TOPIC_TYPES.get(name)
        self._subs: Dict[str, object] = {}
        self._ready = False
        self._pub_ready = self.create_publisher(Bool, RECORDER_READY, LATCHED_QOS)
        self._connections: Dict[str, object] = {}
        self._skipped: set = set()
        self.counts: Counter = Counter()
        self.error: Optional[str] = None
        self.sync_seconds: List[float] = []
        try:
            self._writer: Optional[DurableWriter] = DurableWriter(
                self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
            self._writer.open()
        except (WriterError, BagWriteError, OSError) as exc:
            raise RecorderError(f'cannot create {self.path}: {exc}',
                                EXIT_COULD_NOT_START) from exc
        self._next_sync = time.monotonic() + self.flush_period
        try:
            self.get_logger().info(f'recording {len(self._wanted)} topics to {self.path} '
                                   f'({storage}, synced every {self.flush_period:g} s)')
            self._poll_graph()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._graph_timer = self.create_timer(GRAPH_POLL_S, self._poll_graph, clock=steady)
            self._sync_timer = self.create_timer(self.flush_period, self._sync, clock=steady)
        except BaseException:
            self.close()        # e.g. a signal during start-up: still a valid (empty) bag
            raise

    def _declare_parameters(self) -> tuple:
        """
        Declare every parameter; returns (output, storage, topics).

        ParameterDescriptor directly rather than ros.params.declare, which imports
        the design (scipy): seconds of start-up a recorder must not spend.
        """
        output = self.declare_parameter('output', '', ParameterDescriptor(
            description='bag folder to create (default: rosbag2_<date-time> in the current '
                        'directory); an existing path is refused', read_only=True)).value
        storage = self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description="storage format: 'mcap' or 'sqlite3'", read_only=True,
            additional_constraints="'mcap' or 'sqlite3'")).value
        topics = self.declare_parameter('topics', list(TOPIC_TYPES), ParameterDescriptor(
            description='topics to record, resolved in the node namespace; types of '
                        'topics outside the interface come from the graph',
            read_only=True)).value
        flush = ParameterDescriptor(
            description='sync the bag (MCAP chunk closed and fsync-ed, SQLite3 commit) and '
                        'refresh metadata.yaml this often (s, wall time): the most a crash '
                        'loses', read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=1.0, step=0.0)])
        self.flush_period = self.declare_parameter('flush_period', FLUSH_PERIOD_S,
                                                   flush).value
        return output, storage, topics

    def _poll_graph(self) -> None:
        """Subscribe to configured topics: known types at once, others once discovered."""
        self._announce_ready()
        pending = [t for t in self._wanted if t not in self._subs and t not in self._skipped]
        if not pending:
            return
        graph = None
        for topic in pending:
            # subscribe once a publisher is on the graph, with the QoS it offers: the loop's
            # publishers keep their last samples for a late joiner (transient local), so a
            # match that completes after the flight's first sample still records it
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue
            msgtype = self._wanted[topic]
            if msgtype is None:
                if graph is None:       # only for types not known from the interface
                    graph = dict(self.get_topic_names_and_types())
                types = graph.get(topic)
                if not types:
                    continue
                msgtype = self._wanted[topic] = types[0]
            qos = adapted_qos(offered)
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self.get_logger().error(f'{topic}: type {msgtype} unavailable ({exc}); '
                                        'not recorded')
                self._skipped.add(topic)
                continue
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
            # the bag's connections now, before the flight, not at each topic's first message:
            # that costs milliseconds per topic, a backlog a crash early in a flight would lose
            for topic in list(self._subs):
                self._ensure_connection(topic)
            self._ready = True
            self._pub_ready.publish(Bool(data=True))
            self.get_logger().info(f'all {len(self._subs)} topics have a publisher')

    def _connection(self, topic: str):
        """Bag connection of a topic, added with the QoS its publishers offer."""
        msgtype = self._wanted[topic]
        offered = [qos_to_rosbags(i.qos_profile)
                   for i in self.get_publishers_info_by_topic(topic)]
        if not offered:
            offered = [qos_to_rosbags(self._subs[topic].qos_profile)]
        if msgtype not in self._typestore.fielddefs:
            register_type(self._typestore, msgtype)
        msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
        return self._writer.add_connection(topic, msgtype, msgdef=msgdef,
                                           rihs01=self._typestore.hash_rihs01(msgtype),
                                           offered_qos_profiles=offered)

    def _ensure_connection(self, topic: str):
        """Return the topic's bag connection, added if new; None if its type is unrecordable."""
        conn = self._connections.get(topic)
        if conn is not None or topic in self._skipped:
            return conn
        try:
            conn = self._connections[topic] = self._connection(topic)
        except BagWriteError as exc:
            self._stop_on_storage_error(exc)
        except Exception as exc:  # noqa: B902 - one bad type must not stop recording
            self.get_logger().error(f'{topic}: cannot record {self._wanted[topic]}: '
                                    f'{exc}')
            self.destroy_subscription(self._subs.pop(topic))
            self._skipped.add(topic)
        return conn

    def _on_message(self, topic: str, data: bytes) -> None:
        """Write one serialized message (the subscription callback)."""
        if self._writer is not None:
            self._write(topic, data)

    def _write(self, topic: str, data: bytes) -> None:
        """Write one serialized message, stamped with the node clock now; sync when due."""
        stamp = self.get_clock().now().nanoseconds
        conn = self._connections.get(topic) or self._ensure_connection(topic)
        if conn is None:
            return
        try:
            self._writer.write(conn, stamp, data)
        except BagWriteError as exc:
            self._stop_on_storage_error(exc)
        self.counts[topic] += 1
        if time.monotonic() >= self._next_sync:
            self._sync()

    def _sync(self) -> None:
        """Make the bag durable up to now (timer, and from the message path when due)."""
        if self._writer is None:
            return
        self._next_sync = time.monotonic() + self.flush_period
        t0 = time.perf_counter()
        synced = False
        try:
            synced = self._writer.sync()
        except BagWriteError as exc:
            self._stop_on_storage_error(exc)
        if synced:
            self.sync_seconds.append(time.perf_counter() - t0)

    def _stop_on_storage_error(self, exc: BagWriteError) -> None:
        """Storage refused a write (disk full): close with what is durable, exit 1."""
        self.error = str(exc)
        self.get_logger().error(f'recording stopped: {exc}')
        self.close()
        raise SystemExit(EXIT_COULD_NOT_START)

    def close(self) -> None:
        """Close the bag (idempotent) and log the messages per topic."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except BagWriteError as exc:
            self.get_logger().error(str(exc))
        kept = {c.topic: writer.counts[c.id] for c in writer.connections}
        per_topic = ', '.join(f'{t}: {n}' for t, n in sorted(kept.items())) or 'none'
        received = sum(self.counts.values())
        lost = (f'; {received - sum(kept.values())} of {received} received messages did '
                f'not fit ({self.error})' if self.error else '')
        syncs, fsyncs = self.sync_seconds, writer.fsync_seconds
        timing = (f'; {len(syncs)} syncs, mean {1e3 * sum(syncs) / len(syncs):.1f} ms, '
                  f'max {1e3 * max(syncs):.1f} ms' if syncs else '')
        if fsyncs:
            timing += (f'; background fsync + metadata: mean '
                       f'{1e3 * sum(fsyncs) / len(fsyncs):.1f} ms, max {1e3 * max(fsyncs):.1f} ms')
        self.get_logger().info(f'closed {self.path}: {sum(kept.values())} messages '
                               f'({per_topic}){lost}{timing}')


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude recorder`: record until SIGINT / SIGTERM."""
    return run(RecorderNode, args, 'recorder')


if __name__ == '__main__':
    sys.exit(main())
