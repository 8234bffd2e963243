"""
The recorder under a lockstep flight: SIGKILL, recovery, 1 kHz, disk full, bad output.

Every flight runs the real nodes as processes; an independent subscriber (the
Probe) records the same topics with its reception time, and is the reference
for what the loop published.
"""

import math
import os
from pathlib import Path
import resource
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import PointStamped, WrenchStamped
from mrac_altitude.core.analysis import analyse_flight
from mrac_altitude.core.units import NS_PER_S
from mrac_altitude.io.bags import summarise
from mrac_altitude.io.crash_detection import recovery_reason
from mrac_altitude.io.flight import load_flight
from mrac_altitude.io.recovery import recover_bag
from mrac_altitude.ros import messages as msgs, qos
from mrac_altitude.tools import analyze
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import new_domain, Probe, Processes, ros_env, stop_processes
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import Bool, Float64, Float64MultiArray

pytestmark = [pytest.mark.dds, pytest.mark.slow]

TS = get_typestore(Stores.ROS2_JAZZY)
SCENARIO = """\
duration: 8.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [2.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [4.0, 0.0], [4.0, -50.0]]
adaptation: true
"""
KILLED = (('mcap', 1.6), ('sqlite3', 3.4), ('mcap', 4.6), ('sqlite3', 5.8), ('mcap', 7.0))
"""Storage of each killed recorder and the simulated time (s after the first sample) at which
it is SIGKILLed: five moments over both storages, beside one recorder of each never killed."""
STORAGES = ('mcap', 'sqlite3')
STALL_S = 60.0
"""A flight that publishes no state sample for this long (s, wall time) has hung."""
LOSS_BOUND_S = 1.0
"""The guarantee: at most the last second (wall time) before a kill is lost."""
STAMPED = {'state': Odometry, 'thrust/baseline': WrenchStamped,
           'thrust/adaptive': WrenchStamped, 'thrust/total': WrenchStamped,
           'augmenter/reference': Odometry, 'augmenter/disturbance_estimate': WrenchStamped,
           'plant/disturbance': WrenchStamped, 'altitude_setpoint': PointStamped}
UNSTAMPED = {'plant/mass': Float64, 'augmenter/weights': Float64MultiArray,
             'augmenter/adaptation_enabled': Bool}


class Watch:
    """The independent subscriber: every loop topic with its reception time (monotonic)."""

    def __init__(self, probe: Probe) -> None:
        """Subscribe to every recorded loop topic with a deep queue."""
        from rclpy.qos import HistoryPolicy, QoSProfile
        self.got = {t: [] for t in {**STAMPED, **UNSTAMPED}}
        for topic, kind in {**STAMPED, **UNSTAMPED}.items():
            q = qos.TOPIC_QOS.get(topic, qos.LOOP_QOS)
            deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                              reliability=q.reliability, durability=q.durability)
            store = self.got[topic]
            probe.node.create_subscription(
                kind, topic, lambda m, store=store: store.append((time.monotonic(), m)), deep)


def value(topic: str, msg):
    """Header stamp (ns) of a stamped message, else its data."""
    if topic in STAMPED:
        return msgs.stamp_to_ns(msg.header.stamp)
    return tuple(msg.data) if topic == 'augmenter/weights' else msg.data


def bag_values(bag: Path) -> dict:
    """Topic -> [stamp or data] from a bag, read with rosbags."""
    out = {}
    with AnyReader([bag], default_typestore=TS) as reader:
        for conn, _t, raw in reader.messages():
            topic = conn.topic.lstrip('/')
            if topic not in STAMPED and topic not in UNSTAMPED:
                continue
            m = reader.deserialize(raw, conn.msgtype)
            if topic in STAMPED:
                v = m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec
            else:
                v = tuple(m.data) if topic == 'augmenter/weights' else m.data
            out.setdefault(topic, []).append(v)
    return out


def fly(tmp_path: Path, storages, kill_at=(), scenario: str = SCENARIO):
    """
    Fly the scenario in lockstep with one recorder per storage; SIGKILL recorder k at kill_at[k].

    The recorders after the killed ones are never killed (SIGINT after the
    flight; each must exit 0).  The plant flies on past the scenario's end for
    a while, so no message of the scenario is lost to its exit.  Returns the
    bags, the Watch, per killed recorder (monotonic kill time, state stamp
    then), and the Watch's reception time of the scenario's last state sample.
    """
    recorders = len(storages)
    scenario_file = tmp_path / 'scenario.yaml'
    scenario_file.write_text(scenario)
    duration = float(scenario.split('duration:')[1].split()[0])
    domain = new_domain()
    procs = Processes(domain, tmp_path)
    probe = Probe(domain, 'crash_probe')
    watch = Watch(probe)
    bags = [tmp_path / f'{storage}_{k}' for k, storage in enumerate(storages)]
    kills = {}
    end_rx = None
    try:
        procs.start('baseline', '-p', 'use_sim_time:=true')
        procs.start('augmenter', '-p', 'use_sim_time:=true')
        recs = [procs.start('recorder', '-p', f'output:={bag}', '-p', f'storage:={storage}',
                            '-p', 'use_sim_time:=true', name=f'rec{k}', params_file=False)
                for k, (bag, storage) in enumerate(zip(bags, storages))]
        plant = procs.start('plant', '-p', f'scenario:={scenario_file}',
                            '-p', 'lockstep:=true', '-p', f'wait_subscribers:={3 + recorders}',
                            '-p', 'wait_for_recorder:=true', '-p', 'start_delay:=2.0')
        pending = list(enumerate(kill_at))
        states = watch.got['state']
        deadline = time.monotonic() + 400.0      # a loaded 2-core machine runs slow
        seen, progress_at = 0, time.monotonic()
        while plant.poll() is None and time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.005)
            if len(states) != seen:
                seen, progress_at = len(states), time.monotonic()
            elif states and time.monotonic() - progress_at > STALL_S:
                break                               # stalled: say where, below
            if not states:
                continue
            now_s = (value('state', states[-1][1]) - value('state', states[0][1])) / NS_PER_S
            if pending and now_s >= pending[0][1]:
                k, _ = pending.pop(0)
                recs[k].send_signal(signal.SIGKILL)
                kills[k] = (time.monotonic(), value('state', states[-1][1]))
            if end_rx is None and now_s >= duration:
                end_rx = states[-1][0]
            if now_s >= duration + 0.5:
                break
        assert end_rx is not None and not pending, (
            f'the flight did not reach {duration} s: the probe has {len(states)} state samples '
            f'up to {now_s if states else None} s; kills pending {pending}, plant exit '
            f'{plant.poll()}\n' + procs.stacks())
        for k in range(len(kill_at), recorders):
            recs[k].send_signal(signal.SIGINT)
        for k in range(len(kill_at), recorders):
            assert recs[k].wait(30.0) == 0, procs.log(f'rec{k}')[-3000:]
        logs = {f'rec{k}': procs.log(f'rec{k}') for k in range(recorders)}
    finally:
        procs.close()
        probe.close()
    for log in logs.values():
        assert 'Traceback' not in log, log[-3000:]
    return bags, watch, kills, end_rx


def assert_holds_everything_until(bag: Path, watch: Watch, cutoff: float,
                                  kill_rx: float = None) -> dict:
    """Every message the Watch received up to ``cutoff`` (monotonic) is in the bag."""
    got = bag_values(bag)
    lags = '' if kill_rx is None else '; lost before the kill: ' + lag_text(got, watch, kill_rx)
    for topic in {**STAMPED, **UNSTAMPED}:
        expected = [value(topic, m) for rx, m in watch.got[topic] if rx <= cutoff]
        kept = got.get(topic, [])
        if topic in STAMPED:
            missing = sorted(set(expected) - set(kept))
            assert not missing, (f'{bag.name} {topic}: {len(missing)} of {len(expected)} '
                                 f'messages missing, first at {missing[0]}{lags}')
        else:
            # no stamp: the subscriber's sequence must appear in the bag's, in order (the
            # subscriber itself may miss a message the bag holds, so not as a prefix)
            rest = iter(kept)
            assert all(any(v == w for w in rest) for v in expected), f'{bag.name} {topic}'
            assert len(kept) >= len(expected), f'{bag.name} {topic}'
    return got


def lag_text(got: dict, watch: Watch, kill_rx: float) -> str:
    """Per stamped topic: how long before the kill the Watch got the bag's last message (s)."""
    parts = []
    for topic in STAMPED:
        kept = set(got.get(topic, []))
        rx = [r for r, m in watch.got[topic] if value(topic, m) in kept]
        parts.append(f'{topic} {kill_rx - max(rx):.2f} s' if rx else f'{topic} none')
    return ', '.join(parts)


def _cut(cols: dict, n: int) -> dict:
    return {k: np.asarray(v)[:n] for k, v in cols.items()}


BY_RECEIVE_TIME = ('mass', 'true_matched_uncertainty', 'adaptation_enabled',
                   'w_g', 'w_z', 'w_w', 'w_ub', 'w_1')
"""Columns load_flight aligns by the recorder's receive time (topics without a stamp, and
W^T f from plant/mass): two recorders of one flight may align them a few samples apart
(a sample one of them got only after a repair arrives up to a heartbeat, 0.25 s, late;
in CI the reference bag held the mass step 50 samples early).  Their values are checked
by assert_holds_everything_until; the analysis is compared on everything else."""


def same(a, b) -> bool:
    """Equal metrics (NaN equals NaN), recursively."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def complete_samples(got: dict, state_stamps: list) -> int:
    """Count the samples from the start of the flight for which the bag holds every topic."""
    last = min(max(got[t]) for t in STAMPED if t != 'altitude_setpoint')
    return min(sum(1 for s in sorted(set(state_stamps)) if s <= last),
               len(got['plant/mass']), len(got['augmenter/weights']))


def test_sigkill_at_five_moments_loses_at_most_the_last_second(tmp_path):
    storages = [storage for storage, _ in KILLED] + list(STORAGES)
    bags, watch, kills, end_rx = fly(tmp_path, storages, [at for _, at in KILLED])
    first = value('state', watch.got['state'][0][1])
    references = {}
    for storage, reference in zip(STORAGES, bags[len(KILLED):]):
        assert recovery_reason(reference) is None
        got = assert_holds_everything_until(reference, watch, end_rx)   # every message
        assert sum(len(v) for v in got.values()) > 8 * 250 * 9
        references[storage] = load_flight(reference)
    lines = []
    for k, (storage, _) in enumerate(KILLED):
        bag, (kill_rx, kill_stamp) = bags[k], kills[k]
        assert recovery_reason(bag), f'{bag.name}: a killed recording must need recovery'
        report = recover_bag(bag)
        got = assert_holds_everything_until(report.output, watch, kill_rx - LOSS_BOUND_S,
                                            kill_rx)
        assert got['state'][0] == first
        kept_s = (max(got['state']) - first) / NS_PER_S
        lines.append(f'{storage} kill at {(kill_stamp - first) / NS_PER_S:.2f} s: kept '
                     f'{report.messages} messages, state up to {kept_s:.2f} s')
        # analysis of the kept part equals that of the uninterrupted bag, same samples
        cols, ref_cols = load_flight(report.output), references[storage]
        n = complete_samples(got, got['state'])
        assert n > 0.5 * len(cols['t']) and n <= len(ref_cols['t'])
        kept_cols = {**_cut(cols, n), **{c: _cut(ref_cols, n)[c] for c in BY_RECEIVE_TIME}}
        assert same(analyse_flight(kept_cols), analyse_flight(_cut(ref_cols, n))), k
    print('\n' + '\n'.join(lines))
    # the CLI: refused with the command named, analysed with --recover
    for k in (0, 1):                    # one killed bag of each storage
        out = tmp_path / f'analysis_{k}'
        assert analyze.main([str(bags[k]), '--out', str(out)]) == 2
        assert analyze.main([str(bags[k]), '--out', str(out), '--recover']) == 0
        assert (out / 'metrics.json').exists() and (out / 'recovered').is_dir()


def test_recorder_keeps_every_message_of_a_1khz_lockstep_flight(tmp_path):
    scenario = SCENARIO.replace('duration: 8.0', 'duration: 2.5').replace('rate_hz: 250.0',
                                                                          'rate_hz: 1000.0')
    bags, watch, _, end_rx = fly(tmp_path, STORAGES, scenario=scenario)
    for bag in bags:                    # one recorder of each storage
        got = assert_holds_everything_until(bag, watch, end_rx)
        # stamps and counts equal the subscriber's over the flight (the bag may hold
        # more copies of a sample, the lockstep plant's retries)
        for topic in STAMPED:
            seen = [value(topic, m) for rx, m in watch.got[topic] if rx <= end_rx]
            kept = [v for v in got[topic] if v <= max(seen)]
            assert set(kept) == set(seen) and len(kept) >= len(seen), (bag.name, topic)
        assert len({s for s in got['state'] if s <= NS_PER_S + 2.5 * NS_PER_S}) == 2501
        for topic in UNSTAMPED:       # one per sample: as many as there are samples
            if topic != 'augmenter/adaptation_enabled':
                assert len(got[topic]) >= len({v for v in got['state']
                                               if v <= NS_PER_S + 2.5 * NS_PER_S}), topic


def _limit_file_size(limit: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)    # so write() fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_disk_full_closes_the_bag_with_what_fits(tmp_path, storage):
    domain = new_domain()
    bag = tmp_path / 'full'
    log = (tmp_path / 'recorder.log').open('w')
    rec = subprocess.Popen(
        [sys.executable, '-m', 'mrac_altitude', 'recorder', '--ros-args', '-p',
         f'output:={bag}', '-p', f'storage:={storage}', '-p', 'topics:=[state]', '-p',
         'flush_period:=0.1'], env=ros_env(domain), stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True, preexec_fn=_limit_file_size(400_000))
    probe = Probe(domain, 'full_probe')
    try:
        pub = probe.node.create_publisher(Odometry, 'state', qos.LOOP_QOS)
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 30.0)
        probe.spin_for(1.0)         # let the recorder's side of the match complete too
        k = 0
        deadline = time.monotonic() + 60.0
        while rec.poll() is None and time.monotonic() < deadline:
            pub.publish(msgs.make_state(NS_PER_S + k * 4_000_000, 0.001 * k, 0.0))
            k += 1
            probe.executor.spin_once(timeout_sec=0.0005)
        assert rec.wait(10.0) == 1
    finally:
        probe.close()
        stop_processes([rec])
    text = (tmp_path / 'recorder.log').read_text()
    cause = 'File too large' if storage == 'mcap' else 'SQLITE_'      # EFBIG as SQLite says it
    assert 'recording stopped' in text and cause in text, text[-2000:]
    assert 'Traceback' not in text, text[-2000:]
    s = summarise(bag)
    assert s.ok and recovery_reason(bag) is None, s.error
    n = s.topics['/state'].iterated
    assert 100 < n < k and s.topics['/state'].count == n
    stamps = bag_values(bag)['state']
    assert stamps == [NS_PER_S + i * 4_000_000 for i in range(n)]      # a clean prefix
    assert sum(f.stat().st_size for f in bag.iterdir()) < 2 * 400_000


def test_unwritable_output_unknown_storage_and_bad_topics_are_one_line_errors(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    domain = new_domain()
    for args, code, words in (
            (['-p', f'output:={blocker / "bag"}'], 1, 'cannot create'),
            (['-p', 'output:=/proc/mrac_no_such/bag'], 1, 'cannot create'),
            (['-p', f'output:={tmp_path / "x"}', '-p', 'storage:=rosbag1'], 2,
             "storage 'rosbag1' is not one of mcap, sqlite3"),
            (['-p', f'output:={tmp_path / "x"}', '-p', 'topics:=[]'], 2,
             'topics: names no topic'),
            (['-p', f'output:={tmp_path / "x"}', '-p', 'topics:=5'], 2,
             "bad parameter: Trying to set parameter 'topics'")):
        p = subprocess.run([sys.executable, '-m', 'mrac_altitude', 'recorder', '--ros-args',
                            *args], env=ros_env(domain), capture_output=True, text=True,
                           timeout=60, start_new_session=True)
        out = p.stdout + p.stderr
        assert p.returncode == code, out
        assert words in out and 'Traceback' not in out, out
        assert len([line for line in out.splitlines() if line.strip()]) == 1, out
    assert not (tmp_path / 'x').exists()
    assert os.listdir(tmp_path) == ['file']
