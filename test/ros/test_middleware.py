"""The package's Fast DDS profile: chosen only when the user chose none, and valid."""

from pathlib import Path
import xml.etree.ElementTree as ET

from mrac_altitude.ros.middleware import PROFILE, use_package_dds_profile
from mrac_altitude.ros.paths import share_file

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_the_profile_is_set_when_the_user_set_none():
    env = {}
    path = use_package_dds_profile(env)
    assert path and Path(path).is_file() and path.endswith('fastdds_loop.xml')
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': path}
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    assert use_package_dds_profile(env) == path


def test_a_users_profile_or_another_middleware_is_left_alone():
    for env in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'},
                {'FASTDDS_DEFAULT_PROFILES_FILE': ''},
                {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        before = dict(env)
        assert use_package_dds_profile(env) is None
        assert env == before


def test_the_profile_sets_a_250_ms_heartbeat_and_udp_only_user_data():
    root = ET.parse(share_file(*PROFILE)).getroot()
    writers = root.findall('p:publisher', NS)
    assert len(writers) == 1 and writers[0].get('is_default_profile') == 'true'
    period = writers[0].find('p:times/p:heartbeatPeriod', NS)
    seconds = int(period.find('p:sec', NS).text) + 1e-9 * int(period.find('p:nanosec', NS).text)
    assert seconds == 0.25
    participant = root.find('p:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    assert participant.find('p:rtps/p:builtinTransports', NS).text == 'UDPv4'
    # user data over UDPv4 whatever the transports (rmw_fastrtps adds shared memory
    # under LOCALHOST): one locator, kind udpv4, no address or port (any, default)
    locators = participant.findall('p:rtps/p:defaultUnicastLocatorList/p:locator', NS)
    assert [[c.tag.split('}')[1] for c in loc] for loc in locators] == [['udpv4']]
    assert len(locators[0].find('p:udpv4', NS)) == 0
    assert participant.find('p:rtps/p:builtin', NS) is None      # Fast DDS's lease times
    # nothing that would override the QoS the code sets
    assert root.find('.//p:qos', NS) is None and root.find('.//p:topic', NS) is None
