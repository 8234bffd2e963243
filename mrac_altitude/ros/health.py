"""Counters, values and warnings of one node, published as diagnostic_msgs."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .messages import ns_to_stamp
from ..core.runtime.tally import Tally


class Health(Tally):
    """Counters and flags of one node, published as a DiagnosticStatus."""

    def __init__(self, name: str, hardware_id: str) -> None:
        """Health record named ``name`` (the node's fully qualified name)."""
        super().__init__()
        self.name = name
        self.hardware_id = hardware_id

    def report_publishers(self, node, topic: str, expected: int = 1) -> None:
        """
        Put the nodes publishing ``topic`` and warn when there are more than ``expected``.

        Messages carry no publisher id in rclpy, so a second publisher (a rogue
        node, a second plant) is found in the graph, by node name; called at the
        diagnostics period, not per sample.
        """
        infos = node.get_publishers_info_by_topic(topic)
        names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        key = 'publishers_' + topic.strip('/').replace('/', '_')
        self.put(key, ' '.join(names) or '-')
        self.warn(key, len(names) > expected,
                  f'{len(names)} publishers on {topic}: {", ".join(names)}')

    def status(self) -> DiagnosticStatus:
        """Return the current DiagnosticStatus (ERROR or WARN while any is active)."""
        level = (DiagnosticStatus.ERROR if self.errors else
                 DiagnosticStatus.WARN if self.warnings else DiagnosticStatus.OK)
        active = list(self.errors.values()) + list(self.warnings.values())
        message = '; '.join(active) if active else 'OK'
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
