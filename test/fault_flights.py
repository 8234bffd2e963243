"""
Real-time thesis flights over DDS with faults: CPU hog, augmenter kill, link cut.

Shared by test/test_faults_dds.py (short flights) and bench/faults_dds.py (the
full thesis flight, the ROBUSTNESS.md tables).  Every flight runs plant,
baseline, augmenter and the recorder as separate processes, each in its own
session, ended by pid; the numbers come from the recorded bag.
"""

import dataclasses
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

import numpy as np
from ros_harness import new_domain, PARAMS, ROOT, ros_env, stop_processes

THESIS = (ROOT / 'config' / 'scenarios' / 'thesis.yaml').read_text()
PUSH_AT = 10.0
"""The thesis's 50 N push (s)."""
NETNS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
"""DDS across the veth pair: multicast discovery on the subnet (with a multicast route);
UDP only, since shared memory would join the two namespaces behind the link's back."""

WATCH = r"""
import sys, rclpy
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('fault_watch')
first = []
last = [-1.0]
def on_state(msg):
    t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    if not first:
        first.append(t)
    if t - first[0] >= last[0] + 0.1:
        last[0] = t - first[0]
        print(f'{last[0]:.3f}', flush=True)
node.create_subscription(Odometry, 'state', on_state, QoSProfile(
    depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
try:
    rclpy.spin(node)
except BaseException:
    pass
"""
"""Prints the flight time (s from the first state sample) every 0.1 s of it."""


def scenario(tmp: Path, duration: float) -> str:
    """Write the thesis scenario cut to ``duration`` (s); return its path."""
    path = tmp / f'thesis_{duration:g}s.yaml'
    path.write_text(THESIS.replace('duration: 20.0', f'duration: {duration}'))
    return str(path)


@dataclass
class Flight:
    """One real-time flight: processes, logs, the bag."""

    tmp: Path
    domain: int
    label: str
    netns: Dict[str, str] = field(default_factory=dict)
    """Node name -> network namespace it runs in (empty: the test's own)."""
    env_extra: Dict[str, str] = field(default_factory=dict)
    procs: Dict[str, subprocess.Popen] = field(default_factory=dict)
    everything: List[subprocess.Popen] = field(default_factory=list)

    def __post_init__(self) -> None:
        """Make the flight's folder."""
        self.dir = self.tmp / self.label
        self.dir.mkdir(parents=True, exist_ok=True)
        self.bag = self.dir / 'bag'

    def start(self, name: str, executable: str, *ros_args: str, params: bool = True,
              code: Optional[str] = None) -> subprocess.Popen:
        """Start an executable (or ``code``) as its own session, in its network namespace."""
        env = ros_env(self.domain)
        env.update(self.env_extra)
        cmd = [sys.executable] + (['-c', code] if code else ['-m', 'mrac_altitude', executable])
        if not code:
            cmd += ['--ros-args'] + (['--params-file', PARAMS] if params else []) + list(ros_args)
        if name in self.netns:
            cmd = ['ip', 'netns', 'exec', self.netns[name]] + cmd
        log = (self.dir / f'{name}.log').open('a')
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                cwd=self.dir, start_new_session=True)
        self.procs[name] = proc
        self.everything.append(proc)
        return proc

    def log(self, name: str) -> str:
        """Return what a process printed."""
        path = self.dir / f'{name}.log'
        return path.read_text() if path.exists() else ''

    def start_augmenter(self, *ros_args: str) -> subprocess.Popen:
        """Start the augmenter (again, after a kill)."""
        return self.start('augmenter', 'augmenter', *ros_args)

    def start_loop(self, scenario_path: str, augmenter_args=(), plant_args=()) -> None:
        """Start recorder, flight-time watch, plant (waits for the recorder), controllers."""
        self.start('recorder', 'recorder', '-p', f'output:={self.bag}',
                   params=False)
        self.start('watch', '', code=WATCH)
        self.start('plant', 'plant', '-p', f'scenario:={scenario_path}',
                   '-p', 'exit_at_end:=true', '-p', 'wait_subscribers:=4',
                   '-p', 'wait_for_recorder:=true', '-p', 'start_delay:=0.5', *plant_args)
        self.start('baseline', 'baseline')
        self.start_augmenter(*augmenter_args)

    def flight_time(self) -> float:
        """Return the latest flight time (s) the watch printed (-1 before the first sample)."""
        lines = self.log('watch').split()
        try:
            return float(lines[-1]) if lines else -1.0
        except ValueError:
            return -1.0

    def wait_flight_time(self, t: float, timeout: float) -> bool:
        """Wait until the flight reaches ``t`` (s); False on timeout or the plant ending."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.flight_time() >= t:
                return True
            if self.procs['plant'].poll() is not None:
                return False
            time.sleep(0.02)
        return False

    def kill(self, name: str) -> None:
        """SIGKILL a node's whole session (as a crash would end it)."""
        proc = self.procs[name]
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(5.0)

    def stall(self, name: str, seconds: float) -> None:
        """Freeze a node's whole session for ``seconds`` (SIGSTOP, then SIGCONT)."""
        pgid = self.procs[name].pid
        os.killpg(pgid, signal.SIGSTOP)
        try:
            time.sleep(seconds)
        finally:
            os.killpg(pgid, signal.SIGCONT)

    def finish(self, timeout: float) -> int:
        """Wait for the plant to end the scenario, stop the rest; the plant's exit code."""
        plant = self.procs['plant']
        try:
            plant.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
        rec = self.procs['recorder']
        others = [p for p in self.everything if p is not rec]
        stop_processes(others)
        stop_processes([rec])             # last, so it has every message
        return plant.returncode if plant.returncode is not None else -999

    def columns(self) -> Dict[str, np.ndarray]:
        """Read the bag: per-sample ENU columns, t in s from the first sample."""
        from mrac_altitude.io.flight import load_flight
        return load_flight(self.bag)


def peak_deviation(cols: Dict[str, np.ndarray], t0: float = PUSH_AT,
                   t1: float = np.inf) -> float:
    """Return the largest |altitude - setpoint| (m) for t0 <= t < t1."""
    sel = (cols['t'] >= t0) & (cols['t'] < t1)
    return float(np.max(np.abs(cols['altitude'][sel] - cols['setpoint'][sel])))


def largest_thrust_step(cols: Dict[str, np.ndarray], t0: float, t1: float = np.inf) -> float:
    """Return the largest change (N) of the applied total thrust between samples in [t0, t1)."""
    sel = (cols['t'] >= t0) & (cols['t'] < t1)
    total = cols['thrust_total'][sel]
    total = total[np.isfinite(total)]
    return float(np.max(np.abs(np.diff(total)))) if total.size > 1 else 0.0


class Hog:
    """One core kept busy by ``python3 -c 'while True: pass'`` in its own session."""

    def __enter__(self) -> 'Hog':
        """Start the busy loop."""
        self.proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                     start_new_session=True)
        return self

    def __exit__(self, *exc) -> None:
        """End the busy loop by its pid and reap it."""
        stop_processes([self.proc])


class VethPair:
    """Two network namespaces joined by a veth pair; the link can be cut and restored."""

    def __init__(self, tag: str) -> None:
        """Name the namespaces after ``tag`` (keep it short and unique)."""
        self.ns = (f'mrac{tag}a', f'mrac{tag}b')
        self.dev = (f'mrac{tag}va', f'mrac{tag}vb')
        octet = 16 + os.getpid() % 200
        self.addr = (f'10.231.{octet}.1/24', f'10.231.{octet}.2/24')

    @staticmethod
    def available() -> Optional[str]:
        """Return None when namespaces can be made here, else the reason they cannot."""
        if shutil.which('ip') is None:
            return "no 'ip' command (iproute2)"
        name = f'mracprobe{os.getpid()}'
        made = subprocess.run(['ip', 'netns', 'add', name], capture_output=True, text=True)
        if made.returncode != 0:
            return f'network namespaces not permitted: {made.stderr.strip()}'
        subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
        return None

    def _ip(self, *args: str) -> None:
        subprocess.run(['ip', *args], check=True, capture_output=True, text=True)

    def create(self) -> None:
        """Make both namespaces, the veth pair, addresses and multicast routes."""
        for ns in self.ns:
            self._ip('netns', 'add', ns)
            self._ip('-n', ns, 'link', 'set', 'lo', 'up')
        self._ip('link', 'add', self.dev[0], 'netns', self.ns[0], 'type', 'veth',
                 'peer', 'name', self.dev[1], 'netns', self.ns[1])
        for ns, dev, addr in zip(self.ns, self.dev, self.addr):
            self._ip('-n', ns, 'addr', 'add', addr, 'dev', dev)
        self.up()

    def up(self) -> None:
        """Set the link up, with the multicast route that DDS discovery needs."""
        for ns, dev in zip(self.ns, self.dev):
            self._ip('-n', ns, 'link', 'set', dev, 'up')
            subprocess.run(['ip', '-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', dev],
                           capture_output=True)

    def down(self) -> None:
        """Cut the link."""
        self._ip('-n', self.ns[0], 'link', 'set', self.dev[0], 'down')

    def delete(self) -> None:
        """Remove both namespaces (the veth pair goes with them)."""
        for ns in self.ns:
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)


def bag_messages(bag: Path, topic_suffix: str) -> List[tuple]:
    """Return (bag time ns, message) of every message on the topic ending so."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out = []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic.endswith(topic_suffix)]
        for conn, t_ns, raw in reader.messages(connections=conns):
            out.append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def augmenter_diagnostics(bag: Path) -> List[dict]:
    """Return the augmenter's /diagnostics key-values, in order (stamp_s added)."""
    out = []
    for _, msg in bag_messages(bag, '/diagnostics'):
        for status in msg.status:
            if status.name.endswith('augmenter'):
                values = {kv.key: kv.value for kv in status.values}
                values['stamp_s'] = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                values['level'] = int.from_bytes(status.level, 'little') \
                    if isinstance(status.level, bytes) else int(status.level)
                out.append(values)
    return out


def answered_between(bag: Path, t0: float, t1: float = float('inf')) -> int:
    """Return how many thrust/adaptive answers are stamped in [t0, t1) (flight time, s)."""
    states = bag_messages(bag, 'state')
    if not states:
        return 0
    first = min(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states)
    stamps = [1e-9 * (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec - first)
              for _, m in bag_messages(bag, 'thrust/adaptive')]
    return sum(1 for t in stamps if t0 <= t < t1)


def baseline_answer_lag(bag: Path, t0: float, t1: float = float('inf')) -> float:
    """
    Mean lag (s) of the baseline answers the plant applied at samples stamped in [t0, t1).

    From ``plant/applied_answer``: a sample's stamp minus the stamp of the state
    sample whose answer the plant applied over it (0 when answered in time).
    """
    from mrac_altitude.ros.messages import stamp_to_ns
    answers = [(stamp_to_ns(m.header.stamp), stamp_to_ns(m.time_ref))
               for _, m in bag_messages(bag, 'plant/applied_answer')]
    answers = [(t, ref) for t, ref in answers if ref > 0]
    if not answers:
        return 0.0
    first = min(t for t, _ in answers)
    lags = [1e-9 * (t - ref) for t, ref in answers if t0 <= 1e-9 * (t - first) < t1]
    return float(np.mean(lags)) if lags else 0.0


def baseline_envelope(reference: Dict[str, np.ndarray], faulted_bag: Path,
                      scenario_path: str, t0: float, t1: float = np.inf,
                      initial_altitude: float = 0.0) -> float:
    """
    Peak deviation (m) in [t0, t1) that the baseline alone may reach in the faulted flight.

    Two real-time flights run one after the other on a shared machine do not meet the
    same lateness (seen here: the baseline's answers 0.2 ms late on average during the
    push in one, 11.3 ms in the next, 106 against 122 mm with u_a out of both). So the
    envelope is the larger of the reference flight's peak and the offline baseline
    alone's with its answers as late as the faulted flight's were, on average, over
    the same window (core.simulation, the plant's answer rule).
    """
    from mrac_altitude.core.scenario import Faults, load_scenario
    from mrac_altitude.core.simulation import LoopConfig, simulate
    lag = baseline_answer_lag(faulted_bag, t0, t1)
    sc = dataclasses.replace(load_scenario(scenario_path), adaptation=False,
                             faults=Faults(adaptive_delay=lag, baseline_delay=lag))
    offline = simulate(sc, loop=LoopConfig(initial_altitude=initial_altitude))
    sel = (offline.t >= t0) & (offline.t < t1)
    late = float(np.max(np.abs(offline.x[sel, 0] - offline.setpoint_z[sel])))
    return max(peak_deviation(reference, t0, t1), late)


NODE_NAMES = ('plant', 'baseline', 'augmenter')
"""The loop's nodes, each of which a stall flight may freeze."""
STALL_WINDOW_S = 3.0
"""A stall's effect is judged over this long (s) from its start (``stall_window``)."""
LATE_STEPS = re.compile(r'answers late \(not in within one period\) at (\d+) of (\d+) steps')
"""The real-time plant's closing count of steps whose answers came in later than one period."""
STALL_MOMENTS = {'early': 3.0, 'mass change': 6.0, 'after push': 10.5}
"""When a stall starts (flight time, s): before anything happens, amid the mass ramp
(5-7 s), 0.5 s after the 50 N push (u_a carries it)."""


@dataclass
class StallResult:
    """What a stall flight measured (m, from the bag) and the augmenter's faults."""

    code: int
    peak: float
    """Largest |altitude - setpoint| (m) over the stall's window (``stall_window``)."""
    final_error: float
    """|altitude - setpoint| (m) at the last sample."""
    faults: List[str]
    """The augmenter's 'augmenter fault' log lines."""
    flight: 'Flight'
    late_share: float = math.nan
    """Share of the plant's steps whose answers were not in within one period (its log)."""
    guard_trips: int = 0
    """Times the augmenter's timing guard held u_a for answers beyond the delay margin."""


def stall_flight(tmp: Path, label: str, scenario_path: str, node: str, at: float,
                 seconds: float, adaptation: bool, timeout: float = 90.0) -> StallResult:
    """
    Fly the scenario in real time, freezing ``node`` (SIGSTOP) for ``seconds`` at ``at``.

    ``at`` is flight time (s from the first state sample, as the watch prints it).
    """
    flight = Flight(tmp, new_domain(), label)
    try:
        flight.start_loop(scenario_path, ['-p', f'adaptation_enabled:={str(adaptation).lower()}'])
        if flight.wait_flight_time(at, 60.0) and seconds > 0.0:
            flight.stall(node, seconds)
        code = flight.finish(timeout)
    finally:
        stop_processes(flight.everything)
    augmenter_log = flight.log('augmenter')
    faults = [line for line in augmenter_log.splitlines() if 'augmenter fault' in line]
    late = LATE_STEPS.search(flight.log('plant'))
    timing = {'late_share': int(late.group(1)) / int(late.group(2)) if late else math.nan,
              'guard_trips': augmenter_log.count('beyond the delay margin')}
    if code != 0:
        return StallResult(code, math.inf, math.inf, faults, flight, **timing)
    cols = flight.columns()
    error = np.abs(cols['altitude'] - cols['setpoint'])
    t0, t1 = stall_window(at)
    sel = (cols['t'] >= t0) & (cols['t'] < t1)
    peak = float(np.max(error[sel])) if np.all(np.isfinite(error)) else math.inf
    return StallResult(code, peak, float(error[-1]), faults, flight, **timing)


def stall_window(at: float, length: float = STALL_WINDOW_S) -> tuple:
    """
    Return the flight times [t0, t1) (s) over which a stall from ``at`` is judged.

    ``length`` from the stall's start, ending before the push when the stall starts
    before it: the push's own transient is not the stall's.
    """
    end = at + length
    return at, (min(end, PUSH_AT) if at < PUSH_AT else end)
