"""
The middleware settings the package's processes start with (Fast DDS profile).

``config/fastdds_loop.xml`` (its comment has the measurements) makes two
choices for every participant of the package:

* user data over UDPv4, never shared memory: in Fast DDS 2.14 a writer that
  sends to the shared-memory port of a process that died (SIGKILL, OOM,
  crash) can block in publish() for ever (a lockstep plant was found in
  SharedMemManager::Port::regenerate_port after a recorder was SIGKILLed,
  eProsima/Fast-DDS#6485).  The profile's default unicast locator is UDPv4,
  which holds also under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, where
  rmw_fastrtps adds the shared-memory transport itself;
* reliable writers heartbeat every 250 ms instead of 3 s: a sample dropped
  under load is repaired only after the next heartbeat, and the reader holds
  every later sample of that writer back until then.

ROS QoS still comes from the code (RMW_FASTRTPS_USE_QOS_FROM_XML is not set).
"""

import os
from typing import MutableMapping, Optional

from .paths import share_file

PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
"""Environment variables through which Fast DDS 2.x finds an XML profile file."""
PROFILE = ('config', 'fastdds_loop.xml')
"""The package's Fast DDS profile, under share/mrac_altitude (or the source tree)."""


def use_package_dds_profile(environ: Optional[MutableMapping[str, str]] = None
                            ) -> Optional[str]:
    """
    Point Fast DDS at the package's profile unless the user chose otherwise.

    Leaves ``environ`` (default: os.environ) alone when a profile variable is
    set already (even empty: the user's choice), when RMW_IMPLEMENTATION names
    another middleware, or when the profile file is missing.  Call it before
    rclpy.init.  Returns the profile path it set, else None.
    """
    env = os.environ if environ is None else environ
    if any(v in env for v in PROFILE_VARIABLES):
        return None
    rmw = env.get('RMW_IMPLEMENTATION', '')
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return None
    path = share_file(*PROFILE)
    if not os.path.isfile(path):
        return None
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path
