"""
Test harness for the ROS integration tests: isolated DDS, processes, rclpy probe.

Every test gets its own ROS_DOMAIN_ID and LOCALHOST discovery; every process
it starts is ended by its pid; every wait is bounded.
"""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional

from mrac_altitude.ros.middleware import use_package_dds_profile

ROOT = Path(__file__).resolve().parents[1]
use_package_dds_profile()       # this process's probes use the nodes' DDS profile too
PARAMS = str(ROOT / 'config' / 'mrac_altitude.yaml')
RETRY_S = 5.0
"""A service request unanswered this long (s) is sent again (see Probe.call)."""
DOMAIN_RANGE = (1, 101)
"""Domain ids ROS 2 documents as safe on Linux are 0-101; 0 is left to the user's own graph."""


def _domain_range() -> range:
    """
    Domains this test run may use: MRAC_TEST_DOMAINS='LO-HI' (inclusive) or 1-101.

    Two test runs on one machine at once (two developers, or CI beside a
    benchmark) stay apart when each is given its own slice.
    """
    text = os.environ.get('MRAC_TEST_DOMAINS', '')
    lo, hi = DOMAIN_RANGE
    if text:
        try:
            lo, hi = (int(v) for v in text.split('-'))
        except ValueError:
            raise SystemExit(f"MRAC_TEST_DOMAINS must be 'LO-HI', got {text!r}")
        if not (DOMAIN_RANGE[0] <= lo <= hi <= DOMAIN_RANGE[1]):
            raise SystemExit(f'MRAC_TEST_DOMAINS must lie within {DOMAIN_RANGE[0]}-'
                             f'{DOMAIN_RANGE[1]}, got {text!r}')
    return range(lo, hi + 1)


_domains = _domain_range()
_handed_out = [0]


def ros_env(domain: int) -> Dict[str, str]:
    """Environment of an isolated ROS graph on loopback."""
    env = os.environ.copy()
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def new_domain() -> int:
    """Return the next domain id of this run's range (the one allocator of the tests)."""
    domain = _domains[_handed_out[0] % len(_domains)]
    _handed_out[0] += 1
    return domain


class Processes:
    """Node processes of one test, all ended by pid on close()."""

    def __init__(self, domain: int, log_dir: Path) -> None:
        """Run processes in ``domain``, their output in ``log_dir``."""
        self.domain = domain
        self.log_dir = Path(log_dir)
        self.procs: List[subprocess.Popen] = []
        self.logs: Dict[str, Path] = {}
        self.labels: List[str] = []

    def start(self, executable: str, *ros_args: str, name: Optional[str] = None,
              params_file: bool = True, args: tuple = ()) -> subprocess.Popen:
        """
        Start ``python -m mrac_altitude EXECUTABLE ARGS --ros-args ...``.

        ``executable`` is a name of ``ros2 run`` (plant, baseline, augmenter,
        recorder, loop, ...); its log is labelled ``name`` (default: the executable).
        """
        cmd = [sys.executable, '-m', 'mrac_altitude', executable, *args, '--ros-args']
        if params_file:
            cmd += ['--params-file', PARAMS]
        cmd += list(ros_args)
        label = name or executable
        assert label not in self.logs, f'two processes labelled {label!r}: give one a name='
        log = self.log_dir / f'{label}.log'
        fh = log.open('w')
        proc = subprocess.Popen(cmd, env=ros_env(self.domain), stdout=fh,
                                stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        self.labels.append(label)
        self.logs[label] = log
        return proc

    def log(self, label: str) -> str:
        """Return what a process printed so far."""
        return self.logs[label].read_text()

    def stacks(self, wait_s: float = 1.0) -> str:
        """
        Return every process's log tail after SIGUSR1 asked each to print its threads' frames.

        For a failure message: says where a hung node is blocked.
        """
        for p in self.procs:
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGUSR1)
                except ProcessLookupError:
                    pass
        time.sleep(wait_s)
        return '\n'.join(f'--- {label} (exit {p.poll()}) ---\n{self.log(label)[-2500:]}'
                         for (label, p) in zip(self.labels, self.procs))

    def close(self) -> None:
        """SIGINT every process, then SIGKILL what is left after 5 s."""
        stop_processes(self.procs)


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    """Signal the process's group if it leads one (started with a new session), else it."""
    try:
        if os.getpgid(p.pid) == p.pid:
            os.killpg(p.pid, sig)
        else:
            p.send_signal(sig)
    except ProcessLookupError:
        pass


def stop_processes(procs: List[subprocess.Popen]) -> None:
    """End processes by pid (and their session's group): SIGINT, up to 5 s, then SIGKILL."""
    for p in procs:
        if p.poll() is None:
            _signal_group(p, signal.SIGINT)
    deadline = time.monotonic() + 5.0
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            _signal_group(p, signal.SIGKILL)
            p.wait(5.0)
        else:
            _signal_group(p, signal.SIGKILL)     # anything the process left in its group


class Probe:
    """An in-process rclpy node that records topics and calls parameter services."""

    def __init__(self, domain: int, name: str = 'probe') -> None:
        """Create a private rclpy context on ``domain``."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: Dict[str, list] = {}
        self._clients: Dict[str, object] = {}

    def record(self, msg_type, topic: str, qos) -> list:
        """Keep every message of ``topic``; returns the live list."""
        from rclpy.qos import HistoryPolicy, QoSProfile
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                          reliability=qos.reliability, durability=qos.durability)
        store = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, store.append, deep)
        return store

    def spin_until(self, condition: Callable[[], bool], timeout: float = 15.0) -> bool:
        """Spin until condition() holds or timeout (s) passes; returns condition()."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def drain(self, messages: list, count: int, timeout: float = 10.0) -> bool:
        """
        Spin until ``messages`` holds ``count`` distinct stamps, or ``timeout`` (s) passes.

        After a flight ended: the probe may still be behind the last samples.
        Returns whether they all came (the test's own assertion says what is missing).
        """
        def stamps() -> int:
            return len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in messages})
        return self.spin_until(lambda: stamps() >= count, timeout)

    def spin_for(self, seconds: float) -> None:
        """Spin for a while."""
        self.spin_until(lambda: False, seconds)

    def call(self, srv_type, service: str, request, timeout: float = 10.0):
        """
        Call a service and return its response, within ``timeout`` (s) in all.

        One client per service, kept (discovery is matched once).  A request whose
        response has not come in ``RETRY_S`` is sent again: on a loaded machine the
        server's reply writer may not have matched this client's reader yet when it
        answers (a volatile reply is then lost); the calls used here are idempotent.
        """
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        deadline = time.monotonic() + timeout
        assert self.spin_until(client.service_is_ready, timeout), f'{service}: no server'
        while True:
            future = client.call_async(request)
            left = deadline - time.monotonic()
            if self.spin_until(future.done, min(RETRY_S, max(left, 0.0))):
                return future.result()
            client.remove_pending_request(future)
            assert time.monotonic() < deadline, f'{service}: no response in {timeout:g} s'

    def set_parameters(self, node: str, values: dict, timeout: float = 10.0):
        """Call <node>/set_parameters exactly as `ros2 param set` does; list of results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self.call(SetParameters, f'{node}/set_parameters', req, timeout).results

    def get_parameters(self, node: str, names: List[str], timeout: float = 10.0) -> list:
        """Call <node>/get_parameters; list of python values."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self.call(GetParameters, f'{node}/get_parameters',
                             GetParameters.Request(names=names), timeout)
        return [parameter_value_to_python(v) for v in response.values]

    def close(self) -> None:
        """Destroy the node and the context."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def published_samples(plant_log: str) -> int:
    """Return how many samples a plant published, from its 'scenario finished' line (0: none)."""
    found = re.search(r'scenario finished after (\d+) samples', plant_log)
    return int(found.group(1)) if found else 0


def write(tmp_path: Path, name: str, text: str) -> str:
    """Write ``text`` to tmp_path/name; return the path as a string."""
    path = tmp_path / name
    path.write_text(text)
    return str(path)
