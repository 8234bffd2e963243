"""
Lockstep flights over DDS with rogue messages: the cases and the flight.

Shared by test/test_rogue.py (a few cases, CI) and bench/rogue_sweep.py (the wide
seeded sweep).  A case is a list of single messages, each published once at its
own moment of the flight (share of the samples flown), on one input topic of
the loop (state, either answer, the setpoint), stamped relative to the newest
state the rogue saw: in the past or the future, on or off the plant's grid,
far in the future, or a true duplicate of the loop's own newest message.  The
flight must finish and equal the offline run (core.simulation) to 1e-6 m.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

from geometry_msgs.msg import PointStamped, WrenchStamped
from mrac_altitude.core.frames import ned_z_to_altitude
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.units import seconds_to_ns
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
from ros_harness import Probe, Processes
from std_msgs.msg import Bool

SCENARIO = """\
duration: {duration}
rate_hz: {rate}
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [{step}, 0.0], [{step}, -50.0]]
"""
FAR_FUTURE = 2 ** 31 - 1       # s: the largest stamp a builtin_interfaces/Time can hold
FAR = 'far'
"""Offset marker: stamped FAR_FUTURE s."""
DUPLICATE = 'duplicate'
"""Offset marker: the loop's own newest message on the topic, sent again unchanged."""
ROGUE = 'rogue'
PERIOD_NS = seconds_to_ns(1.0 / 250.0)
INPUT_TOPICS = ('altitude_setpoint', 'state', 'thrust/adaptive', 'thrust/baseline')
STAMP_KINDS = ('past on grid', 'past off grid', 'future on grid', 'future off grid', FAR,
               DUPLICATE)
MAX_FUTURE_NS = seconds_to_ns(0.45)
"""Future stamps are drawn within the intake's max_future (0.5 s) and beyond it (FAR)."""


class Rogue:
    """The rogue's publishers, on the probe node (so /diagnostics must name it)."""

    def __init__(self, probe: Probe, ns: str = '') -> None:
        """Make the four publishers under namespace ``ns``."""
        node = probe.node
        self.state = node.create_publisher(Odometry, ns + '/' + topics.STATE, qos.LOOP_QOS)
        self.baseline = node.create_publisher(WrenchStamped, ns + '/' + topics.THRUST_BASELINE,
                                              qos.LOOP_QOS)
        self.adaptive = node.create_publisher(WrenchStamped, ns + '/' + topics.THRUST_ADAPTIVE,
                                              qos.LOOP_QOS)
        self.setpoint = node.create_publisher(PointStamped, ns + '/' + topics.SETPOINT,
                                              qos.SETPOINT_QOS)
        self.stamps = set()
        """Stamps of the rogue states (left out of the recorded flight)."""

    def matched(self, own: int = 0) -> bool:
        """
        Whether the loop's subscribers matched every rogue publisher (writer side).

        ``own``: subscriptions of the probe itself on each topic (a ``LoopTap``: 1),
        which count too.
        """
        return (self.state.get_subscription_count() >= 2 + own      # baseline, augmenter
                and self.baseline.get_subscription_count() >= 2 + own   # plant, augmenter
                and self.adaptive.get_subscription_count() >= 1 + own   # plant
                and self.setpoint.get_subscription_count() >= 1 + own)  # baseline

    def unmatched(self, procs: Processes) -> str:
        """Failure message: the subscribers each rogue publisher has, and the nodes' stacks."""
        counts = {p.topic_name: p.get_subscription_count()
                  for p in (self.state, self.baseline, self.adaptive, self.setpoint)}
        return f'the rogue was never matched within 60 s: subscribers {counts}\n' + procs.stacks()


def start(procs: Processes, scenario: str, lockstep: bool, ns: str = '',
          wait_for_go: bool = False):
    """
    Start plant, baseline and augmenter (in namespace ``ns``); returns the plant.

    ``wait_for_go``: the plant flies only once ``recorder/ready`` says true (its
    wait_for_recorder gate), which the caller publishes when the rogue is matched.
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


ROGUE_ALTITUDE = 5.0
"""Altitude (m) of every rogue state: the loop's own never reads exactly this here."""


def own_states(states: list) -> dict:
    """{stamp ns: altitude} of the loop's own states (a rogue may share a stamp with one)."""
    return {msgs.stamp_to_ns(m.header.stamp): m.pose.pose.position.z for m in states
            if not (m.pose.pose.position.z == ROGUE_ALTITUDE
                    and m.twist.twist.linear.z == 0.0)}


@dataclass(frozen=True)
class RogueMessage:
    """One rogue message: when (share of the flight), where, and its stamp."""

    moment: float
    topic: str
    offset: object
    """ns relative to the newest state seen, FAR or DUPLICATE."""

    def __str__(self) -> str:
        """Say it in one short line."""
        offset = (self.offset if isinstance(self.offset, str)
                  else f'{self.offset / PERIOD_NS:+.3f} periods')
        return f'{self.topic} {offset} at {100 * self.moment:.0f} %'


def _offset(rng: np.random.Generator, topic: str, kind: str):
    """Draw a stamp offset (ns) of the kind; never the loop's own next or answered stamp."""
    if kind in (FAR, DUPLICATE):
        return kind
    if kind == 'past on grid':
        return -int(rng.integers(1, 40)) * PERIOD_NS
    if kind == 'past off grid':
        return -int(rng.integers(1, 40 * PERIOD_NS))
    if kind == 'future on grid':
        # +1 period is the plant's next sample: a state or an answer with that stamp is
        # the loop's own as far as its stamp tells (only the publisher could refuse it).
        return int(rng.integers(2, MAX_FUTURE_NS // PERIOD_NS)) * PERIOD_NS
    offset = int(rng.integers(1, MAX_FUTURE_NS))
    return offset + 1 if offset % PERIOD_NS == 0 else offset


def rogue_case(seed: int, count: int) -> List[RogueMessage]:
    """``count`` single messages drawn from ``seed`` (topic, stamp kind, moment 10-90 %)."""
    rng = np.random.default_rng(seed)
    moments = np.sort(0.1 + 0.8 * rng.random(count))
    out = []
    for moment in moments:
        topic = INPUT_TOPICS[rng.integers(len(INPUT_TOPICS))]
        kind = STAMP_KINDS[rng.integers(len(STAMP_KINDS))]
        out.append(RogueMessage(float(moment), topic, _offset(rng, topic, kind)))
    return out


ISSUE_ROGUE = [RogueMessage(0.4, 'thrust/baseline', FAR),
               RogueMessage(0.4, 'thrust/adaptive', FAR),
               RogueMessage(0.4, 'state', seconds_to_ns(0.001)),
               RogueMessage(0.4, 'altitude_setpoint', 0)]
"""The issue's rogue: answers stamped 2147483647 s, a state 1 ms ahead, a 1e300 m setpoint."""


class LoopTap:
    """The loop's own newest message per input topic (for true duplicates)."""

    def __init__(self, probe: Probe) -> None:
        """Record the loop's state, answers and setpoint."""
        self.states = probe.record(Odometry, topics.STATE, qos.LOOP_QOS)
        self.baseline = probe.record(WrenchStamped, topics.THRUST_BASELINE, qos.LOOP_QOS)
        self.adaptive = probe.record(WrenchStamped, topics.THRUST_ADAPTIVE, qos.LOOP_QOS)
        self.setpoint = probe.record(PointStamped, topics.SETPOINT, qos.SETPOINT_QOS)

    def newest(self, topic: str):
        """Return the newest message (by stamp) recorded on ``topic`` so far, or None."""
        got = {'state': self.states, 'thrust/baseline': self.baseline,
               'thrust/adaptive': self.adaptive, 'altitude_setpoint': self.setpoint}[topic]
        got = [m for m in got if msgs.stamp_to_ns(m.header.stamp) < FAR_FUTURE * 10 ** 9]
        return max(got, key=lambda m: msgs.stamp_to_ns(m.header.stamp)) if got else None


def publish(rogue: Rogue, tap: LoopTap, message: RogueMessage) -> None:
    """Publish one rogue message, stamped relative to the newest state the tap saw."""
    out = {'state': rogue.state, 'thrust/baseline': rogue.baseline,
           'thrust/adaptive': rogue.adaptive, 'altitude_setpoint': rogue.setpoint}[message.topic]
    if message.offset == DUPLICATE:
        own = tap.newest(message.topic)
        if own is not None:
            out.publish(own)
        return
    newest = msgs.stamp_to_ns(tap.newest('state').header.stamp)
    stamp = (FAR_FUTURE * 10 ** 9 if message.offset == FAR
             else min(newest + int(message.offset), FAR_FUTURE * 10 ** 9))
    if message.topic == 'state':
        if stamp == newest:
            out.publish(tap.newest('state'))            # a true duplicate
            return
        rogue.stamps.add(stamp)
        out.publish(msgs.make_state(stamp, ROGUE_ALTITUDE, 0.0))
    elif message.topic == 'altitude_setpoint':
        out.publish(msgs.make_setpoint(stamp, 1e300))
    else:
        msg = msgs.make_force(0, 40.0, topics.BODY_FRAME)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        out.publish(msg)


@dataclass
class RogueFlight:
    """What one lockstep flight with rogue messages gave."""

    finished: bool
    error: Optional[float]
    """Largest |altitude - offline altitude| (m); None when the flight was cut short."""
    samples: Tuple[int, int]
    """(states recorded without the rogue's, samples offline)."""
    returncode: Optional[int]


def fly(procs: Processes, probe: Probe, scenario_path: str,
        messages: List[RogueMessage], timeout: float = 90.0) -> RogueFlight:
    """Fly the scenario in lockstep, publish each message at its moment; compare offline."""
    rogue = Rogue(probe)
    tap = LoopTap(probe)
    go = probe.node.create_publisher(Bool, topics.RECORDER_READY, qos.LATCHED_QOS)
    plant = start(procs, scenario_path, True, wait_for_go=True)
    n = load_scenario(scenario_path).num_samples
    if not probe.spin_until(lambda: rogue.matched(own=1), 60.0):
        raise AssertionError(rogue.unmatched(procs))
    if tap.states:
        raise AssertionError('the plant flew before its go')
    go.publish(Bool(data=True))
    for message in sorted(messages, key=lambda m: m.moment):
        if not probe.spin_until(lambda: len(tap.states) > message.moment * n, timeout):
            break
        publish(rogue, tap, message)
    finished = probe.spin_until(lambda: plant.poll() is not None, timeout)
    probe.spin_for(1.0)
    flight = own_states(tap.states)
    offline = simulate(load_scenario(scenario_path))
    error = None
    if finished and len(flight) == len(offline.t):
        altitude = np.array([flight[t] for t in sorted(flight)])
        error = float(np.max(np.abs(altitude - ned_z_to_altitude(offline.x[:, 0]))))
    return RogueFlight(finished, error, (len(flight), len(offline.t)), plant.poll())


def describe(messages: List[RogueMessage]) -> str:
    """Return the messages of a case in one line."""
    return '; '.join(str(m) for m in messages)


def write_scenario(tmp, duration: float = 2.0, name: str = 'single.yaml') -> str:
    """Write the lockstep scenario of the sweep (250 Hz, the step at 75 %); its path."""
    path = tmp / name
    path.write_text(SCENARIO.format(duration=duration, rate=250.0, step=0.75 * duration))
    return str(path)


def kinds_covered(cases: Dict[int, List[RogueMessage]]) -> set:
    """(topic, stamp kind) pairs a set of cases covers (for the sweep's summary)."""
    seen = set()
    for messages in cases.values():
        for m in messages:
            seen.add((m.topic, m.offset if isinstance(m.offset, str) else
                      ('past' if m.offset < 0 else 'future')
                      + (' on grid' if m.offset % PERIOD_NS == 0 else ' off grid')))
    return seen
