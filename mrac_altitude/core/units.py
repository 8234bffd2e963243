"""Time units: the one place where seconds meet the integer nanoseconds of ROS stamps."""

NS_PER_S = 1_000_000_000
"""Nanoseconds per second (ROS stamps and clocks count integer nanoseconds)."""


def seconds_to_ns(seconds: float) -> int:
    """Seconds -> integer nanoseconds (rounded to the nearest)."""
    return int(round(seconds * NS_PER_S))


def ns_to_seconds(t_ns: int) -> float:
    """Integer nanoseconds -> seconds."""
    return t_ns / NS_PER_S
