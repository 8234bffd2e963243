"""Counters, values and warnings of one node, published as diagnostic_msgs."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .messages import ns_to_stamp


class Health:
    """Counters and flags of one node, published as a DiagnosticStatus."""

    def __init__(self, name: str, hardware_id: str) -> None:
        """Health record named ``name`` (the node's fully qualified name)."""
        self.name = name
        self.hardware_id = hardware_id
        self.counters: dict = {}
        self.values: dict = {}
        self.warnings: dict = {}
        self.errors: dict = {}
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

    def error(self, key: str, active: bool, text: str = '') -> None:
        """Raise or clear an error condition (ERROR level until cleared)."""
        if active:
            self.errors[key] = text or key
        else:
            self.errors.pop(key, None)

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
