"""
The few fields the loop reads from its serialized state, thrust and sensor messages (CDR).

A typed subscription makes a Python message of every nested part of every
sample (nav_msgs/Odometry: about 20 objects and two 36-float arrays, some
50 us a message; geometry_msgs/WrenchStamped about 20 us), of which the loop
reads a stamp, a frame and one or two floats.  The nodes' loop subscriptions
are raw instead, and these functions read those fields straight from the
bytes: little-endian plain CDR (encapsulation CDR_LE, what rmw_fastrtps
sends), with its alignment (4 for strings, 8 for float64).  Anything else
(another encapsulation, a size that does not fit the layout, a frame that is
not UTF-8) gives None, and the caller deserializes the message as before, so
what is accepted or refused, and why, does not change.

Offsets are counted from the end of the 4-byte encapsulation header.
"""

import struct
from typing import Optional, Tuple

from ..core.units import NS_PER_S

CDR_LE = b'\x00\x01'
"""Encapsulation identifier of little-endian plain CDR (the first two bytes)."""
_HEADER = 4
_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_FLOAT64 = struct.Struct('<d')
_ODOMETRY_TAIL = 8 * (7 + 36 + 6 + 36)
"""Bytes after the aligned start of the pose: pose, its covariance, twist, covariance."""
_POSITION_Z = 16
_LINEAR_Z = 8 * (7 + 36) + 16
_WRENCH_TAIL = 8 * 6
_FORCE_Z = 16
_IMU_TAIL = 8 * (4 + 9 + 3 + 9 + 3 + 9)
"""Bytes after the aligned orientation: it, angular velocity, linear acceleration, each
with its 3x3 covariance."""
_IMU_ACCELERATION_Z = 8 * (4 + 9 + 3 + 9 + 2)
_POSE_TAIL = 8 * 7
_POSE_Z = 16


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _string(data: bytes, offset: int) -> Optional[Tuple[str, int]]:
    """Return (text, offset after it) of the CDR string at ``offset``, or None."""
    offset = _align(offset, 4)
    if _HEADER + offset + 4 > len(data):
        return None
    (length,) = _UINT32.unpack_from(data, _HEADER + offset)
    start = _HEADER + offset + 4
    end = start + length
    if length < 1 or end > len(data) or data[end - 1] != 0:
        return None
    try:
        text = data[start:end - 1].decode('utf-8')
    except UnicodeDecodeError:
        return None
    return text, offset + 4 + length


def _header(data: bytes) -> Optional[Tuple[int, str, int]]:
    """Return (stamp ns, frame_id, offset after it) of a std_msgs/Header first, or None."""
    if len(data) < _HEADER + 12 or data[:2] != CDR_LE:
        return None
    sec, nanosec = _STAMP.unpack_from(data, _HEADER)
    frame = _string(data, 8)
    if frame is None:
        return None
    return sec * NS_PER_S + nanosec, frame[0], frame[1]


def odometry_fields(data: bytes) -> Optional[Tuple[int, str, float, float]]:
    """
    Read a serialized nav_msgs/Odometry: (stamp ns, frame_id, position.z, twist.linear.z).

    None where the bytes are not the plain little-endian layout of exactly one
    Odometry (the caller then deserializes them).
    """
    head = _header(data)
    if head is None:
        return None
    t_ns, frame, offset = head
    child = _string(data, offset)
    if child is None:
        return None
    pose = _HEADER + _align(child[1], 8)
    if pose + _ODOMETRY_TAIL != len(data):
        return None
    return (t_ns, frame, _FLOAT64.unpack_from(data, pose + _POSITION_Z)[0],
            _FLOAT64.unpack_from(data, pose + _LINEAR_Z)[0])


def wrench_fields(data: bytes) -> Optional[Tuple[int, float]]:
    """
    Read a serialized geometry_msgs/WrenchStamped: (stamp ns, wrench.force.z).

    None where the bytes are not the plain little-endian layout of exactly one
    WrenchStamped.
    """
    fields = _float_after_header(data, _WRENCH_TAIL, _FORCE_Z)
    return None if fields is None else (fields[0], fields[2])


def _float_after_header(data: bytes, tail: int, at: int) -> Optional[Tuple[int, str, float]]:
    """(stamp ns, frame_id, the float64 ``at`` bytes into a ``tail``-byte body), or None."""
    head = _header(data)
    if head is None:
        return None
    t_ns, frame, offset = head
    body = _HEADER + _align(offset, 8)
    if body + tail != len(data):
        return None
    return t_ns, frame, _FLOAT64.unpack_from(data, body + at)[0]


def imu_fields(data: bytes) -> Optional[Tuple[int, str, float]]:
    """
    Read a serialized sensor_msgs/Imu: (stamp ns, frame_id, linear_acceleration.z).

    None where the bytes are not the plain little-endian layout of exactly one Imu.
    """
    return _float_after_header(data, _IMU_TAIL, _IMU_ACCELERATION_Z)


def pose_fields(data: bytes) -> Optional[Tuple[int, str, float]]:
    """
    Read a serialized geometry_msgs/PoseStamped: (stamp ns, frame_id, position.z).

    None where the bytes are not the plain little-endian layout of exactly one PoseStamped.
    """
    return _float_after_header(data, _POSE_TAIL, _POSE_Z)
