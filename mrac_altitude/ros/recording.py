"""
Recording plumbing of the recorder node: QoS (rclpy <-> rosbags), message types.

``adapted_qos`` is the subscription QoS rosbag2 adapts to what the publishers
offer; ``qos_to_rosbags`` writes an offered profile into the bag's metadata.
"""

import datetime
import importlib
from pathlib import Path
from typing import List, Optional

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.typesys import get_types_from_msg

from ..core.units import NS_PER_S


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


def register_type(typestore, msgtype: str) -> None:
    """Add a type outside the typestore ('pkg/msg/Name') from its installed .msg file."""
    from ament_index_python.packages import get_package_share_directory
    pkg, kind, name = msgtype.split('/')
    text = (Path(get_package_share_directory(pkg)) / kind / f'{name}.msg').read_text()
    typestore.register(get_types_from_msg(text, msgtype))
