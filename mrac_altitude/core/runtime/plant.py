"""
The plant node's runtime: its clocking, answer intake and start-up wait, without ROS.

``PlantRuntime`` clocks the scenario's plant in one of two modes (real time:
a timer at the sample rate; lockstep: a sample is flown once its answers are
in, and republished when they do not come) and returns what the node then
publishes: per interval an ``Interval`` (thrust/total and plant/applied_answer,
stamped at its start), per sample a ``Sample`` (/clock, the setpoint when it
changes, the state, ground truth), and ``Finish`` at the end.  The wall clock
is injected (``wall_s``, monotonic s).
"""

import math
import time
from typing import Callable, List, NamedTuple, Optional, Tuple

from .tally import NullLog, Tally
from ..answers import AnswerRule, Verdict
from ..frames import (acceleration_ned_to_specific_force_up, force_up_to_ned, ned_to_force_up,
                      state_ned_to_enu)
from ..models import (make_scenario_plant, measure, ModelOptions, plant_step, SensorChain,
                      vehicle_thrust_limits)
from ..plant import DEFAULT_THRUST_LIMITS
from ..scenario import Profile, Scenario
from ..units import NS_PER_S

LOCKSTEP_T0_NS = NS_PER_S
"""Lockstep sim time starts at 1 s, so no sample has an unstamped message's zero stamp."""
WAIT_LOG_PERIOD_S = 3.0
"""A wait that can last forever says what it waits for this often (s, wall time)."""
WAIT_FIRST_LOG_S = 1.0
"""A sample waiting this long (s, wall time: 250 periods at 250 Hz) for its answers is
logged, in lockstep and real time (the sim clock does not move while the loop waits)."""
MATCH_TIMEOUT_S = 10.0
"""Longest wait (s) for a subscriber on the graph to match a publisher (e.g. incompatible QoS)."""
ANSWER_REASONS = {
    Verdict.FUTURE: 'stamp {t:.9f} s is after every sample the plant published',
    Verdict.FOREIGN: 'stamp {t:.9f} s is not a sample the plant published',
    Verdict.EXPIRED: 'stamp {t:.9f} s is older than the samples the plant keeps',
    Verdict.IMPLAUSIBLE: 'force {f:g} N beyond thrust_answer_limit',
}
"""Why an answer was rejected, by the rule's verdict."""
SENSOR_TOPICS = 'sensors/imu and sensors/altitude_pose'
"""What a plant flying a scenario with a state filter publishes instead of state."""


def scenario_key_notes(scenario: Scenario) -> Tuple[List[str], List[str]]:
    """
    Say what the ROS loop makes of the scenario keys the plant node does not fly.

    Returns (refusals, notes).  A refusal names a setting no node flies over ROS
    (only the offline simulator), so a flight would not be the scenario (none at
    present); a note names a key the plant does not apply and says which node
    flies it and with which parameters (the state filter, the cascade baseline,
    the nominal reference model, the land detector, adaptation, gamma), or
    (``model: nonlinear``) what the plant's own thrust limits give way to.
    """
    models = scenario.models
    refusals = []
    notes = []
    if models.baseline != 'thesis':
        notes.append(f'baseline: {models.baseline} is flown by the baseline node: start it with '
                     f'controller:={models.baseline} and the cascade.* gains of the scenario')
    loop = models.loop_design
    if models.reference_model == 'thesis':
        k1 = [float(v) for v in models.design().k1]
        notes.append('reference_model: thesis is flown by the augmenter and baseline nodes: '
                     f'start the augmenter with reference_model:=thesis and both with '
                     f'"k1:={k1!r}" (as config/mrac_altitude.yaml does for the thesis)')
    if loop is not None:
        bounds = (f'max_disturbance:={loop.max_disturbance!r} '
                  f'adaptive_thrust_limit:={loop.adaptive_thrust_limit!r}'
                  + ('' if loop.mass_range is None
                     else f' "mass_range:={list(loop.mass_range)!r}"'))
        notes.append(f'design is flown by the baseline and augmenter nodes (the design tool '
                     f'writes their parameter file beside the scenario): start both with '
                     f'nominal_mass:={loop.nominal_mass!r} "k1:={list(loop.k1)!r}", the '
                     f'baseline with "poles:={list(loop.baseline_poles)!r}", the augmenter '
                     f'with "observer_gain:={list(loop.observer_gain)!r}" {bounds}')
    if models.state_filter is not None:
        notes.append('state_filter is flown by the estimator node: the plant publishes '
                     f'{SENSOR_TOPICS} instead of state; start the estimator with the same '
                     'scenario (bringup --estimator), it publishes state')
    if models.land_detector is not None:
        notes.append('land_detector is flown by the augmenter node: start it with '
                     'land_detector.enabled:=true and the land_detector.* thresholds of the '
                     'scenario')
    if not scenario.adaptation:
        notes.append('adaptation: false is flown by the augmenter node: start it with '
                     'adaptation_enabled:=false')
    if scenario.gamma is not None:
        notes.append(f'gamma is flown by the augmenter node: start it with '
                     f'gamma:={list(scenario.gamma)!r}')
    if models.rotor_bounded:
        lo, hi = vehicle_thrust_limits(models)
        limits = f'{lo:g}..{hi:g} N'
        notes.append(f'model: {models.model}: the rotors bound the thrust to {limits}; '
                     'offline the baseline knows that range for its anti-windup: start the '
                     'baseline node with thrust_limits_enabled:=true '
                     f'thrust_min:={lo!r} thrust_max:={hi!r}, and the augmenter node with '
                     f'thrust_min:={lo!r} thrust_max:={hi!r} (its saturation awareness)')
        if scenario.thrust_limits is not None:
            notes.append(f'thrust_limits {list(scenario.thrust_limits)!r} not applied with '
                         f'model: {models.model} (nor offline): the rotors bound the thrust '
                         f'to {limits}')
    elif scenario.thrust_limits is not None:
        lo, hi = scenario.thrust_limits
        notes.append(f'thrust_limits {list(scenario.thrust_limits)!r} are applied here; the '
                     f'baseline node knows them from thrust_min:={float(lo)!r} '
                     f'thrust_max:={float(hi)!r} (its anti-windup), the augmenter node from '
                     f'the same (its saturation awareness)')
    if models.baseline_thrust_limits == 'unlimited':
        notes.append('baseline_thrust_limits: unlimited is flown by the baseline node: start '
                     'it with thrust_limits_enabled:=false')
    return refusals, notes


class PlantSetup(NamedTuple):
    """The plant a flight flies, at its sample rate (Hz), and its disturbance (N up, of t)."""

    rate_hz: float
    plant: object
    disturbance_up: Profile
    model: str


def scenario_plant(scenario: Optional[Scenario], rate_hz: float, mass: float,
                   thrust_limits: Tuple[float, float], initial_altitude: float, substeps: int,
                   log=None) -> PlantSetup:
    """
    Return the plant the scenario flies, or without one the parameters' (ValueError: why not).

    Without a scenario: constant ``mass`` (kg), no disturbance, ``thrust_limits``
    (N up; with ``model: nonlinear`` a scenario's rotors bound the thrust instead,
    which ``log`` warns about when the limits are not the defaults).
    """
    log = NullLog() if log is None else log
    model = scenario.models if scenario else ModelOptions()
    rate = scenario.rate_hz if scenario else rate_hz
    masses = scenario.mass if scenario else Profile([0.0], [mass])
    disturbance = scenario.disturbance if scenario else Profile([0.0], [0.0])
    limits = scenario.thrust_limits if scenario else None
    if limits is None:
        limits = tuple(thrust_limits)
        if limits[0] >= limits[1]:
            raise ValueError('thrust_min must be below thrust_max, got '
                             f'{limits[0]:g} >= {limits[1]:g}')
        if model.rotor_bounded and limits != tuple(DEFAULT_THRUST_LIMITS):
            log.warn(f'thrust_min/thrust_max not applied with model: {model.model}: the '
                     'rotors bound the thrust')
    plant = make_scenario_plant(model, masses, disturbance, initial_altitude=initial_altitude,
                                substeps=substeps, thrust_limits=limits,
                                effectiveness=(scenario.thrust_effectiveness
                                               if scenario else None))
    return PlantSetup(rate, plant, disturbance, model.model)


class StartWait:
    """
    What the plant waits for before its first sample, logged every few seconds.

    In order: ``subscribers`` matched subscribers on state; no subscriber on
    the graph whose match with one of the plant's publishers is still pending
    (bounded by MATCH_TIMEOUT_S, e.g. for an incompatible QoS); a recorder
    on the graph (a publisher of recorder/ready) reporting ready, bounded by
    ``recorder_timeout`` unless ``wait_for_recorder`` asks to wait without limit;
    then ``start_delay``.  ``graph`` answers ``state_subscribers()`` ((topic,
    matched count)), ``unmatched()`` ([(topic, subscribers not matched yet)])
    and ``recorder_on_graph()``.
    """

    def __init__(self, graph, subscribers: int, wait_for_recorder: bool,
                 recorder_timeout: float, start_delay: float, log=None,
                 wall_s: Callable[[], float] = time.monotonic) -> None:
        """Wait on ``graph`` with these settings (s, wall time from ``wall_s``)."""
        self.graph = graph
        self.log = NullLog() if log is None else log
        self.wall_s = wall_s
        self.subscribers = int(subscribers)
        self.wait_for_recorder = wait_for_recorder
        self.recorder_timeout = recorder_timeout
        self.start_delay = start_delay
        self.recorder_ready = False
        self.created_at = wall_s()
        self.logged_at = self.created_at
        self.ready_since: Optional[float] = None
        self.started_at = self.created_at

    def pending(self) -> List[str]:
        """Return what is still awaited, in words (empty: ready to fly)."""
        waited = self.wall_s() - self.created_at
        topic, have = self.graph.state_subscribers()
        if have < self.subscribers:
            return [f'{self.subscribers} subscribers on {topic} (have {have})']
        out = []
        if waited < MATCH_TIMEOUT_S:
            for name, missing in self.graph.unmatched():
                out.append(f'{name}: {missing} subscriber(s) on the graph not matched yet')
        recorder_on_graph = self.graph.recorder_on_graph()
        if not self.recorder_ready and (self.wait_for_recorder or (
                recorder_on_graph and waited < self.recorder_timeout)):
            out.append('a recorder to report recorder/ready' if recorder_on_graph else
                       'a recorder (wait_for_recorder: none on the graph yet)')
        return out

    def ready(self) -> bool:
        """Return True once nothing is awaited and start_delay has passed; logs the wait."""
        if self.ready_since is not None and self.started_at > self.ready_since:
            return True
        pending = self.pending()
        now = self.wall_s()
        if pending:
            self.ready_since = None
            if now - self.logged_at >= WAIT_LOG_PERIOD_S:
                self.logged_at = now
                self.log.info(f'waiting {now - self.created_at:.0f} s for: ' + '; '.join(pending))
            return False
        if self.ready_since is None:
            self.ready_since = now
            waited = now - self.created_at
            if (waited >= self.recorder_timeout and not self.recorder_ready
                    and self.graph.recorder_on_graph()):
                self.log.warn(f'the recorder did not report ready within '
                              f'{self.recorder_timeout:g} s; flying anyway')
        if now - self.ready_since < self.start_delay:
            return False
        self.started_at = now
        self.log.info(f'first sample after {now - self.created_at:.3f} s of waiting for the '
                      'other nodes')
        return True


class Interval(NamedTuple):
    """What the plant applied over [t_k, t_k+1]: thrust/total and plant/applied_answer."""

    t_ns: int
    thrust_up: float
    """Total thrust applied (N, up, after the limits)."""
    answered_ns: int
    """Stamp of the state sample the applied answers answered (0: none)."""
    source: str


class Sample(NamedTuple):
    """One state sample to publish (ENU), with what goes out around it."""

    t_ns: int
    clock: bool
    """Publish /clock at t_ns first (lockstep, at most every clock_period)."""
    setpoint: Optional[float]
    """The setpoint (m, up) when it changed, to publish before the state; else None."""
    altitude: float
    vertical_speed: float
    variances: Tuple[float, float]
    truth: Optional[Tuple[float, float]]
    """(mass kg, disturbance N up) after the state; None for a repeat."""
    specific_force: Optional[float] = None
    """With a state filter: the IMU's vertical specific force (m/s^2, up; +g at rest), and
    the node publishes the sensors (altitude: the measured one) instead of the state."""
    true_state: Optional[Tuple[float, float]] = None
    """With a state filter: the true (altitude m, vertical speed m/s), ground truth."""


class Finish(NamedTuple):
    """The node's job ends with ``code`` (0: the scenario's end; ``text`` logged)."""

    code: int
    text: str


class PlantRuntime:
    """
    Clock the plant: start, fly an interval when its answers are in, republish, finish.

    Real time (``tick`` at the sample rate, ``now_ns`` the node's clock): the
    first sample waits for StartWait, then is republished until its answers
    are in; afterwards every tick flies one interval with what the answer rule
    selects.  Lockstep (``watchdog`` every few ms of wall time): the first
    sample at LOCKSTEP_T0_NS once StartWait is ready; each answer offered
    (``offer``) flies the interval as soon as the rule has the sample's answers;
    a sample unanswered for ``lockstep_retry`` s is republished.
    """

    def __init__(self, plant, noise, answers: AnswerRule, rate_hz: float, lockstep: bool,
                 start_wait: StartWait, scenario: Optional[Scenario] = None,
                 disturbance_up=None, exit_at_end: bool = False, clock_period_ns: int = 0,
                 publish_setpoint: bool = True, lockstep_retry: float = 0.2,
                 tally: Optional[Tally] = None, log=None,
                 wall_s: Callable[[], float] = time.monotonic) -> None:
        """Clock ``plant`` with ``noise`` (SensorNoise) and ``answers``."""
        self.plant, self.noise, self.answers = plant, noise, answers
        self.rate_hz = rate_hz
        self.period_ns = int(round(NS_PER_S / rate_hz))
        self.dt = self.period_ns / NS_PER_S
        self.lockstep = bool(lockstep)
        self.start_wait = start_wait
        self.scenario = scenario
        self.setpoint_profile = scenario.setpoint if scenario is not None else None
        self.disturbance_up = disturbance_up
        self.exit_at_end = bool(exit_at_end)
        self.clock_period_ns = int(clock_period_ns)
        self.publish_setpoint = bool(publish_setpoint)
        self.lockstep_retry = lockstep_retry
        self.wall_s = wall_s
        self.tally = Tally(wall_s) if tally is None else tally
        self.log = NullLog() if log is None else log
        self.k = -1                      # index of the last published sample
        self.t0_ns = 0
        self.published_at = 0.0
        self.first_published_at = 0.0
        self.rate_mark: Optional[tuple] = None
        self.last_setpoint: Optional[float] = None
        self.next_clock_ns = 0
        self.measured = None
        self.specific_force: Optional[float] = None
        self.true_state: Optional[Tuple[float, float]] = None
        models = scenario.models if scenario is not None else None
        self.sensors = (SensorChain(models, self.dt, scenario.num_samples)
                        if models is not None and models.state_filter is not None else None)
        """With a state filter: the simulator's sensor half (core.models.SensorChain)."""

    def sample_ns(self, k: int) -> int:
        """Return the stamp (ns) of sample k."""
        return self.t0_ns + k * self.period_ns

    # --- answers ----------------------------------------------------------------
    def offer(self, what: str, t_ns: int, force_up: float) -> list:
        """Offer a thrust answer ('thrust_baseline' or 'thrust_adaptive', N up); fly if due."""
        offer = (self.answers.offer_baseline if what == 'thrust_baseline'
                 else self.answers.offer_adaptive)
        verdict = offer(t_ns, force_up_to_ned(force_up))
        if verdict.rejected:
            self.tally.reject(self.log, what, ANSWER_REASONS[verdict].format(
                t=t_ns / NS_PER_S, f=force_up))
        if self.lockstep and self.k >= 0 and self._answers_ready():
            return self._step()
        return []

    def _answers_ready(self) -> bool:
        """Return True when sample k has its u_b (and, unless told not to wait, u_a)."""
        return self.answers.ready(self.sample_ns(self.k))

    # --- the loop ---------------------------------------------------------------
    def _sample(self, repeat: bool = False) -> Sample:
        """Return sample k: measured anew unless a repeat; the setpoint when it changed."""
        t_ns = self.sample_ns(self.k)
        t = self.k * self.dt
        clock = self.lockstep and t_ns >= self.next_clock_ns
        if clock:
            self.next_clock_ns = t_ns + self.clock_period_ns
        if not repeat:
            x_true = self.plant.x.copy()
            self.measured = measure(self.plant, self.noise)
            if self.sensors is not None:
                # As simulate: the measurement first, then the plant's own IMU, if any.
                imu = getattr(self.plant, 'accelerometer_ned', None)
                accel = self.sensors.sense(x_true, None if imu is None else imu())
                self.specific_force = float(acceleration_ned_to_specific_force_up(accel))
                self.true_state = state_ned_to_enu(x_true)
        self.answers.publish(t_ns)
        setpoint = None
        if self.setpoint_profile is not None and self.publish_setpoint:
            value = self.setpoint_profile(t)
            if value != self.last_setpoint:
                setpoint = self.last_setpoint = value
        altitude, speed = state_ned_to_enu(self.measured)
        var = self.noise.std ** 2
        truth = None if repeat else (self.plant.mass(t), self.disturbance_up(t))
        return Sample(t_ns, clock, setpoint, altitude, speed, (var[0], var[1]), truth,
                      self.specific_force, None if repeat else self.true_state)

    def published(self, sample: Sample) -> None:
        """Note that the node published ``sample``'s state (its wall time: retries)."""
        self.published_at = self.wall_s()
        if sample.truth is not None:
            self.first_published_at = self.published_at

    def _fly_interval(self, t_ns: int) -> Interval:
        """Fly [t_k, t_k+1] with the answers the rule selects (core.models.plant_step)."""
        applied = self.answers.select(t_ns)
        if applied.baseline_stamp_ns is not None and applied.baseline_stamp_ns < t_ns:
            self.tally.count('late_answers')
        self.tally.warn('thrust_baseline', applied.baseline_stale,
                        'thrust/baseline stale (held)')
        self.tally.warn('thrust_adaptive', applied.adaptive_stale and self.answers.adaptive_seen,
                        'thrust/adaptive stale (counted as 0)')
        thrust = plant_step(self.plant, applied.thrust_baseline, applied.thrust_adaptive,
                            self.dt)
        return Interval(t_ns, float(ned_to_force_up(thrust)), applied.baseline_stamp_ns or 0,
                        applied.source)

    def _step(self) -> list:
        """Integrate from sample k to k+1: [Interval, Sample], or [Finish]."""
        t_ns = self.sample_ns(self.k)
        if (self.scenario is not None and self.k + 1 >= self.scenario.num_samples
                and self.exit_at_end):
            late = self.tally.counters.get('late_answers', 0)
            steps = max(self.k, 1)
            return [Finish(0, f'scenario finished after {self.k + 1} samples in '
                              f'{self.wall_s() - self.start_wait.started_at:.3f} s of wall '
                              f'time; answers late (not in within one period) at {late} of '
                              f'{steps} steps ({100.0 * late / steps:.2f} %)')]
        interval = self._fly_interval(t_ns)
        if not all(math.isfinite(v) for v in self.plant.x):
            return [interval, Finish(3, 'plant state diverged; stopping')]
        self.k += 1
        return [interval, self._sample()]

    def tick(self, now_ns: int) -> list:
        """Real-time timer: start, hold the first sample until answered, or fly one interval."""
        if self.k < 0:
            if not self.start_wait.ready():
                return []
            self.t0_ns = now_ns
            self.k = 0
            return [self._sample()]
        if self.k == 0 and not self._answers_ready():
            # Hold at the initial state until the controllers answer, then fly.
            self._log_answer_wait(self.wall_s() - self.start_wait.started_at)
            return [self._sample(repeat=True)]
        return self._step()

    def watchdog(self) -> list:
        """Lockstep timer: start once the controllers are there; republish an unanswered sample."""
        if self.k < 0:
            if self.start_wait.ready():
                self.t0_ns = LOCKSTEP_T0_NS
                self.k = 0
                return [self._sample()]
            return []
        now = self.wall_s()
        if now - self.published_at > self.lockstep_retry:
            self.tally.count('lockstep_retries')
            self._log_answer_wait(now - self.first_published_at)
            return [self._sample(repeat=True)]
        return []

    def _log_answer_wait(self, waited: float) -> None:
        """Log which answers a waiting sample lacks, after WAIT_FIRST_LOG_S, then periodically."""
        now = self.wall_s()
        if waited < WAIT_FIRST_LOG_S or now - self.start_wait.logged_at < WAIT_LOG_PERIOD_S:
            return
        self.start_wait.logged_at = now
        wanted = ' and '.join(self.answers.missing(self.sample_ns(self.k))) or 'nothing'
        self.log.warn(f'sample {self.k} ({self.k * self.dt:.3f} s) waits {waited:.1f} s '
                      f'(wall time) for its answers on {wanted} (republished every '
                      f'{self.lockstep_retry:g} s)')

    def report(self) -> None:
        """Put the sample, the rates achieved, the mode and the answers' counts into the tally."""
        tally = self.tally
        tally.put('sample', self.k)
        tally.put('sim_time_s', round(max(self.k, 0) * self.dt, 4))
        tally.put('rate_hz', self.rate_hz)
        wall = self.wall_s()
        if self.k >= 0 and self.rate_mark is not None:
            k0, w0 = self.rate_mark
            achieved = (self.k - k0) / max(wall - w0, 1e-9)
            tally.put('achieved_rate_hz', round(achieved, 1))
            tally.put('real_time_factor', round(achieved / self.rate_hz, 3))
            if not self.lockstep:
                # The timer cannot keep up: simulated time runs slow (RTF < 1), it never
                # skips samples; reported so nobody mistakes it for real time.
                tally.warn('realtime', achieved < 0.9 * self.rate_hz,
                           'running slower than real time')
        self.rate_mark = (max(self.k, 0), wall)
        tally.put('mode', 'lockstep' if self.lockstep else 'real time')
        for key, n in self.answers.counts.items():
            tally.put(f'answers_{key}', n)
