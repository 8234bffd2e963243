"""
The middleware settings the package's processes start with (Fast DDS profile).

Fast DDS 2.14's reliable writers send a heartbeat every 3 s.  A sample dropped
under load (a full shared-memory port or socket buffer on a busy machine) is
only repaired after the next heartbeat, and the reader holds every later
sample of that writer back until then: one topic of a recorder falls seconds
behind the others, and a recorder killed meanwhile loses them.
``config/fastdds_loop.xml`` makes the heartbeat 250 ms (not faster: Fast DDS
2.14's shared-memory transport can hang a writer that keeps sending to a dead
process, eProsima/Fast-DDS#6485); ROS QoS still comes from the code
(RMW_FASTRTPS_USE_QOS_FROM_XML is not set).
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
