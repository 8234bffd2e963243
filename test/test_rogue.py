"""
A rogue node during a flight: future-stamped answers, an ahead-of-time state, a 1e300 setpoint.

In lockstep the flight must still equal the offline simulator to 1e-6 m; in real
time the peak deviation after the thesis's 50 N step must be no worse than a
clean real-time run's + 10 % (plus REAL_TIME_SPREAD); the rogue publisher must
show in /diagnostics by name.  A few seeded cases of single messages
(test/rogue_flights.py) run here; bench/rogue_sweep.py flies the wide sweep.
"""

import os

from diagnostic_msgs.msg import DiagnosticArray
from mrac_altitude.core.frames import ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.units import seconds_to_ns
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rogue_flights import (by_stamp, describe, FAR_FUTURE, fly, ISSUE_ROGUE, ROGUE, Rogue,
                           rogue_case, SCENARIO, start, write_scenario)
from ros_harness import new_domain, Probe, Processes
from std_msgs.msg import Bool

pytestmark = [pytest.mark.dds, pytest.mark.slow]

REAL_TIME_SPREAD = 0.015
"""m: what two real-time flights flown side by side differ by under load (test_stalls_dds's
REAL_TIME_SLACK); seen here at load 4-7: 92.96 against 107.08 mm."""


@pytest.fixture
def graph(tmp_path):
    """Yield processes and a rogue probe node on a fresh domain; everything ended afterwards."""
    domain = new_domain()
    procs = Processes(domain, tmp_path)
    probe = Probe(domain, name=ROGUE)
    yield procs, probe, tmp_path
    probe.close()
    procs.close()


def attack(rogue: Rogue, last_state_ns: int) -> None:
    """Publish each of the issue's attacks once, relative to the newest state seen."""
    future = msgs.make_force(0, 0.0, topics.BODY_FRAME)
    future.header.stamp.sec = FAR_FUTURE
    rogue.baseline.publish(future)
    rogue.adaptive.publish(future)
    # off the grid, within max_future (0.5 s), and far enough ahead that a fast lockstep
    # flight has not passed it when it arrives (112 samples at 250 Hz)
    ahead = last_state_ns + seconds_to_ns(0.4511)
    rogue.stamps.add(ahead)
    rogue.state.publish(msgs.make_state(ahead, 5.0, 0.0))
    rogue.setpoint.publish(msgs.make_setpoint(last_state_ns, 1e300))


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
    attack(rogue, max(msgs.stamp_to_ns(m.header.stamp) for m in states))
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
    attack(rogue, max(msgs.stamp_to_ns(m.header.stamp) for m in attacked))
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
    # The rogue must not make the flight worse: its peak within the clean one's + 10 %, plus
    # the spread of two real-time flights.
    assert peak_rogue <= 1.1 * peak_clean + REAL_TIME_SPREAD, (peak_clean, peak_rogue)
    assert all(p.returncode == 0 for p in plants)
    check_reported(diags, '/attacked')
    assert rogue_reported(diags, '/clean') == {}


CASES = {'issue': ISSUE_ROGUE, 'seed 1': rogue_case(1, 3), 'seed 2': rogue_case(2, 3)}
"""The issue's rogue, then two seeded cases of three single messages each at their own
moments (bench/rogue_sweep.py flies the wide sweep)."""


@pytest.mark.parametrize('case', sorted(CASES))
def test_no_single_message_stops_a_lockstep_flight_or_changes_it(graph, case):
    """Seeded single messages (topic, stamp, moment) over DDS in lockstep."""
    procs, probe, tmp = graph
    messages = CASES[case]
    result = fly(procs, probe, write_scenario(tmp), messages)
    what = describe(messages)
    assert result.finished, f'{what}: the flight stopped\n' + procs.stacks()
    assert result.error is not None, (what, result.samples, procs.log('plant_loop')[-3000:])
    assert result.error < 1e-6, (what, result.error)
    assert result.returncode == 0
