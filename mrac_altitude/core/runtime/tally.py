"""Counters, values, warnings and errors of one runtime (what a node's diagnostics report)."""

import math
import time
from typing import Callable


class Tally:
    """Counters and flags of one node's runtime; ros.health.Health publishes them."""

    def __init__(self, wall_s: Callable[[], float] = time.monotonic) -> None:
        """Empty tally; ``wall_s`` (s, monotonic) throttles logs and dates processed samples."""
        self.wall_s = wall_s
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
        now = self.wall_s()
        if now - self._logged_at.get(what, -math.inf) >= 1.0:
            self._logged_at[what] = now
            logger.warn(f'rejected {what}: {reason}')

    def sample_processed(self) -> None:
        """Note one state sample answered (for rate and staleness)."""
        self._processed_at = self.wall_s()
        self._processed_since_report += 1

    def report_samples(self, period: float, timeout: float, text: str) -> None:
        """Put the answered-sample rate over ``period`` (s); warn if none within ``timeout``."""
        self.put('rate_hz', round(self._processed_since_report / period, 1))
        self._processed_since_report = 0
        self.warn('state', self.wall_s() - self._processed_at > timeout, text)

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


class NullLog:
    """A logger that drops every line (info, warn, error, as rclpy's logger)."""

    def info(self, text: str, **kwargs) -> None:
        """Drop an info line."""

    def warn(self, text: str, **kwargs) -> None:
        """Drop a warning."""

    def error(self, text: str, **kwargs) -> None:
        """Drop an error."""
