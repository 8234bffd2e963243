"""
Record a lockstep flight with a live adaptation toggle, then replay it: the round trip.

    source scripts/env.sh     # from the repository root
    python bench/replay_roundtrip.py --out BAG [--domain 31] [--scenario FILE]
        [--off-at 3.5] [--on-at 6.0] [--realtime]

Flies ``bringup --lockstep --composed --record BAG --exit-at-end`` under its
own ROS_DOMAIN_ID (LOCALHOST discovery, its own process group) and, while it
flies, sets the augmenter's ``adaptation_enabled`` false once the flight's
time (from its first state stamp) passes ``--off-at`` and true again after ``--on-at`` (the
simulated time is read from the state topic), as ``ros2 param set`` would.
Then replays the bag with the flight's parameters (``tools/replay``) and prints
the largest sample-by-sample difference of thrust/adaptive and
augmenter/weights.  The bag is what test/tools/test_replay.py replays in CI
(test/data/replay_toggle_bag).
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = """\
duration: 8.0
rate_hz: 100.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [2.0, 1.51], [3.0, 1.90]]
disturbance: [[0.0, 0.0], [5.0, 0.0], [5.0, -20.0]]
adaptation: true
"""


def fly(bag: Path, scenario: Path, domain: int, off_at: float, on_at: float,
        lockstep: bool = True) -> None:
    """Fly the scenario, recording, and toggle adaptation off and on by the flight's time."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from mrac_altitude.ros import qos, topics
    from nav_msgs.msg import Odometry
    rclpy.init()
    node = rclpy.create_node('replay_roundtrip_toggle')
    seen = {'t': None, 't0': None}

    def on_state(msg) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        seen['t0'] = stamp if seen['t0'] is None else seen['t0']
        seen['t'] = stamp - seen['t0']

    node.create_subscription(Odometry, topics.STATE, on_state, qos.LOOP_QOS)
    client = node.create_client(SetParameters, '/augmenter/set_parameters')
    mode = ['--lockstep'] if lockstep else []
    proc = subprocess.Popen([sys.executable, '-m', 'mrac_altitude', 'bringup', *mode,
                             '--composed', '--scenario', str(scenario), '--record', str(bag),
                             '--exit-at-end', '--timeout', '300'], env=env,
                            start_new_session=True)
    try:
        for value, at in ((False, off_at), (True, on_at)):
            deadline = time.monotonic() + 240.0
            while (seen['t'] is None or seen['t'] < at) and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.01)
            client.wait_for_service(timeout_sec=30.0)
            future = client.call_async(SetParameters.Request(parameters=[
                Parameter('adaptation_enabled', value=value).to_parameter_msg()]))
            rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
            print(f'adaptation_enabled {value} at flight time {seen["t"]:.3f} s', flush=True)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=30)
        node.destroy_node()
        rclpy.shutdown()
    if proc.returncode != 0:
        raise SystemExit(f'bringup exited {proc.returncode}')


def compare(bag: Path) -> None:
    """Replay the bag with the shipped parameters; print the largest differences."""
    from mrac_altitude.io.replay_sources import logged_weights, own_bag_flight
    from mrac_altitude.tools.replay import DEFAULTS, make_config, params_file
    from mrac_altitude.core.replay import replay_flight
    got = own_bag_flight(bag)
    values = dict(DEFAULTS, **params_file(ROOT / 'config' / 'mrac_altitude.yaml'))
    result = replay_flight(got.flight, make_config(values, got.rate_hz))
    du = np.nanmax(np.abs(result.thrust_adaptive - got.logged['thrust_adaptive']))
    dw = np.nanmax(np.abs(result.weights - logged_weights(got.logged)))
    print(f'{got.flight.t.size} samples; max |u_a - logged| = {du:.3g} N, '
          f'max |What - logged| = {dw:.3g}')


def main() -> None:
    """Fly (unless the bag exists), then compare."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--out', type=Path, required=True)
    p.add_argument('--domain', type=int, default=31)
    p.add_argument('--scenario', type=Path)
    p.add_argument('--off-at', type=float, default=3.5)
    p.add_argument('--on-at', type=float, default=6.0)
    p.add_argument('--realtime', action='store_true',
                   help='fly in real time (the guard and the other real-time rules act, '
                        'which the replay does not reproduce)')
    ns = p.parse_args()
    if not ns.out.exists():
        scenario = ns.scenario
        if scenario is None:
            scenario = ns.out.with_name(ns.out.name + '_scenario.yaml')
            scenario.write_text(SCENARIO)
        fly(ns.out, scenario, ns.domain, ns.off_at, ns.on_at, lockstep=not ns.realtime)
    compare(ns.out)


if __name__ == '__main__':
    main()
