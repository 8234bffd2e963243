"""Bag reading: synthetic bags with known values, real rosbag2 bags, broken inputs."""

from pathlib import Path

from mrac_altitude.core.units import NS_PER_S
from mrac_altitude.io.bags import BagContentError, BagReadError, summarise
from mrac_altitude.io.csvlog import read_csv
from mrac_altitude.io.flight import load_flight
from mrac_altitude.tools import simulate
import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores

REALBAGS = Path(__file__).resolve().parents[1].parent / 'shared' / 'realbags'
REAL = sorted(p for p in REALBAGS.iterdir() if p.is_dir()) if REALBAGS.is_dir() else []
REAL_COUNTS = {
    'challenge_handin_rosbag': 712, 'ros-demo_rosbag': 645, 'ros2_jazzy_tutorial_subset': 2519,
    'rosbag2_mcap_bag_with_topics_and_service_events': 10, 'rosbag2_mcap_cdr_test': 7,
    'rosbag2_mcap_talker': 20, 'rosbag2_sqlite3_cdr_test': 7, 'rosbag2_sqlite3_talker': 20,
    'rosbag2parquet_base_msgs': 3, 'stinger-software_test_bag': 104,
}
"""Messages every real bag yields (its README's counts; the talkers' folders through the file)."""
TS = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_123_456_789
LATENCY_NS = 700_000

SHORT_SCENARIO = """\
duration: 4.0
rate_hz: 250.0
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [2.5, 0.0], [2.5, -50.0]]
adaptation: true
reference_model: thesis
"""


def make_csv(tmp_path: Path, adaptation: str = 'on') -> Path:
    """Simulate the short scenario to a CSV with the simulator command."""
    scenario = tmp_path / 'short.yaml'
    scenario.write_text(SHORT_SCENARIO)
    out = tmp_path / f'sim_{adaptation}.csv'
    assert simulate.main([str(scenario), '--csv', str(out), '--adaptation', adaptation]) == 0
    return out


# --- rosbags messages ---------------------------------------------------------
def _t(ns: int):
    return TS.types['builtin_interfaces/msg/Time'](sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def _header(ns: int, frame: str = 'odom'):
    return TS.types['std_msgs/msg/Header'](stamp=_t(ns), frame_id=frame)


def odometry(ns: int, z: float, vz: float):
    """Make an Odometry with altitude z and vertical speed vz, stamped ns."""
    g = TS.types
    v3 = g['geometry_msgs/msg/Vector3']
    pose = g['geometry_msgs/msg/Pose'](position=g['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=z),
                                       orientation=g['geometry_msgs/msg/Quaternion'](
                                           x=0.0, y=0.0, z=0.0, w=1.0))
    twist = g['geometry_msgs/msg/Twist'](linear=v3(x=0.0, y=0.0, z=vz),
                                         angular=v3(x=0.0, y=0.0, z=0.0))
    return g['nav_msgs/msg/Odometry'](
        header=_header(ns), child_frame_id='base_link',
        pose=g['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=g['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                         covariance=np.zeros(36)))


def wrench(ns: int, fz: float):
    """Make a WrenchStamped with vertical force fz, stamped ns."""
    g = TS.types
    v3 = g['geometry_msgs/msg/Vector3']
    return g['geometry_msgs/msg/WrenchStamped'](
        header=_header(ns, 'base_link'),
        wrench=g['geometry_msgs/msg/Wrench'](force=v3(x=0.0, y=0.0, z=fz),
                                             torque=v3(x=0.0, y=0.0, z=0.0)))


def point(ns: int, z: float):
    """Make a PointStamped altitude setpoint z, stamped ns."""
    g = TS.types
    return g['geometry_msgs/msg/PointStamped'](
        header=_header(ns), point=g['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=z))


def boolean(v: bool):
    """Make a std_msgs/Bool."""
    return TS.types['std_msgs/msg/Bool'](data=bool(v))


def float64(v: float):
    """Make a std_msgs/Float64."""
    return TS.types['std_msgs/msg/Float64'](data=float(v))


TYPES = {
    'state': 'nav_msgs/msg/Odometry', 'augmenter/reference': 'nav_msgs/msg/Odometry',
    'altitude_setpoint': 'geometry_msgs/msg/PointStamped',
    'thrust/baseline': 'geometry_msgs/msg/WrenchStamped',
    'thrust/adaptive': 'geometry_msgs/msg/WrenchStamped',
    'thrust/total': 'geometry_msgs/msg/WrenchStamped',
    'augmenter/disturbance_estimate': 'geometry_msgs/msg/WrenchStamped',
    'plant/disturbance': 'geometry_msgs/msg/WrenchStamped',
    'augmenter/adaptation_enabled': 'std_msgs/msg/Bool', 'plant/mass': 'std_msgs/msg/Float64',
    'other': 'std_msgs/msg/Float64',
}


def write_bag(path: Path, records, storage: str = 'mcap') -> Path:
    """Write (bag_time_ns, topic, message) records; types from TYPES by topic suffix."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    conns = {}
    try:
        for t_ns, topic, msg in sorted(records, key=lambda r: r[0]):
            if topic not in conns:
                msgtype = next(v for k, v in TYPES.items() if topic.endswith('/' + k))
                conns[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(conns[topic], t_ns, TS.serialize_cdr(msg, conns[topic].msgtype))
    finally:
        writer.close()
    return path


def flight_records(cols, ns: str = ''):
    """Return the bag records of a simulated flight as the nodes would publish them (ENU)."""
    stamps = T0_NS + np.round(np.asarray(cols['t']) * NS_PER_S).astype(np.int64)
    recs = []
    last_sp = last_on = None
    for k, s in enumerate(int(x) for x in stamps):
        rx = s + LATENCY_NS
        if cols['setpoint'][k] != last_sp:
            last_sp = cols['setpoint'][k]
            recs.append((rx - 1, f'{ns}/altitude_setpoint', point(s, last_sp)))
        if cols['adaptation_enabled'][k] != last_on:
            last_on = cols['adaptation_enabled'][k]
            recs.append((rx - 1, f'{ns}/augmenter/adaptation_enabled', boolean(last_on > 0.5)))
        recs += [
            (rx, f'{ns}/state', odometry(s, cols['altitude'][k], cols['vertical_speed'][k])),
            (rx, f'{ns}/plant/mass', float64(cols['mass'][k])),
            (rx, f'{ns}/plant/disturbance', wrench(s, cols['disturbance'][k])),
            (rx + 1, f'{ns}/thrust/baseline', wrench(s, cols['thrust_baseline'][k])),
            (rx + 2, f'{ns}/augmenter/reference',
             odometry(s, cols['ref_altitude'][k], cols['ref_vertical_speed'][k])),
            (rx + 2, f'{ns}/augmenter/disturbance_estimate',
             wrench(s, cols['disturbance_estimate'][k])),
            (rx + 3, f'{ns}/thrust/adaptive', wrench(s, cols['thrust_adaptive'][k])),
            (rx + 3, f'{ns}/thrust/total', wrench(s, cols['thrust_total'][k])),
        ]
    return recs


def write_flight_bag(path: Path, cols, ns: str = '', storage: str = 'mcap') -> Path:
    """Write a bag holding a simulated flight on the interface topics."""
    return write_bag(path, flight_records(cols, ns), storage)


# --- tests --------------------------------------------------------------------
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_simulated_flight_round_trips_through_a_namespaced_bag(tmp_path, storage):
    csv_cols = read_csv(make_csv(tmp_path))
    bag = write_flight_bag(tmp_path / 'bag', csv_cols, ns='/uav1', storage=storage)
    calls = []
    cols = load_flight(bag, progress=lambda done, total: calls.append((done, total)))
    assert len(cols['t']) == len(csv_cols['t']) == 1001
    np.testing.assert_allclose(cols['t'], csv_cols['t'], atol=1e-9)
    for name in ('altitude', 'vertical_speed', 'ref_altitude', 'ref_vertical_speed',
                 'thrust_baseline', 'thrust_adaptive', 'thrust_total', 'setpoint', 'mass',
                 'disturbance', 'disturbance_estimate', 'adaptation_enabled'):
        np.testing.assert_array_equal(cols[name], csv_cols[name], err_msg=name)
    # W^T f recomputed from plant/mass, plant/disturbance, state and u_b: same signs and
    # values as the simulator's own (the CSV holds 10 significant digits).
    np.testing.assert_allclose(cols['true_matched_uncertainty'],
                               csv_cols['true_matched_uncertainty'], rtol=1e-8, atol=1e-7)
    # the 50 N push down at t = 2.5 s enters W^T f (up) as a -50 N jump
    k = int(np.searchsorted(cols['t'], 2.5))
    jump = cols['true_matched_uncertainty'][k] - cols['true_matched_uncertainty'][k - 1]
    assert abs(jump + 50.0) < 1.0
    total = calls[-1][1]
    assert total == len(flight_records(csv_cols)) and calls[-1] == (total, total)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls) and len(calls) > 10


def test_a_nominal_model_flight_gives_its_own_true_matched_uncertainty(tmp_path):
    # The nodes' default reference model: W^T f relative to the nominal hover thrust.
    scenario = tmp_path / 'nominal.yaml'
    scenario.write_text(SHORT_SCENARIO.replace('reference_model: thesis', 'reference_model: '
                                               'nominal'))
    out = tmp_path / 'nominal.csv'
    assert simulate.main([str(scenario), '--csv', str(out)]) == 0
    csv_cols = read_csv(out)
    bag = write_flight_bag(tmp_path / 'bag', csv_cols, storage='mcap')
    truth = csv_cols['true_matched_uncertainty']
    nominal = load_flight(bag, reference_model='nominal')['true_matched_uncertainty']
    np.testing.assert_allclose(nominal, truth, rtol=1e-8, atol=1e-7)
    thesis = load_flight(bag)['true_matched_uncertainty']
    assert np.max(np.abs(thesis - truth)) > 1.0          # the other model's design differs
    with pytest.raises(ValueError, match='reference_model'):
        load_flight(bag, reference_model='x')


def test_matching_rules_namespace_choice_and_missing_topics(tmp_path):
    ms = 1_000_000
    state_t = [T0_NS + k * 10 * ms for k in range(5)]          # 0, 10, 20, 30, 40 ms
    recs = [(s + ms, '/a/state', odometry(s, 0.1 * k, -0.5)) for k, s in enumerate(state_t)]
    # fewer state messages under /b: ignored
    recs += [(s + ms, '/b/state', odometry(s, 99.0, 99.0)) for s in state_t[:2]]
    recs += [(T0_NS + 15 * ms, '/b/thrust/baseline', wrench(T0_NS, 99.0))]
    # setpoint stamped 15 ms and 30 ms: held by stamp, back-filled before the first
    recs += [(T0_NS + 16 * ms, '/a/altitude_setpoint', point(T0_NS + 15 * ms, 2.0)),
             (T0_NS + 31 * ms, '/a/altitude_setpoint', point(T0_NS + 30 * ms, 3.0))]
    # u_b stamped 0, 15, 30 ms: equal stamp, else nearest previous
    recs += [(T0_NS + k * ms + 2 * ms, '/a/thrust/baseline', wrench(T0_NS + k * ms, v))
             for k, v in ((0, 1.0), (15, 2.0), (30, 3.0))]
    # u_a from 20 ms on: NaN before
    recs += [(T0_NS + 22 * ms, '/a/thrust/adaptive', wrench(T0_NS + 20 * ms, -4.0))]
    # adaptation (no header): off received at 5 ms, on at 25 ms (bag time); states are
    # received at stamp + 1 ms -> off, off, off, on, on
    recs += [(T0_NS + 5 * ms, '/a/augmenter/adaptation_enabled', boolean(False)),
             (T0_NS + 25 * ms, '/a/augmenter/adaptation_enabled', boolean(True))]
    cols = load_flight(write_bag(tmp_path / 'bag', recs))
    np.testing.assert_allclose(cols['t'], [0.0, 0.01, 0.02, 0.03, 0.04])
    np.testing.assert_allclose(cols['altitude'], [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(cols['vertical_speed'], [-0.5] * 5)
    np.testing.assert_array_equal(cols['setpoint'], [2.0, 2.0, 2.0, 3.0, 3.0])
    np.testing.assert_array_equal(cols['thrust_baseline'], [1.0, 1.0, 2.0, 3.0, 3.0])
    np.testing.assert_array_equal(cols['thrust_adaptive'][:2], [np.nan, np.nan])
    np.testing.assert_array_equal(cols['thrust_adaptive'][2:], [-4.0] * 3)
    np.testing.assert_array_equal(cols['adaptation_enabled'], [0, 0, 0, 1, 1])
    for absent in ('thrust_total', 'ref_altitude', 'mass', 'disturbance',
                   'true_matched_uncertainty', 'disturbance_estimate'):
        assert absent not in cols


def test_bag_without_state_raises_content_error_listing_the_topics(tmp_path):
    recs = [(T0_NS + k, '/other', float64(k)) for k in range(3)]
    recs += [(T0_NS + 5, '/thrust/baseline', wrench(T0_NS, 1.0))]
    bag = write_bag(tmp_path / 'nostate', recs, storage='sqlite3')
    with pytest.raises(BagContentError) as info:
        load_flight(bag)
    text = str(info.value)
    assert 'state' in text.splitlines()[0]
    lines = [line.split() for line in text.splitlines()[1:]]
    assert ['/other', 'std_msgs/msg/Float64', '3'] in lines
    assert ['/thrust/baseline', 'geometry_msgs/msg/WrenchStamped', '1'] in lines
    assert info.value.summary.topics['/other'].count == 3


def test_required_topic_missing_is_a_content_error(tmp_path):
    recs = [(T0_NS + k, '/state', odometry(T0_NS + k, 1.0, 0.0)) for k in range(3)]
    bag = write_bag(tmp_path / 'only_state', recs)
    assert len(load_flight(bag)['t']) == 3
    with pytest.raises(BagContentError, match='altitude_setpoint'):
        load_flight(bag, require=['altitude_setpoint'])


def test_broken_inputs_give_clean_errors(tmp_path):
    good = write_bag(tmp_path / 'good', [(T0_NS, '/state', odometry(T0_NS, 1.0, 0.0))])
    killed = tmp_path / 'killed'
    killed.mkdir()
    data = (good / 'good.mcap').read_bytes()
    (killed / 'killed.mcap').write_bytes(data[:len(data) // 2])   # no footer, no metadata
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'notes.txt').write_text('hello')
    (tmp_path / 'junk.db3').write_bytes(b'\0' * 100)
    for p in (tmp_path / 'missing', killed, tmp_path / 'empty', tmp_path / 'notes.txt',
              tmp_path / 'junk.db3'):
        s = summarise(p)
        assert not s.ok and str(p) in s.error and not s.topics, p
        with pytest.raises(BagReadError):
            load_flight(p)
    assert 'killed before closing' in summarise(killed).error
    # the single storage file of a good bag works too
    assert summarise(good / 'good.mcap').topics['/state'].iterated == 1


@pytest.mark.skipif(not REAL, reason='../shared/realbags not present')
@pytest.mark.parametrize('bag', REAL, ids=[p.name for p in REAL])
def test_real_bags_summarise_and_lack_the_state(bag):
    assert bag.name in REAL_COUNTS, f'{bag.name}: add its message count to REAL_COUNTS'
    s = summarise(bag)
    assert s.ok and s.error is None, s.error
    assert s.topics and all(t.msgtype.count('/') == 2 for t in s.topics.values())
    assert sum(t.iterated for t in s.topics.values()) == REAL_COUNTS[bag.name]
    with pytest.raises(BagContentError) as info:
        load_flight(bag)
    for topic in s.topics:
        assert topic in str(info.value)


@pytest.mark.skipif(not REAL, reason='../shared/realbags not present')
def test_real_bag_counts_match_their_readme():
    s = summarise(REALBAGS / 'ros2_jazzy_tutorial_subset')
    assert s.topics['/turtle1/pose'].iterated == 2501
    assert s.topics['/turtle1/cmd_vel'].msgtype == 'geometry_msgs/msg/Twist'
    talker = summarise(REALBAGS / 'rosbag2_mcap_talker')   # folder yields 0: file fallback
    assert talker.topics['/topic'].iterated == 10
