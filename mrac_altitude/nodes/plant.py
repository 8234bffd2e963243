"""
Vertical plant simulator node: thrust/baseline + thrust/adaptive -> state.

Thin shell around the scenario's plant (``core.models.make_scenario_plant``:
the linear point mass of core.plant, or with ``model: nonlinear`` the vehicle
of core.vehicle), stepped per sample by ``core.models.plant_step`` as the
offline simulator steps it, a core.scenario.Scenario and
core.answers.AnswerRule, which decides which answers are applied over each
interval (pairing, hold, ``command_timeout``, and the scenario's faults); the
node only clocks it in one of two timing modes:

* real time (default): the plant steps on the node's clock at the sample rate
  and applies what the rule selects from the answers received so far.
* lockstep (``lockstep: true``): the plant publishes ``/clock`` and, after each
  state sample, waits until the rule has received that sample's answers before
  stepping, so a run reproduces the offline simulator sample for sample,
  faults included.  Start the other nodes with ``use_sim_time: true``.

Per interval [t_k, t_k+1] it publishes, before the state of t_k+1,
``thrust/total`` (the total thrust applied, after the limits) and
``plant/applied_answer`` (which state sample the applied answers answered),
both stamped t_k.

Scenario keys that belong to other nodes are not silently dropped
(``scenario_key_notes``): those another node's parameters fly are logged with
the parameters to set, and those no node flies over ROS (the cascade, the
state filter, the land detector, the nominal reference model: offline only)
refuse the scenario with exit code 2, naming the key.
"""

import math
import time
from typing import List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64

from .main import EXIT_BAD_INPUT, finish, NodeStartError, run
from ..core.answers import (AnswerRule, DEFAULT_ANSWER_LIMIT, DEFAULT_COMMAND_TIMEOUT,
                            Verdict)
from ..core.frames import force_up_to_ned, ned_to_force_up, state_ned_to_enu
from ..core.models import make_scenario_plant, ModelOptions, plant_step
from ..core.plant import DEFAULT_THRUST_LIMITS, SensorNoise
from ..core.scenario import Faults, load_scenario, MAX_THRUST_N, Profile, Scenario, \
    ScenarioError
from ..core.units import NS_PER_S, seconds_to_ns
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import declare, default_scenario_path, ParameterError

LOCKSTEP_T0_NS = NS_PER_S
"""Lockstep sim time starts at 1 s, so no sample has an unstamped message's zero stamp."""
SETPOINT_ACK_TIMEOUT_S = 1.0
"""
Lockstep: a setpoint change is acknowledged by its readers before the state goes out.

The two are different topics, and an events-based executor runs callbacks in
the order the messages arrive: without the acknowledgement the state of the
step's sample could reach the baseline before the new setpoint (seen under load).
"""
WAIT_LOG_PERIOD_S = 3.0
"""A wait that can last forever says what it waits for this often (s, wall time)."""
WAIT_FIRST_LOG_S = 1.0
"""A sample waiting this long (s, wall time: 250 periods at 250 Hz) for its answers is
logged, in lockstep and real time (the sim clock does not move while the loop waits)."""
MATCH_TIMEOUT_S = 10.0
"""Longest wait (s) for a subscriber on the graph to match a publisher (e.g. incompatible QoS)."""


def scenario_key_notes(scenario: Scenario) -> Tuple[List[str], List[str]]:
    """
    Say what the ROS loop makes of the scenario keys the plant node does not fly.

    Returns (refusals, notes).  A refusal names a setting no node flies over ROS
    (only the offline simulator does: the state filter), so a flight would not be
    the scenario; a note names a key the plant does not apply and says which
    node's parameters fly it (the cascade baseline, the nominal reference model,
    the land detector, adaptation, gamma), or (``model: nonlinear``) what the
    plant's own thrust limits give way to.
    """
    models = scenario.models
    refusals = []
    notes = []
    if models.baseline != 'thesis':
        notes.append(f'baseline: {models.baseline} is flown by the baseline node: start it with '
                     f'controller:={models.baseline} and the cascade.* gains of the scenario')
    if models.reference_model != 'thesis':
        notes.append(f'reference_model: {models.reference_model} is flown by the augmenter '
                     f'node: start it with reference_model:={models.reference_model} '
                     "k1:='[0.0, 0.0]'")
    if models.state_filter is not None:
        refusals.append('state_filter (no node filters the state: the controllers see the '
                        "plant's state)")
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
    if models.model == 'nonlinear':
        vehicle = models.vehicle
        limits = f'{vehicle.thrust_min_up:g}..{vehicle.thrust_max_up:g} N'
        notes.append(f'model: nonlinear: the rotors bound the thrust to {limits} (vehicle); '
                     'offline the baseline knows that range for its anti-windup: start the '
                     'baseline node with thrust_limits_enabled:=true '
                     f'thrust_min:={vehicle.thrust_min_up!r} '
                     f'thrust_max:={vehicle.thrust_max_up!r}, and the augmenter node with '
                     f'thrust_min:={vehicle.thrust_min_up!r} '
                     f'thrust_max:={vehicle.thrust_max_up!r} (its saturation awareness)')
        if scenario.thrust_limits is not None:
            notes.append(f'thrust_limits {list(scenario.thrust_limits)!r} not applied with '
                         f'model: nonlinear (nor offline): the rotors bound the thrust to '
                         f'{limits}')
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


class StartWait:
    """
    What the plant waits for before its first sample, logged every few seconds.

    In order: ``wait_subscribers`` matched subscribers on state; no subscriber on
    the graph whose match with one of the plant's publishers is still pending
    (bounded by MATCH_TIMEOUT_S, e.g. for an incompatible QoS); a recorder
    on the graph (a publisher of recorder/ready) reporting ready, bounded by
    ``recorder_timeout`` unless ``wait_for_recorder`` asks to wait without limit;
    then ``start_delay``.
    """

    def __init__(self, node: 'PlantNode', subscribers: int, wait_for_recorder: bool,
                 recorder_timeout: float, start_delay: float) -> None:
        """Wait for ``node`` with these settings (s, wall time)."""
        self.node = node
        self.subscribers = int(subscribers)
        self.wait_for_recorder = wait_for_recorder
        self.recorder_timeout = recorder_timeout
        self.start_delay = start_delay
        self.recorder_ready = False
        self.created_at = time.monotonic()
        self.logged_at = self.created_at
        self.ready_since: Optional[float] = None
        self.started_at = self.created_at

    def pending(self) -> List[str]:
        """Return what is still awaited, in words (empty: ready to fly)."""
        node = self.node
        waited = time.monotonic() - self.created_at
        have = node.pub_state.get_subscription_count()
        if have < self.subscribers:
            return [f'{self.subscribers} subscribers on {node.pub_state.topic_name} '
                    f'(have {have})']
        out = []
        if waited < MATCH_TIMEOUT_S:
            for pub in node.publishers:
                on_graph = node.count_subscribers(pub.topic_name)
                if on_graph > pub.get_subscription_count():
                    out.append(f'{pub.topic_name}: {on_graph - pub.get_subscription_count()} '
                               'subscriber(s) on the graph not matched yet')
        recorder_on_graph = node.count_publishers(
            node.resolve_topic_name(topics.RECORDER_READY)) > 0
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
        now = time.monotonic()
        if pending:
            self.ready_since = None
            if now - self.logged_at >= WAIT_LOG_PERIOD_S:
                self.logged_at = now
                self.node.get_logger().info(f'waiting {now - self.created_at:.0f} s for: '
                                            + '; '.join(pending))
            return False
        if self.ready_since is None:
            self.ready_since = now
            waited = now - self.created_at
            if waited >= self.recorder_timeout and not self.recorder_ready and (
                    self.node.count_publishers(
                        self.node.resolve_topic_name(topics.RECORDER_READY)) > 0):
                self.node.get_logger().warn(f'the recorder did not report ready within '
                                            f'{self.recorder_timeout:g} s; flying anyway')
        if now - self.ready_since < self.start_delay:
            return False
        self.started_at = now
        self.node.get_logger().info(f'first sample after {now - self.created_at:.3f} s of '
                                    'waiting for the other nodes')
        return True


class PlantNode(Node):
    """The vertical dynamics (z' = w, w' = g + (u1 + d)/m, or the nonlinear vehicle)."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, load the scenario, start the loop."""
        super().__init__('plant', **kwargs)
        try:
            self._start()
        except (ParameterError, ScenarioError) as exc:
            raise NodeStartError(f'plant: {exc}', EXIT_BAD_INPUT) from None

    def _start(self) -> None:
        declare(self, 'scenario', default_scenario_path(),
                "Scenario YAML (mass, disturbance, setpoint, rate); '' flies without one "
                '(constant mass, no disturbance, setpoint from the topic)', read_only=True)
        declare(self, 'rate_hz', 250.0, 'Sample rate (Hz) when no scenario is given; a '
                "scenario's rate_hz takes precedence", read_only=True,
                float_range=(1.0, 5000.0))
        declare(self, 'mass', 1.51, 'Vehicle mass (kg) when no scenario is given',
                read_only=True, float_range=(0.01, 1000.0))
        declare(self, 'initial_altitude', 0.0, 'Altitude (m, up) at t = 0; model: nonlinear '
                'starts landed at 0 and refuses another value', read_only=True,
                float_range=(-1.0e4, 1.0e4))
        declare(self, 'substeps', 4, 'RK4 substeps per sample', read_only=True,
                int_range=(1, 1000))
        declare(self, 'altitude_noise_std', 0.0, "Altitude sensor noise std (m); a scenario's "
                'noise takes precedence (and is shown here)', float_range=(0.0, 10.0))
        declare(self, 'vertical_speed_noise_std', 0.0, 'Vertical speed noise std (m/s); a '
                "scenario's noise takes precedence (and is shown here)",
                float_range=(0.0, 10.0))
        declare(self, 'noise_seed', 0, "Seed of the sensor noise; a scenario's noise.seed "
                'takes precedence', read_only=True, int_range=(0, 2 ** 31 - 1))
        declare(self, 'thrust_min', DEFAULT_THRUST_LIMITS[0], 'Lowest total thrust the '
                "vehicle makes (N, up); a scenario's thrust_limits take precedence; "
                "model: nonlinear: the rotors' range instead",
                read_only=True, float_range=(0.0, MAX_THRUST_N))
        declare(self, 'thrust_max', DEFAULT_THRUST_LIMITS[1], 'Highest total thrust the '
                "vehicle makes (N, up); a scenario's thrust_limits take precedence; "
                "model: nonlinear: the rotors' range instead",
                read_only=True, float_range=(0.0, MAX_THRUST_N))
        declare(self, 'thrust_answer_limit', DEFAULT_ANSWER_LIMIT, 'Thrust answers with '
                '|force| beyond this (N) are rejected and counted, like NaN',
                float_range=(1.0, 1.0e9))
        declare(self, 'lockstep', False, "Publish /clock and wait for each sample's thrust "
                'answers before stepping', read_only=True)
        declare(self, 'lockstep_wait_adaptive', True,
                'Wait for thrust/adaptive too (in lockstep every sample, in real time the '
                'first one); false: fly the baseline alone',
                read_only=True)
        declare(self, 'wait_subscribers', 2, 'Start flying once state has this many '
                'subscribers (2: baseline and augmenter; 3 with a recorder; 0: at once)',
                read_only=True, int_range=(0, 100))
        declare(self, 'wait_for_recorder', False, 'Also wait until a recorder reports on '
                'recorder/ready that every topic it records has a publisher', read_only=True)
        declare(self, 'recorder_timeout', 10.0, 'Wait at most this long (s, wall time) for '
                'a recorder found on the graph to report recorder/ready before the first '
                'sample (wait_for_recorder: wait without limit)', read_only=True,
                float_range=(0.0, 3600.0))
        declare(self, 'start_delay', 0.0, 'Wait this long (s, wall time) after the '
                'subscribers are there before the first sample, e.g. for a recorder to '
                'discover every publisher', read_only=True, float_range=(0.0, 60.0))
        declare(self, 'clock_period', 0.01, 'In lockstep, publish /clock at most this often '
                "(s of simulated time; 0: every sample), like a simulator's clock rate",
                read_only=True, float_range=(0.0, 1.0))
        declare(self, 'lockstep_retry', 0.2, 'In lockstep, republish a sample whose answers '
                'have not come after this long (s, wall time)', float_range=(0.01, 10.0))
        declare(self, 'command_timeout', DEFAULT_COMMAND_TIMEOUT, 'If the newest applicable '
                'pair of answers is for a sample older than this (s), the newest u_b is held '
                "and the last pair's u_a held, whole over 2.5 s of newer u_b, then faded "
                'out over 1 s (core/answers.py); both are reported', float_range=(0.0, 10.0))
        declare(self, 'publish_setpoint', True,
                "Publish the scenario's setpoint on altitude_setpoint (at the first sample "
                'and whenever it changes)')
        declare(self, 'exit_at_end', False,
                'Shut the node down after the last sample of the scenario', read_only=True)
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))

        p = self.get_parameter
        self.lockstep = bool(p('lockstep').value)
        if self.lockstep and p('use_sim_time').value:
            # The lockstep plant is the clock's source: waiting for its own /clock would
            # hang.  Like a simulator, it runs on its own time and ignores the request.
            self.get_logger().warn('use_sim_time:=true ignored: a lockstep plant publishes '
                                   '/clock itself (only the other nodes use sim time)')
            self.set_parameters([Parameter('use_sim_time', value=False)])
        self.scenario = self._load(p('scenario').value)
        model = self.scenario.models if self.scenario else ModelOptions()
        if self.scenario is not None:
            refusals, notes = scenario_key_notes(self.scenario)
            if refusals:
                raise NodeStartError(
                    f'plant: scenario {p("scenario").value}: no node flies over ROS (only '
                    'the offline simulator): ' + '; '.join(refusals), code=EXIT_BAD_INPUT)
            for note in notes:
                self.get_logger().warn(f'scenario {note}')
        self.rate_hz = self.scenario.rate_hz if self.scenario else p('rate_hz').value
        self.period_ns = int(round(NS_PER_S / self.rate_hz))
        self.dt = self.period_ns / NS_PER_S
        mass = self.scenario.mass if self.scenario else Profile([0.0], [p('mass').value])
        disturbance = self.scenario.disturbance if self.scenario else Profile([0.0], [0.0])
        self.setpoint_profile = self.scenario.setpoint if self.scenario else None
        limits = self.scenario.thrust_limits if self.scenario else None
        if limits is None:
            limits = (p('thrust_min').value, p('thrust_max').value)
            if limits[0] >= limits[1]:
                raise NodeStartError('plant: thrust_min must be below thrust_max, got '
                                     f'{limits[0]:g} >= {limits[1]:g}', code=EXIT_BAD_INPUT)
            if model.model == 'nonlinear' and limits != DEFAULT_THRUST_LIMITS:
                self.get_logger().warn('thrust_min/thrust_max not applied with model: '
                                       'nonlinear: the rotors bound the thrust (vehicle)')
        try:
            self.plant = make_scenario_plant(model, mass, disturbance,
                                             initial_altitude=p('initial_altitude').value,
                                             substeps=p('substeps').value,
                                             thrust_limits=limits)
        except ValueError as exc:
            raise NodeStartError(f'plant: {exc}', code=EXIT_BAD_INPUT) from None
        self.model = model.model
        self.disturbance_up = disturbance
        noise = self.scenario.noise if self.scenario else None
        if noise is not None:
            self.noise = SensorNoise(noise.altitude_std, noise.vertical_speed_std, noise.seed)
            # Show the scenario's values on the (live) parameters.
            self.set_parameters([
                Parameter('altitude_noise_std', value=noise.altitude_std),
                Parameter('vertical_speed_noise_std', value=noise.vertical_speed_std)])
        else:
            self.noise = SensorNoise(p('altitude_noise_std').value,
                                     p('vertical_speed_noise_std').value, p('noise_seed').value)
        faults = self.scenario.faults if self.scenario else Faults()
        self.answers = AnswerRule(faults, p('command_timeout').value,
                                  wait_adaptive=p('lockstep_wait_adaptive').value,
                                  answer_limit=p('thrust_answer_limit').value)
        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/plant')
        self.k = -1                      # index of the last published sample
        self.t0_ns = 0
        self.published_at = 0.0
        self.first_published_at = 0.0
        self.ready_since: Optional[float] = None
        self.rate_mark: Optional[tuple] = None
        self.recorder_ready = False
        self.last_setpoint: Optional[float] = None
        self.next_clock_ns = 0
        # Read once: read-only parameters, or (publish_setpoint) kept by _apply_parameters.
        self.clock_period_ns = seconds_to_ns(p('clock_period').value)
        self.exit_at_end = bool(p('exit_at_end').value)
        self.publish_setpoint = bool(p('publish_setpoint').value)
        self.start_wait = StartWait(self, p('wait_subscribers').value,
                                    bool(p('wait_for_recorder').value),
                                    p('recorder_timeout').value, p('start_delay').value)
        # One message per per-sample publisher, filled in place (no construction per sample).
        self._msg_state, self._msg_dist, self._msg_total = (Odometry(), WrenchStamped(),
                                                            WrenchStamped())
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if faults.active:
            self.get_logger().warn(
                f'scenario faults: adaptive_delay {faults.adaptive_delay:g} s, baseline_delay '
                f'{faults.baseline_delay:g} s, adaptive_drop {faults.adaptive_drop:g}')

        self.pub_state = qos.quiet_publisher(self, Odometry, topics.STATE, qos.LOOP_QOS)
        self.pub_setpoint = qos.quiet_publisher(self, PointStamped, topics.SETPOINT,
                                                qos.SETPOINT_QOS)
        self.pub_total = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_TOTAL,
                                             qos.LOOP_QOS)
        self.pub_applied = qos.quiet_publisher(self, TimeReference, topics.PLANT_APPLIED_ANSWER,
                                               qos.LOOP_QOS)
        self.pub_mass = qos.quiet_publisher(self, Float64, topics.PLANT_MASS, qos.TELEMETRY_QOS)
        self.pub_dist = qos.quiet_publisher(self, WrenchStamped, topics.PLANT_DISTURBANCE,
                                            qos.TELEMETRY_QOS)
        self.pub_diag = qos.quiet_publisher(self, DiagnosticArray, topics.DIAGNOSTICS,
                                            qos.DIAGNOSTICS_QOS)
        self.pub_clock = (qos.quiet_publisher(self, Clock, topics.CLOCK, qos.CLOCK_QOS)
                          if self.lockstep else None)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_BASELINE, self._on_baseline,
                               qos.LOOP_QOS)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_ADAPTIVE, self._on_adaptive,
                               qos.LOOP_QOS)
        # Always: a recorder already on the graph is waited for (bounded), see StartWait.
        qos.quiet_subscription(self, Bool, topics.RECORDER_READY, self._on_recorder_ready,
                               qos.LATCHED_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        if self.lockstep:
            self.create_timer(0.02, self._lockstep_watchdog)
        else:
            self.create_timer(self.dt, self._tick)
        self.get_logger().info(
            f"plant ready: {'lockstep' if self.lockstep else 'real time'} at "
            f'{self.rate_hz:g} Hz, model {self.model}, '
            f'scenario {p("scenario").value or "(none)"}')

    # --- set-up ---------------------------------------------------------------------
    def _load(self, path: str) -> Optional[Scenario]:
        if not path:
            return None
        try:
            return load_scenario(path)
        except ScenarioError as exc:
            raise NodeStartError(f'plant: bad scenario: {exc}', code=EXIT_BAD_INPUT) from exc

    def _check_parameters(self, params) -> SetParametersResult:
        """Validate only: every live parameter's range is checked by rclpy already."""
        return SetParametersResult(successful=True, reason='')

    def _apply_parameters(self, params) -> None:
        for prm in params:
            if prm.name == 'altitude_noise_std':
                self.noise.std[0] = prm.value
            elif prm.name == 'vertical_speed_noise_std':
                self.noise.std[1] = prm.value
            elif prm.name == 'command_timeout':
                self.answers.set_command_timeout(prm.value)
            elif prm.name == 'publish_setpoint':
                self.publish_setpoint = bool(prm.value)

    # --- answers ----------------------------------------------------------------------
    def _answer(self, msg: WrenchStamped, what: str, offer) -> None:
        try:
            t_ns, force_up = msgs.parse_force(msg)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), what, str(exc))
            return
        verdict = offer(t_ns, force_up_to_ned(force_up))
        if verdict.rejected:
            self.health.reject(self.get_logger(), what, _REASONS[verdict].format(
                t=t_ns / NS_PER_S, f=force_up))
        self._lockstep_try_advance()

    def _on_recorder_ready(self, msg: Bool) -> None:
        self.recorder_ready = self.recorder_ready or bool(msg.data)
        self.start_wait.recorder_ready = self.recorder_ready

    def _on_baseline(self, msg: WrenchStamped) -> None:
        self._answer(msg, 'thrust_baseline', self.answers.offer_baseline)

    def _on_adaptive(self, msg: WrenchStamped) -> None:
        self._answer(msg, 'thrust_adaptive', self.answers.offer_adaptive)

    # --- the loop ---------------------------------------------------------------------
    def _sample_ns(self, k: int) -> int:
        return self.t0_ns + k * self.period_ns

    def _publish_sample(self, repeat: bool = False) -> None:
        """
        Publish /clock, the setpoint when it changes, the state, then ground truth.

        The setpoint goes out before the state so the baseline has it for this
        sample (transient local, so a late subscriber still gets the latest);
        ground truth goes out after the state, off the loop's critical path.
        """
        t_ns = self._sample_ns(self.k)
        t = self.k * self.dt
        if self.pub_clock is not None and t_ns >= self.next_clock_ns:
            self.pub_clock.publish(Clock(clock=msgs.ns_to_stamp(t_ns)))
            self.next_clock_ns = t_ns + self.clock_period_ns
        if not repeat:
            self.measured = self.noise.measure(self.plant.x)
        self.answers.publish(t_ns)
        if self.setpoint_profile is not None and self.publish_setpoint:
            setpoint = self.setpoint_profile(t)
            if setpoint != self.last_setpoint:
                self.pub_setpoint.publish(msgs.make_setpoint(t_ns, setpoint))
                self.last_setpoint = setpoint
                if self.lockstep and not self.pub_setpoint.wait_for_all_acked(
                        Duration(seconds=SETPOINT_ACK_TIMEOUT_S)):
                    self.get_logger().warn('a subscriber did not acknowledge the new setpoint '
                                           f'within {SETPOINT_ACK_TIMEOUT_S:g} s')
        altitude, speed = state_ned_to_enu(self.measured)
        var = self.noise.std ** 2
        self.pub_state.publish(msgs.make_state(t_ns, altitude, speed, var[0], var[1],
                                               out=self._msg_state))
        self.published_at = time.monotonic()
        if not repeat:
            self.first_published_at = self.published_at
        if not repeat:
            self.pub_mass.publish(msgs.make_float(self.plant.mass(t)))
            self.pub_dist.publish(msgs.make_force(t_ns, self.disturbance_up(t),
                                                  topics.WORLD_FRAME, out=self._msg_dist))

    def _fly_interval(self, t_ns: int) -> float:
        """
        Fly [t_k, t_k+1] with the answers the rule selects (core.models.plant_step).

        Reports the thrust applied (N, NED, returned) and the answers' sample.
        """
        applied = self.answers.select(t_ns)
        if applied.baseline_stamp_ns is not None and applied.baseline_stamp_ns < t_ns:
            self.health.count('late_answers')
        self.health.warn('thrust_baseline', applied.baseline_stale,
                         'thrust/baseline stale (held)')
        self.health.warn('thrust_adaptive', applied.adaptive_stale and self.answers.adaptive_seen,
                         'thrust/adaptive stale (counted as 0)')
        thrust = plant_step(self.plant, applied.thrust_baseline, applied.thrust_adaptive,
                            self.dt)
        self.pub_total.publish(msgs.make_force(t_ns, ned_to_force_up(thrust), topics.BODY_FRAME,
                                               out=self._msg_total))
        self.pub_applied.publish(msgs.make_time_reference(
            t_ns, applied.baseline_stamp_ns or 0, applied.source))
        return thrust

    def _wait_delivered(self, timeout_s: float = 2.0) -> None:
        """Before exiting, wait (bounded) until every reader has the last samples."""
        for pub in (self.pub_state, self.pub_total, self.pub_applied, self.pub_mass,
                    self.pub_dist):
            if not pub.wait_for_all_acked(Duration(seconds=timeout_s)):
                self.get_logger().warn(f'{pub.topic_name}: not every reader acknowledged '
                                       f'the last samples within {timeout_s:g} s')

    def _step(self) -> None:
        """Integrate from sample k to k+1 and publish sample k+1 (or finish)."""
        t_ns = self._sample_ns(self.k)
        if self.scenario is not None and self.k + 1 >= self.scenario.num_samples:
            if self.exit_at_end:
                if getattr(self, 'exit_code', None) is None:
                    late = self.health.counters.get('late_answers', 0)
                    steps = max(self.k, 1)
                    self.get_logger().info(
                        f'scenario finished after {self.k + 1} samples in '
                        f'{time.monotonic() - self.start_wait.started_at:.3f} s of wall time; '
                        f'answers late (not in within one period) at {late} of {steps} steps '
                        f'({100.0 * late / steps:.2f} %)')
                    self._wait_delivered()
                finish(self, 0)
                return
        self._fly_interval(t_ns)
        if not all(math.isfinite(v) for v in self.plant.x):
            self.get_logger().fatal('plant state diverged; stopping')
            finish(self, 3)
            return
        self.k += 1
        self._publish_sample()

    def _controllers_ready(self) -> bool:
        return self.start_wait.ready()

    def _tick(self) -> None:
        """Real-time timer."""
        if self.k < 0:
            if not self._controllers_ready():
                return
            self.t0_ns = self.get_clock().now().nanoseconds
            self.k = 0
            self._publish_sample()
            return
        if self.k == 0 and not self._answers_ready():
            # Hold at the initial state until the controllers answer, then fly.
            self._log_answer_wait(time.monotonic() - self.start_wait.started_at)
            self._publish_sample(repeat=True)
            return
        self._step()

    def _answers_ready(self) -> bool:
        """Return True when sample k has its u_b (and, unless told not to wait, u_a)."""
        return self.answers.ready(self._sample_ns(self.k))

    def _lockstep_try_advance(self) -> None:
        if self.lockstep and self.k >= 0 and self._answers_ready():
            self._step()

    def _lockstep_watchdog(self) -> None:
        """Start once the controllers are there; republish a sample left unanswered."""
        if self.k < 0:
            if self._controllers_ready():
                self.t0_ns = LOCKSTEP_T0_NS
                self.k = 0
                self._publish_sample()
            return
        waited = time.monotonic() - self.published_at
        if waited > self.get_parameter('lockstep_retry').value:
            self.health.count('lockstep_retries')
            self._log_answer_wait(time.monotonic() - self.first_published_at)
            self._publish_sample(repeat=True)

    def _log_answer_wait(self, waited: float) -> None:
        """Log which answers a waiting sample lacks, after WAIT_FIRST_LOG_S, then periodically."""
        now = time.monotonic()
        if waited < WAIT_FIRST_LOG_S or now - self.start_wait.logged_at < WAIT_LOG_PERIOD_S:
            return
        self.start_wait.logged_at = now
        wanted = ' and '.join(self.answers.missing(self._sample_ns(self.k))) or 'nothing'
        self.get_logger().warn(f'sample {self.k} ({self.k * self.dt:.3f} s) waits '
                               f'{waited:.1f} s (wall time) for its answers on {wanted} '
                               f'(republished every '
                               f'{self.get_parameter("lockstep_retry").value:g} s)')

    def _report(self) -> None:
        now = self._sample_ns(max(self.k, 0)) if self.lockstep else \
            self.get_clock().now().nanoseconds
        self.health.put('sample', self.k)
        self.health.put('sim_time_s', round(max(self.k, 0) * self.dt, 4))
        self.health.put('rate_hz', self.rate_hz)
        wall = time.monotonic()
        if self.k >= 0 and self.rate_mark is not None:
            k0, w0 = self.rate_mark
            achieved = (self.k - k0) / max(wall - w0, 1e-9)
            self.health.put('achieved_rate_hz', round(achieved, 1))
            self.health.put('real_time_factor', round(achieved / self.rate_hz, 3))
            if not self.lockstep:
                # The timer cannot keep up: simulated time runs slow (RTF < 1), it never
                # skips samples; reported so nobody mistakes it for real time.
                self.health.warn('realtime', achieved < 0.9 * self.rate_hz,
                                 'running slower than real time')
        self.rate_mark = (max(self.k, 0), wall)
        self.health.put('mode', 'lockstep' if self.lockstep else 'real time')
        self.health.put('model', self.model)
        if self.model == 'nonlinear':
            self.health.put('rotor_speed_rad_s', round(self.plant.rotor_speed, 3))
        for key, n in self.answers.counts.items():
            self.health.put(f'answers_{key}', n)
        for topic in (topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE):
            self.health.report_publishers(self, topic)
        self.pub_diag.publish(self.health.array(now))


_REASONS = {
    Verdict.FUTURE: 'stamp {t:.9f} s is after every sample the plant published',
    Verdict.FOREIGN: 'stamp {t:.9f} s is not a sample the plant published',
    Verdict.EXPIRED: 'stamp {t:.9f} s is older than the samples the plant keeps',
    Verdict.IMPLAUSIBLE: 'force {f:g} N beyond thrust_answer_limit',
}


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude plant`."""
    return run(PlantNode, args, 'plant')


if __name__ == '__main__':
    raise SystemExit(main())
