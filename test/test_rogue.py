"""
A rogue node during a flight: future-stamped answers, an ahead-of-time state, a 1e300 setpoint.

In lockstep the flight must still equal the offline simulator to 1e-6 m; in real
time the peak deviation after the thesis's 50 N step must stay within 10 % of a
clean real-time run; the rogue publisher must show in /diagnostics by name.
"""

import os

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from mrac_altitude.core.frames import ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.units import seconds_to_ns
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_harness import new_domain, Probe, Processes
from std_msgs.msg import Bool

pytestmark = [pytest.mark.dds, pytest.mark.slow]

SCENARIO = """\
duration: {duration}
rate_hz: {rate}
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [{step}, 0.0], [{step}, -50.0]]
"""
FAR_FUTURE = 2 ** 31 - 1       # s: the largest stamp a builtin_interfaces/Time can hold
ROGUE = 'rogue'


@pytest.fixture
def graph(tmp_path):
    """Yield processes and a rogue probe node on a fresh domain; everything ended afterwards."""
    domain = new_domain()
    procs = Processes(domain, tmp_path)
    probe = Probe(domain, name=ROGUE)
    yield procs, probe, tmp_path
    probe.close()
    procs.close()


class Rogue:
    """The attacks, published from the probe node (so /diagnostics must name it)."""

    def __init__(self, probe: Probe, ns: str = '') -> None:
        node = probe.node
        self.state = node.create_publisher(Odometry, ns + '/' + topics.STATE, qos.LOOP_QOS)
        self.baseline = node.create_publisher(WrenchStamped, ns + '/' + topics.THRUST_BASELINE,
                                              qos.LOOP_QOS)
        self.adaptive = node.create_publisher(WrenchStamped, ns + '/' + topics.THRUST_ADAPTIVE,
                                              qos.LOOP_QOS)
        self.setpoint = node.create_publisher(PointStamped, ns + '/' + topics.SETPOINT,
                                              qos.SETPOINT_QOS)
        self.stamps = set()

    def matched(self) -> bool:
        """Whether the loop's subscribers matched every rogue publisher (writer side)."""
        return (self.state.get_subscription_count() >= 2           # baseline, augmenter
                and self.baseline.get_subscription_count() >= 2     # plant, augmenter
                and self.adaptive.get_subscription_count() >= 1     # plant
                and self.setpoint.get_subscription_count() >= 1)    # baseline

    def unmatched(self, procs: Processes) -> str:
        """Failure message: the subscribers each rogue publisher has, and the nodes' logs."""
        counts = {p.topic_name: p.get_subscription_count()
                  for p in (self.state, self.baseline, self.adaptive, self.setpoint)}
        return f'the rogue was never matched within 60 s: subscribers {counts}\n' + procs.stacks()

    def attack(self, last_state_ns: int) -> None:
        """Publish each attack once, relative to the newest state the probe has seen."""
        future = msgs.make_force(0, 0.0, topics.BODY_FRAME)
        future.header.stamp.sec = FAR_FUTURE
        self.baseline.publish(future)
        self.adaptive.publish(future)
        # off the grid, within max_future (0.5 s), and far enough ahead that a fast lockstep
        # flight has not passed it when it arrives (112 samples at 250 Hz)
        ahead = last_state_ns + seconds_to_ns(0.4511)
        self.stamps.add(ahead)
        self.state.publish(msgs.make_state(ahead, 5.0, 0.0))
        self.setpoint.publish(msgs.make_setpoint(last_state_ns, 1e300))


def start(procs: Processes, scenario: str, lockstep: bool, ns: str = '',
          wait_for_go: bool = False):
    """
    Start plant, baseline and augmenter (in namespace ``ns``); returns the plant.

    ``wait_for_go``: the plant flies only once ``recorder/ready`` says true (its
    wait_for_recorder gate), which the test publishes when the rogue is matched.
    """
    remap = ['-r', f'__ns:={ns}'] if ns else []
    go = ['-p', 'wait_for_recorder:=true'] if wait_for_go else []
    sim = ['-p', 'use_sim_time:=true'] if lockstep else []
    gamma = [] if lockstep else ['-p', 'gamma:=[100.0, 100.0, 100.0, 100.0, 100.0]']
    label = ns.strip('/') or 'loop'
    # Lockstep climbs from 0 m as test_nodes.py does: starting at the setpoint, the first
    # samples ask for less than 0 N, and the offline augmenter sees the clipped thrust.
    altitude = [] if lockstep else ['-p', 'initial_altitude:=1.0']
    plant = procs.start('plant', '-p', f'scenario:={scenario}', '-p',
                        f'lockstep:={str(lockstep).lower()}', '-p', 'wait_subscribers:=3',
                        '-p', 'exit_at_end:=true', *altitude, *go, *remap,
                        name=f'plant_{label}')
    procs.start('baseline', *sim, *remap, name=f'baseline_{label}')
    procs.start('augmenter', *sim, *gamma, *remap, name=f'augmenter_{label}')
    return plant


def by_stamp(states: list, skip=()) -> dict:
    """{stamp ns: altitude} of recorded states, without the rogue's stamps."""
    return {msgs.stamp_to_ns(m.header.stamp): m.pose.pose.position.z for m in states
            if msgs.stamp_to_ns(m.header.stamp) not in skip}


def rogue_reported(diags, ns: str = '') -> dict:
    """Which nodes of namespace ``ns`` named the rogue as a publisher, and of which topics."""
    seen = {}
    for array in diags:
        for status in array.status:
            node_ns, _, node = status.name.rpartition('/')
            if node_ns != ns:
                continue
            for kv in status.values:
                if kv.key.startswith('publishers_') and f'/{ROGUE}' in kv.value:
                    seen.setdefault(node, set()).add(kv.key)
    return seen


def check_reported(diags, ns: str = '') -> None:
    seen = rogue_reported(diags, ns)
    assert 'publishers_state' in seen.get('baseline', set()), seen
    assert 'publishers_state' in seen.get('augmenter', set()), seen
    assert {'publishers_thrust_baseline', 'publishers_thrust_adaptive'} <= seen.get(
        'plant', set()), seen


def test_lockstep_flight_with_a_rogue_equals_the_offline_run(graph):
    procs, probe, tmp = graph
    path = tmp / 'rogue.yaml'
    path.write_text(SCENARIO.format(duration=4.0, rate=250.0, step=3.0))
    rogue = Rogue(probe)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    diags = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    # The lockstep flight takes under 2 s: it must not start before the rogue is matched
    # (a loaded machine once took longer to match it, and the plant had finished).
    go = probe.node.create_publisher(Bool, topics.RECORDER_READY, qos.LATCHED_QOS)
    plant = start(procs, str(path), True, wait_for_go=True)
    n = load_scenario(path).num_samples
    assert probe.spin_until(rogue.matched, 60.0), rogue.unmatched(procs)
    assert not states, 'the plant flew before its go'
    go.publish(Bool(data=True))
    assert probe.spin_until(lambda: len(states) > 0.4 * n, 120.0), procs.log('plant_loop')
    rogue.attack(max(msgs.stamp_to_ns(m.header.stamp) for m in states))
    assert probe.spin_until(lambda: plant.poll() is not None, 120.0), procs.log('plant_loop')
    probe.spin_for(1.5)
    flight = by_stamp(states, rogue.stamps)
    offline = simulate(load_scenario(path))
    altitude = np.array([flight[t] for t in sorted(flight)])
    assert altitude.shape == (len(offline.t),), procs.log('plant_loop')
    assert np.max(np.abs(altitude - ned_z_to_altitude(offline.x[:, 0]))) < 1e-6
    assert 'rejected setpoint: setpoint 1e+300' in procs.log('baseline_loop')
    assert 'held back' in procs.log('augmenter_loop')
    assert plant.returncode == 0
    check_reported(diags)


def peak_after(flight: dict, t_step: float) -> float:
    """Largest |altitude - 1 m| from t_step (s after the first sample) on."""
    stamps = np.array(sorted(flight))
    t = 1e-9 * (stamps - stamps[0])
    altitude = np.array([flight[s] for s in stamps])
    return float(np.max(np.abs(altitude[t >= t_step] - 1.0)))


def test_real_time_flight_with_a_rogue_keeps_its_peak_deviation(graph):
    # The clean and the attacked loop fly at once, side by side in two namespaces, so
    # both meet the same machine load (real time on a shared machine varies run to run).
    # The step comes late enough that the timing guard has engaged u_a in both.
    procs, probe, tmp = graph
    path = tmp / 'rogue_rt.yaml'
    path.write_text(SCENARIO.format(duration=6.5, rate=50.0, step=4.5))
    rogue = Rogue(probe, '/attacked')
    states = {ns: probe.record(Odometry, f'{ns}/state', qos.LOOP_QOS)
              for ns in ('/clean', '/attacked')}
    diags = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
    plants = [start(procs, str(path), False, ns) for ns in states]
    n = load_scenario(path).num_samples
    attacked = states['/attacked']
    assert probe.spin_until(rogue.matched, 60.0), rogue.unmatched(procs)
    assert probe.spin_until(lambda: len(attacked) > 0.4 * n, 60.0), procs.log('plant_attacked')
    rogue.attack(max(msgs.stamp_to_ns(m.header.stamp) for m in attacked))
    assert probe.spin_until(lambda: all(p.poll() is not None for p in plants), 60.0)
    probe.spin_for(1.5)
    flights = {ns: by_stamp(states[ns], rogue.stamps) for ns in states}
    assert all(len(f) == n for f in flights.values()), {k: len(f) for k, f in flights.items()}
    peak_clean = peak_after(flights['/clean'], 4.5)
    peak_rogue = peak_after(flights['/attacked'], 4.5)
    print(f'peak deviation after the step: clean {1000 * peak_clean:.2f} mm, with the rogue '
          f'{1000 * peak_rogue:.2f} mm')
    assert peak_clean > 0.02, peak_clean        # the step did push the vehicle
    if peak_clean > 0.2:
        # The clean loop itself lost the vehicle: Python nodes on an overloaded machine
        # answer too late for real time (docs/ROS.md, Timing modes).  Nothing to compare.
        pytest.skip(f'machine too loaded for real time: the clean run peaked at '
                    f'{peak_clean:.3f} m (load average {os.getloadavg()[0]:.1f})')
    assert abs(peak_rogue - peak_clean) <= 0.1 * peak_clean, (peak_clean, peak_rogue)
    assert all(p.returncode == 0 for p in plants)
    check_reported(diags, '/attacked')
    assert rogue_reported(diags, '/clean') == {}


PERIOD_NS = seconds_to_ns(1.0 / 250.0)
SINGLE_OFFSETS = {
    # stamp relative to the newest state the rogue saw (ns); the plant's next sample
    # (+1 period) and, for the answers, the sample being answered (0) are left out: a
    # message with that stamp is the plant's or a controller's own as far as its stamp
    # tells (only the publisher's identity could refuse it).
    'state': [-3 * PERIOD_NS, -seconds_to_ns(0.001), 0, seconds_to_ns(0.001),
              2 * PERIOD_NS, seconds_to_ns(0.4511), FAR_FUTURE * 10 ** 9],
    'thrust/baseline': [-3 * PERIOD_NS, -seconds_to_ns(0.001), seconds_to_ns(0.001),
                        2 * PERIOD_NS, FAR_FUTURE * 10 ** 9],
    'thrust/adaptive': [-3 * PERIOD_NS, -seconds_to_ns(0.001), seconds_to_ns(0.001),
                        2 * PERIOD_NS, FAR_FUTURE * 10 ** 9],
    # A plausible setpoint with a newer stamp is a setpoint command: only implausible ones.
    'altitude_setpoint': [-3 * PERIOD_NS, 0, seconds_to_ns(0.001), FAR_FUTURE * 10 ** 9],
}


def single_messages(seed: int) -> list:
    """Return the messages of one flight: the issue's rogue (seed 0), else one drawn."""
    if seed == 0:
        return [('thrust/baseline', 'far'), ('thrust/adaptive', 'far'),
                ('state', seconds_to_ns(0.001)), ('altitude_setpoint', 0)]
    rng = np.random.default_rng(seed)
    topic = sorted(SINGLE_OFFSETS)[rng.integers(len(SINGLE_OFFSETS))]
    offsets = SINGLE_OFFSETS[topic]
    return [(topic, int(offsets[rng.integers(len(offsets))]))]


def publish_single(rogue: Rogue, topic: str, offset, newest) -> None:
    """Publish one rogue message stamped relative to the newest state seen (``newest``)."""
    if offset == 'far':
        stamp = FAR_FUTURE * 10 ** 9
    else:
        stamp = msgs.stamp_to_ns(newest.header.stamp) + int(offset)
        stamp = min(stamp, FAR_FUTURE * 10 ** 9)
    if topic == 'state':
        if stamp == msgs.stamp_to_ns(newest.header.stamp):
            rogue.state.publish(newest)                 # a true duplicate
            return
        rogue.stamps.add(stamp)
        rogue.state.publish(msgs.make_state(stamp, 5.0, 0.0))
    elif topic == 'altitude_setpoint':
        rogue.setpoint.publish(msgs.make_setpoint(stamp, 1e300))
    else:
        out = rogue.baseline if topic == 'thrust/baseline' else rogue.adaptive
        msg = msgs.make_force(0, 40.0, topics.BODY_FRAME)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        out.publish(msg)


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_no_single_message_stops_a_lockstep_flight_or_changes_it(graph, seed):
    """A seeded sweep of rogue messages (topic, stamp, moment) over DDS in lockstep."""
    procs, probe, tmp = graph
    path = tmp / 'single.yaml'
    path.write_text(SCENARIO.format(duration=2.0, rate=250.0, step=1.5))
    rogue = Rogue(probe)
    states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
    go = probe.node.create_publisher(Bool, topics.RECORDER_READY, qos.LATCHED_QOS)
    plant = start(procs, str(path), True, wait_for_go=True)
    n = load_scenario(path).num_samples
    assert probe.spin_until(rogue.matched, 60.0), rogue.unmatched(procs)
    go.publish(Bool(data=True))
    moment = 0.2 + 0.6 * np.random.default_rng(100 + seed).random()
    assert probe.spin_until(lambda: len(states) > moment * n, 120.0), procs.log('plant_loop')
    messages = single_messages(seed)
    newest = max(states, key=lambda m: msgs.stamp_to_ns(m.header.stamp))
    for topic, offset in messages:
        publish_single(rogue, topic, offset, newest)
    finished = probe.spin_until(lambda: plant.poll() is not None, 90.0)
    assert finished, f'{messages} at {moment:.2f}: the flight stopped\n' + procs.stacks()
    probe.spin_for(1.0)
    flight = by_stamp(states, rogue.stamps)
    offline = simulate(load_scenario(path))
    altitude = np.array([flight[t] for t in sorted(flight)])
    assert altitude.shape == (len(offline.t),), (messages, procs.log('plant_loop')[-3000:])
    error = np.max(np.abs(altitude - ned_z_to_altitude(offline.x[:, 0])))
    assert error < 1e-6, (messages, moment, error)
    assert plant.returncode == 0
