"""
The package's Fast DDS profile on a live graph: user data over UDP, no shared-memory port.

A process killed while it holds its shared-memory port's mutex blocks every
writer that sends to it (config/fastdds_loop.xml); a participant that opens no
port cannot do that.  The control run (the profile switched off by the user's
empty FASTRTPS_DEFAULT_PROFILES_FILE) shows that the check sees a port when
there is one.
"""

import subprocess
import sys
import time

import pytest
from ros_harness import new_domain, Probe, ros_env, stop_processes
from std_msgs.msg import Float64

pytestmark = pytest.mark.dds

LISTENER = r"""
import os, sys, time
from mrac_altitude.ros.middleware import use_package_dds_profile
use_package_dds_profile()
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('shm_listener')
got = []
node.create_subscription(Float64, 'shm_check', lambda m: got.append(m.data),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 20.0
while len(got) < 3 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
maps = open(f'/proc/{os.getpid()}/maps').read().split()
ports = sorted({w for w in maps if w.startswith('/dev/shm/fastrtps_port')})
print('received', len(got), 'ports', ','.join(ports) or '-', flush=True)
"""


def listen(extra_env: dict) -> str:
    """Run the listener beside a publishing probe (bounded: 30 s); return what it printed."""
    domain = new_domain()
    env = {**ros_env(domain), **extra_env}
    probe = Probe(domain, 'shm_probe')
    pub = probe.node.create_publisher(Float64, 'shm_check', 10)
    proc = subprocess.Popen([sys.executable, '-c', LISTENER], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        while proc.poll() is None and time.monotonic() < deadline:
            pub.publish(Float64(data=1.0))
            probe.spin_for(0.05)
        assert proc.poll() is not None, 'the listener did not finish within 30 s'
        return proc.stdout.read()
    finally:
        stop_processes([proc])
        probe.close()


def test_the_package_profile_sends_user_data_over_udp_and_opens_no_shm_port():
    out = listen({})
    words = out.split()
    assert 'received' in words, out
    assert int(words[words.index('received') + 1]) >= 3, out
    assert words[words.index('ports') + 1] == '-', out


def test_without_the_profile_rmw_opens_a_shm_port_under_localhost():
    out = listen({'FASTRTPS_DEFAULT_PROFILES_FILE': ''})
    words = out.split()
    assert 'ports' in words, out
    assert words[words.index('ports') + 1].startswith('/dev/shm/fastrtps_port'), out
