"""
Vertical plant simulator node: thrust/baseline + thrust/adaptive -> state.

Thin shell around core.plant.VerticalPlant and a core.scenario.Scenario.

Two timing modes:

* real time (default): the plant steps on the node's clock at the sample rate
  and applies the latest commands, held between messages.  u_a older than
  ``command_timeout`` counts as 0 and a stale u_b is held; both are reported
  in diagnostics.
* lockstep (``lockstep: true``): the plant publishes ``/clock`` and, after each
  state sample, waits for that sample's thrust answers before stepping, so a
  run reproduces the offline simulator sample for sample, faster than real
  time.  Start the other nodes with ``use_sim_time: true``.
"""

import math
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64

from .main import run
from ..core.frames import (altitude_to_ned_z, force_up_to_ned, ned_to_force_up,
                           state_ned_to_enu)
from ..core.plant import SensorNoise, VerticalPlant
from ..core.scenario import load_scenario, Profile, Scenario, ScenarioError
from ..core.units import NS_PER_S, seconds_to_ns
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import declare, default_scenario_path

LOCKSTEP_T0_NS = NS_PER_S
"""Lockstep sim time starts at 1 s, so no sample has an unstamped message's zero stamp."""
HISTORY = 20
"""How many of the newest u_b and of the newest u_a answers are kept (by stamp) to pair them."""


class PlantNode(Node):
    """The vertical dynamics z' = w, w' = g + (u1 + d)/m driven by a scenario."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, load the scenario, start the loop."""
        super().__init__('plant', **kwargs)
        declare(self, 'scenario', default_scenario_path(),
                "Scenario YAML (mass, disturbance, setpoint, rate); '' flies without one "
                '(constant mass, no disturbance, setpoint from the topic)', read_only=True)
        declare(self, 'rate_hz', 250.0, 'Sample rate (Hz) when no scenario is given; a '
                "scenario's rate_hz takes precedence", read_only=True,
                float_range=(1.0, 5000.0))
        declare(self, 'mass', 1.51, 'Vehicle mass (kg) when no scenario is given',
                read_only=True, float_range=(0.01, 1000.0))
        declare(self, 'initial_altitude', 0.0, 'Altitude (m, up) at t = 0', read_only=True,
                float_range=(-1.0e4, 1.0e4))
        declare(self, 'substeps', 4, 'RK4 substeps per sample', read_only=True,
                int_range=(1, 1000))
        declare(self, 'altitude_noise_std', 0.0, 'Altitude sensor noise std (m)',
                float_range=(0.0, 10.0))
        declare(self, 'vertical_speed_noise_std', 0.0, 'Vertical speed noise std (m/s)',
                float_range=(0.0, 10.0))
        declare(self, 'noise_seed', 0, 'Seed of the sensor noise', read_only=True,
                int_range=(0, 2 ** 31 - 1))
        declare(self, 'thrust_min', 0.0, 'Lowest total thrust the vehicle makes (N, up)',
                read_only=True, float_range=(0.0, 1.0e5))
        declare(self, 'thrust_max', 1000.0, 'Highest total thrust the vehicle makes (N, up)',
                read_only=True, float_range=(0.0, 1.0e5))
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
        declare(self, 'start_delay', 0.0, 'Wait this long (s, wall time) after the '
                'subscribers are there before the first sample, e.g. for a recorder to '
                'discover every publisher', read_only=True, float_range=(0.0, 60.0))
        declare(self, 'clock_period', 0.01, 'In lockstep, publish /clock at most this often '
                "(s of simulated time; 0: every sample), like a simulator's clock rate",
                read_only=True, float_range=(0.0, 1.0))
        declare(self, 'lockstep_retry', 0.2, 'In lockstep, republish a sample whose answers '
                'have not come after this long (s, wall time)', float_range=(0.01, 10.0))
        declare(self, 'command_timeout', 0.05, 'Real time: u_a older than this (s) counts as '
                '0 and u_b is held; both are reported', float_range=(0.0, 10.0))
        declare(self, 'publish_setpoint', True,
                "Publish the scenario's setpoint on altitude_setpoint (at the first sample "
                'and whenever it changes)')
        declare(self, 'exit_at_end', False,
                'Shut the node down after the last sample of the scenario', read_only=True)
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))

        p = self.get_parameter
        self.scenario = self._load(p('scenario').value)
        self.rate_hz = self.scenario.rate_hz if self.scenario else p('rate_hz').value
        self.period_ns = int(round(NS_PER_S / self.rate_hz))
        self.dt = self.period_ns / NS_PER_S
        mass = self.scenario.mass if self.scenario else Profile([0.0], [p('mass').value])
        disturbance = self.scenario.disturbance if self.scenario else Profile([0.0], [0.0])
        self.setpoint_profile = self.scenario.setpoint if self.scenario else None
        if p('thrust_min').value >= p('thrust_max').value:
            raise SystemExit(self._fatal('thrust_min must be below thrust_max'))
        self.plant = VerticalPlant(mass, lambda t: force_up_to_ned(disturbance(t)),
                                   x0_ned=(altitude_to_ned_z(p('initial_altitude').value), 0.0),
                                   substeps=p('substeps').value,
                                   thrust_min_up=p('thrust_min').value,
                                   thrust_max_up=p('thrust_max').value)
        self.disturbance_up = disturbance
        self.noise = SensorNoise(p('altitude_noise_std').value,
                                 p('vertical_speed_noise_std').value, p('noise_seed').value)
        self.lockstep = bool(p('lockstep').value)
        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/plant')
        self.k = -1                      # index of the last published sample
        self.t0_ns = 0
        self.u_b: Optional[tuple] = None   # latest (stamp ns, thrust up)
        self.u_a: Optional[tuple] = None
        self.history_b: dict = {}          # stamp ns -> thrust up, last few samples
        self.history_a: dict = {}
        self.published_at = 0.0
        self.ready_since: Optional[float] = None
        self.rate_mark: Optional[tuple] = None
        self.recorder_ready = False
        self.last_setpoint: Optional[float] = None
        self.next_clock_ns = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.pub_state = qos.quiet_publisher(self, Odometry, topics.STATE, qos.LOOP_QOS)
        self.pub_setpoint = qos.quiet_publisher(self, PointStamped, topics.SETPOINT,
                                                qos.SETPOINT_QOS)
        self.pub_total = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_TOTAL,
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
        if p('wait_for_recorder').value:
            qos.quiet_subscription(self, Bool, topics.RECORDER_READY, self._on_recorder_ready,
                                   qos.LATCHED_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        if self.lockstep:
            self.create_timer(0.02, self._lockstep_watchdog)
        else:
            self.create_timer(self.dt, self._tick)
        self.get_logger().info(
            f"plant ready: {'lockstep' if self.lockstep else 'real time'} at "
            f'{self.rate_hz:g} Hz, scenario {p("scenario").value or "(none)"}')

    # --- set-up ---------------------------------------------------------------------
    def _fatal(self, text: str) -> int:
        self.get_logger().fatal(text)
        return 2

    def _load(self, path: str) -> Optional[Scenario]:
        if not path:
            return None
        try:
            return load_scenario(path)
        except ScenarioError as exc:
            raise SystemExit(self._fatal(f'bad scenario: {exc}'))

    def _on_set_parameters(self, params) -> SetParametersResult:
        for prm in params:
            if prm.name == 'altitude_noise_std':
                self.noise.std[0] = prm.value
            elif prm.name == 'vertical_speed_noise_std':
                self.noise.std[1] = prm.value
        return SetParametersResult(successful=True, reason='')

    # --- commands ---------------------------------------------------------------------
    def _command(self, msg: WrenchStamped, what: str, previous: Optional[tuple]):
        try:
            t_ns, force_up = msgs.parse_force(msg)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), what, str(exc))
            return previous
        if previous is not None and t_ns < previous[0]:
            self.health.count(f'out_of_order_{what}')
            return previous
        return (t_ns, force_up)

    def _remember(self, history: dict, command: Optional[tuple]) -> None:
        if command is not None:
            history[command[0]] = command[1]
            while len(history) > HISTORY:
                del history[min(history)]

    def _on_recorder_ready(self, msg: Bool) -> None:
        self.recorder_ready = self.recorder_ready or bool(msg.data)

    def _on_baseline(self, msg: WrenchStamped) -> None:
        self.u_b = self._command(msg, 'thrust_baseline', self.u_b)
        self._remember(self.history_b, self.u_b)
        self._lockstep_try_advance()

    def _on_adaptive(self, msg: WrenchStamped) -> None:
        self.u_a = self._command(msg, 'thrust_adaptive', self.u_a)
        self._remember(self.history_a, self.u_a)
        self._lockstep_try_advance()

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
            self.next_clock_ns = t_ns + seconds_to_ns(self.get_parameter('clock_period').value)
        if not repeat:
            self.measured = self.noise.measure(self.plant.x)
        if self.setpoint_profile is not None and self.get_parameter('publish_setpoint').value:
            setpoint = self.setpoint_profile(t)
            if setpoint != self.last_setpoint:
                self.pub_setpoint.publish(msgs.make_setpoint(t_ns, setpoint))
                self.last_setpoint = setpoint
        altitude, speed = state_ned_to_enu(self.measured)
        var = self.noise.std ** 2
        self.pub_state.publish(msgs.make_state(t_ns, altitude, speed, var[0], var[1]))
        self.published_at = time.monotonic()
        if not repeat:
            self.pub_mass.publish(msgs.make_float(self.plant.mass(t)))
            self.pub_dist.publish(msgs.make_force(t_ns, self.disturbance_up(t),
                                                  topics.WORLD_FRAME))

    def _applied_thrust_ned(self, t_ns: int) -> float:
        """
        Thrust over [t_k, t_k+1] from the commands, with staleness rules.

        u_b and u_a are applied as a pair answering the same state sample (the
        newest sample both have answered), as the thesis's u = u_a + u_b; if u_a
        is missing or older than command_timeout it counts as 0 and u_b alone is
        used (held when stale).
        """
        timeout_ns = seconds_to_ns(self.get_parameter('command_timeout').value)
        pairs = [t for t in self.history_b if t in self.history_a and t <= t_ns]
        paired = max(pairs) if pairs else None
        u_a_stale = paired is None or t_ns - paired > timeout_ns
        if u_a_stale:
            u_b_stamp = self.u_b[0] if self.u_b is not None else None
            u_b = self.u_b[1] if self.u_b is not None else 0.0
            u_a = 0.0
        else:
            u_b_stamp, u_b, u_a = paired, self.history_b[paired], self.history_a[paired]
        u_b_stale = u_b_stamp is None or t_ns - u_b_stamp > timeout_ns
        if u_b_stamp is not None and u_b_stamp < t_ns:
            self.health.count('late_answers')
        if self.k > 0 or self.lockstep:
            self.health.warn('thrust_baseline', u_b_stale, 'thrust/baseline stale (held)')
            self.health.warn('thrust_adaptive', u_a_stale and self.u_a is not None,
                             'thrust/adaptive stale (counted as 0)')
            if u_b_stale:
                self.health.count('stale_baseline_samples')
            if u_a_stale:
                self.health.count('stale_adaptive_samples')
        return self.plant.applied_thrust(force_up_to_ned(u_b), force_up_to_ned(u_a))

    def _step(self) -> None:
        """Integrate from sample k to k+1 and publish sample k+1 (or finish)."""
        t_ns = self._sample_ns(self.k)
        if self.scenario is not None and self.k + 1 >= self.scenario.num_samples:
            if self.get_parameter('exit_at_end').value:
                self.get_logger().info(f'scenario finished after {self.k + 1} samples')
                raise SystemExit(0)
        thrust = self._applied_thrust_ned(t_ns)
        self.plant.step(thrust, self.dt)
        if not all(math.isfinite(v) for v in self.plant.x):
            self.get_logger().fatal('plant state diverged; stopping')
            raise SystemExit(3)
        self.k += 1
        self._publish_sample()
        self.pub_total.publish(msgs.make_force(t_ns, ned_to_force_up(thrust), topics.BODY_FRAME))

    def _controllers_ready(self) -> bool:
        need = self.get_parameter('wait_subscribers').value
        if self.pub_state.get_subscription_count() < need:
            return False
        if self.get_parameter('wait_for_recorder').value and not self.recorder_ready:
            return False
        if self.ready_since is None:
            self.ready_since = time.monotonic()
        return time.monotonic() - self.ready_since >= self.get_parameter('start_delay').value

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
            self._publish_sample(repeat=True)
            return
        self._step()

    def _answers_ready(self) -> bool:
        """Return True when sample k has its u_b (and, unless told not to wait, u_a)."""
        t_ns = self._sample_ns(self.k)
        need_a = self.get_parameter('lockstep_wait_adaptive').value
        return (self.u_b is not None and self.u_b[0] == t_ns
                and (not need_a or (self.u_a is not None and self.u_a[0] == t_ns)))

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
        if time.monotonic() - self.published_at > self.get_parameter('lockstep_retry').value:
            self.health.count('lockstep_retries')
            self._publish_sample(repeat=True)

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
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude plant`."""
    return run(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
