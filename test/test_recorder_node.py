"""The recorder as a process: what it writes, how it stops, what it refuses."""

from pathlib import Path
import signal
import subprocess
import sys
import time

from mrac_altitude.ros import messages as msgs, qos
import pytest
from ros_harness import new_domain, Probe, ros_env, stop_processes
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import String
import yaml

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
N = 40


@pytest.fixture
def domain():
    """Give the test its own ROS domain id (the harness's one allocator)."""
    return new_domain()


@pytest.fixture
def procs():
    """Collect the processes of one test, ended by pid: SIGINT, 5 s, then SIGKILL."""
    started = []
    yield started
    stop_processes(started)


def start_recorder(procs, domain: int, tmp_path: Path, *ros_args: str):
    """Start the recorder process with --ros-args; stderr to a log file."""
    log = (tmp_path / f'recorder{len(procs)}.log').open('w')
    p = subprocess.Popen([sys.executable, '-m', 'mrac_altitude', 'recorder', '--ros-args',
                          *ros_args], env=ros_env(domain), cwd=tmp_path, stdout=log,
                         stderr=subprocess.STDOUT, start_new_session=True)
    procs.append(p)
    return p


@pytest.fixture
def pub(domain):
    """Give the test's publishing node."""
    p = Probe(domain, 'test_publisher')
    yield p
    p.close()


def stamp(k: int) -> int:
    """Return the header stamp of the k-th sample."""
    return 1_700_000_000_000_000_000 + k * 4_000_000


def read_bag(path: Path) -> dict:
    """Return topic -> (type, [(bag time, message)]) from the bag, read with rosbags."""
    out = {}
    with AnyReader([path], default_typestore=TS) as reader:
        for conn, t_ns, raw in reader.messages():
            entry = out.setdefault(conn.topic, (conn.msgtype, []))
            assert entry[0] == conn.msgtype
            entry[1].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def record_and_stop(procs, pub, domain, tmp_path, storage, sig, ns=''):
    """Record known messages on several topics, stop with sig, return the bag."""
    bag = tmp_path / f'bag_{storage}'
    args = ['-p', f'output:={bag}', '-p', f'storage:={storage}',
            '-p', 'topics:=[state,thrust/baseline,altitude_setpoint,'
                  'augmenter/adaptation_enabled,plant/mass,late_topic,/diagnostics]']
    if ns:
        args += ['-r', f'__ns:={ns}']
    latched = pub.node.create_publisher(type(msgs.make_bool(True)),
                                        f'{ns}/augmenter/adaptation_enabled',
                                        qos.LATCHED_QOS)
    latched.publish(msgs.make_bool(True))          # before the recorder exists
    rec = start_recorder(procs, domain, tmp_path, *args)
    n = pub.node
    pubs = {
        'state': n.create_publisher(type(msgs.make_state(1, 0.0, 0.0)), f'{ns}/state',
                                    qos.LOOP_QOS),
        'thrust/baseline': n.create_publisher(type(msgs.make_force(1, 0.0, 'x')),
                                              f'{ns}/thrust/baseline', qos.LOOP_QOS),
        'altitude_setpoint': n.create_publisher(type(msgs.make_setpoint(1, 0.0)),
                                                f'{ns}/altitude_setpoint',
                                                qos.SETPOINT_QOS),
        'plant/mass': n.create_publisher(type(msgs.make_float(1.0)), f'{ns}/plant/mass',
                                         qos.TELEMETRY_QOS),
    }
    assert pub.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                          and latched.get_subscription_count() > 0), \
        'recorder did not subscribe:\n' + (tmp_path / 'recorder0.log').read_text()
    # a topic of a type outside the interface, appearing only now: found by the graph poll
    late = n.create_publisher(String, f'{ns}/late_topic', 10)
    assert pub.spin_until(lambda: late.get_subscription_count() > 0), 'late topic missed'
    pub.spin_until(lambda: False, 0.3)
    for k in range(N):
        pubs['state'].publish(msgs.make_state(stamp(k), 0.01 * k, 0.5))
        pubs['thrust/baseline'].publish(msgs.make_force(stamp(k), 14.8 + k, 'base_link'))
        pubs['plant/mass'].publish(msgs.make_float(1.5 + 0.01 * k))
        late.publish(String(data=f'late {k}'))
        if k % 10 == 0:
            pubs['altitude_setpoint'].publish(msgs.make_setpoint(stamp(k), 1.0 + k))
        pub.executor.spin_once(timeout_sec=0.002)
    pub.spin_until(lambda: False, 1.0)                    # let reliable delivery finish
    rec.send_signal(sig)
    assert rec.wait(10.0) == 0, (tmp_path / 'recorder0.log').read_text()
    return bag


@pytest.mark.parametrize('storage,sig', [('mcap', signal.SIGINT),
                                         ('sqlite3', signal.SIGTERM)])
def test_every_message_is_in_the_bag_after_a_signal(procs, pub, domain, tmp_path, storage,
                                                    sig):
    ns = '/uav1' if storage == 'sqlite3' else ''
    t_start = time.time_ns()
    bag = record_and_stop(procs, pub, domain, tmp_path, storage, sig, ns)
    assert (bag / f'{bag.name}.{"mcap" if storage == "mcap" else "db3"}').exists()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    topics = read_bag(bag)
    assert set(topics) == {f'{ns}/{t}' for t in ('state', 'thrust/baseline', 'plant/mass',
                                                 'altitude_setpoint', 'late_topic',
                                                 'augmenter/adaptation_enabled')}
    msgtype, state = topics[f'{ns}/state']
    assert msgtype == 'nav_msgs/msg/Odometry' and len(state) == N
    assert [msgs.stamp_to_ns(m.header.stamp) for _, m in state] == \
        [stamp(k) for k in range(N)]
    assert [m.pose.pose.position.z for _, m in state] == pytest.approx([0.01 * k
                                                                        for k in range(N)])
    assert state[0][1].header.frame_id == 'odom'
    bag_times = [t for t, _ in state]
    assert bag_times == sorted(bag_times) and t_start < bag_times[0] < time.time_ns()
    msgtype, thrust = topics[f'{ns}/thrust/baseline']
    assert msgtype == 'geometry_msgs/msg/WrenchStamped'
    assert [m.wrench.force.z for _, m in thrust] == [14.8 + k for k in range(N)]
    assert [m.data for _, m in topics[f'{ns}/plant/mass'][1]] == pytest.approx(
        [1.5 + 0.01 * k for k in range(N)])
    setpoints = [m.point.z for _, m in topics[f'{ns}/altitude_setpoint'][1]]
    assert setpoints == [1.0, 11.0, 21.0, 31.0]
    assert [m.data for _, m in topics[f'{ns}/late_topic'][1]] == [f'late {k}'
                                                                  for k in range(N)]
    assert topics[f'{ns}/late_topic'][0] == 'std_msgs/msg/String'
    assert [m.data for _, m in topics[f'{ns}/augmenter/adaptation_enabled'][1]] == [True]
    # offered QoS of the publishers, and the RIHS01 hash, in the metadata
    by_name = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    state_meta = by_name[f'{ns}/state']
    assert state_meta['message_count'] == N
    assert state_meta['topic_metadata']['type_description_hash'] == TS.hash_rihs01(
        'nav_msgs/msg/Odometry')
    qos = by_name[f'{ns}/augmenter/adaptation_enabled']['topic_metadata'][
        'offered_qos_profiles'][0]
    assert qos['reliability'] == 'reliable' and qos['durability'] == 'transient_local'
    log = (tmp_path / 'recorder0.log').read_text()
    assert f'{ns}/state: {N}' in log and 'Traceback' not in log


def test_sigterm_mid_stream_leaves_a_readable_bag(procs, pub, domain, tmp_path):
    bag = tmp_path / 'stream'
    rec = start_recorder(procs, domain, tmp_path, '-p', f'output:={bag}')
    p = pub.node.create_publisher(type(msgs.make_state(1, 0.0, 0.0)), 'state',
                                  qos.LOOP_QOS)
    assert pub.spin_until(lambda: p.get_subscription_count() > 0)
    pub.spin_for(1.0)           # the recorder's side of the match completes too (slow machines)
    k = 0
    end = time.monotonic() + 1.0
    while time.monotonic() < end:                        # publishing while it stops
        p.publish(msgs.make_state(stamp(k), 1.0, 0.0))
        k += 1
        pub.executor.spin_once(timeout_sec=0.001)
    rec.send_signal(signal.SIGTERM)
    for _ in range(200):
        p.publish(msgs.make_state(stamp(k), 1.0, 0.0))
        k += 1
    assert rec.wait(10.0) == 0
    state = read_bag(bag)['/state'][1]
    stamps = [msgs.stamp_to_ns(m.header.stamp) for _, m in state]
    assert len(state) > 50 and stamps == sorted(set(stamps))
    assert 'Traceback' not in (tmp_path / 'recorder0.log').read_text()


def test_existing_output_is_never_overwritten(procs, domain, tmp_path):
    out = tmp_path / 'taken'
    out.mkdir()
    (out / 'keep.txt').write_text('precious')
    rec = start_recorder(procs, domain, tmp_path, '-p', f'output:={out}')
    assert rec.wait(15.0) == 2
    log = (tmp_path / 'recorder0.log').read_text()
    assert 'exists already' in log and 'Traceback' not in log
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt']
    assert (out / 'keep.txt').read_text() == 'precious'
    rec2 = start_recorder(procs, domain, tmp_path, '-p', f'output:={tmp_path / "x"}',
                          '-p', 'storage:=rosbag1')
    assert rec2.wait(15.0) != 0 and not (tmp_path / 'x').exists()


def test_an_empty_output_directory_is_recorded_into(procs, domain, tmp_path):
    out = tmp_path / 'empty'
    out.mkdir()
    rec = start_recorder(procs, domain, tmp_path, '-p', f'output:={out}')
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not (out / 'metadata.yaml').exists():
        assert rec.poll() is None, (tmp_path / 'recorder0.log').read_text()
        time.sleep(0.05)
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(10.0) == 0
    assert (out / 'metadata.yaml').exists() and list(out.glob('*.mcap'))
