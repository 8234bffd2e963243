"""
MRAC-OBA augmenter node: (state, thrust/baseline) -> thrust/adaptive (u_a, N up).

Thin shell around core.augmenter.MracObaAugmenter: the observer, the update
law and u_a.  A state sample is processed once the baseline's answer with the
same stamp has arrived; the sample time comes from the stamps.  The parameter
``adaptation_enabled`` switches the adaptive term at runtime
(``ros2 param set /augmenter adaptation_enabled false``).
"""

import math
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Bool, Float64MultiArray

from .main import EXIT_BAD_INPUT, NodeStartError, run
from ..core.augmenter import DEFAULT_GAMMA, MracObaAugmenter, ON_DISABLE_MODES
from ..core.design import DesignError
from ..core.frames import (force_up_to_ned, ned_to_force_up, state_enu_to_ned,
                           state_ned_to_enu)
from ..core.units import ns_to_seconds, seconds_to_ns
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import current_values, declare, declare_design, design_from, DESIGN_PARAMETERS

PENDING_LIMIT = 50


class AugmenterNode(Node):
    """Observer, update law and adaptive thrust of the MRAC-OBA."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the augmenter, wire the topics."""
        super().__init__('augmenter', **kwargs)
        declare(self, 'adaptation_enabled', True,
                'Adaptive term on/off; false zeroes u_a from the next sample, true '
                're-engages from the current (frozen or reset) weights')
        declare(self, 'on_disable', 'freeze',
                "What the weights do while disabled: 'freeze' keeps them, 'reset' returns "
                'them to initial_weights', constraints="'freeze' or 'reset'")
        declare(self, 'gamma', [float(g) for g in DEFAULT_GAMMA],
                'Diagonal of the adaptation gain Gamma, order g, z, w, u_b, 1',
                constraints='5 values >= 0')
        declare(self, 'initial_weights', [0.0] * 5,
                'Initial weights What(0), order g, z, w, u_b, 1', read_only=True,
                constraints='5 values')
        declare_design(self, with_observer=True, with_baseline=False)
        declare(self, 'state_timeout', 0.1,
                'A gap between samples longer than this (s) restarts the observer at the '
                'measured state (weights kept) and is reported as stale',
                float_range=(0.001, 60.0))
        declare(self, 'max_future', 0.5,
                'Reject messages stamped more than this (s) ahead of the node clock',
                float_range=(0.0, 3600.0))
        declare(self, 'state_frame', topics.WORLD_FRAME,
                'Expected header.frame_id of state (empty: accept any)')
        declare(self, 'publish_command', False,
                'Also publish u_b + u_a on thrust/command for autopilots that take one '
                'thrust command')
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))

        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/augmenter')
        p = self.get_parameter
        try:
            self.augmenter = MracObaAugmenter(
                design_from(current_values(self, DESIGN_PARAMETERS)), gamma=p('gamma').value,
                on_disable=p('on_disable').value, enabled=p('adaptation_enabled').value,
                initial_weights=p('initial_weights').value)
        except (DesignError, ValueError) as exc:
            raise NodeStartError(f'bad parameter: {exc}', EXIT_BAD_INPUT) from exc
        self._warm_up()
        self.gate = msgs.StampGate(seconds_to_ns(p('max_future').value))
        self.pending_state: Dict[int, tuple] = {}
        self.pending_baseline: Dict[int, float] = {}
        self.last_answer: Optional[tuple] = None
        # One message per per-sample publisher, filled in place (no construction per sample).
        self._msg_adaptive, self._msg_estimate = WrenchStamped(), WrenchStamped()
        self._msg_ref = Odometry()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.pub_adaptive = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_ADAPTIVE,
                                                qos.LOOP_QOS)
        self.pub_command = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_COMMAND,
                                               qos.LOOP_QOS)
        self.pub_reference = qos.quiet_publisher(self, Odometry, topics.REFERENCE,
                                                 qos.TELEMETRY_QOS)
        self.pub_estimate = qos.quiet_publisher(self, WrenchStamped, topics.DISTURBANCE_ESTIMATE,
                                                qos.TELEMETRY_QOS)
        self.pub_weights = qos.quiet_publisher(self, Float64MultiArray, topics.WEIGHTS,
                                               qos.TELEMETRY_QOS)
        self.pub_enabled = qos.quiet_publisher(self, Bool, topics.ADAPTATION_ENABLED,
                                               qos.LATCHED_QOS)
        self.pub_diag = qos.quiet_publisher(self, DiagnosticArray, topics.DIAGNOSTICS,
                                            qos.DIAGNOSTICS_QOS)
        qos.quiet_subscription(self, Odometry, topics.STATE, self._on_state, qos.LOOP_QOS)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_BASELINE, self._on_baseline,
                               qos.LOOP_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        self.pub_enabled.publish(msgs.make_bool(self.augmenter.enabled))
        self.get_logger().info('augmenter ready\n' + self.augmenter.design.report())

    def _warm_up(self) -> None:
        """Run the core once on a throwaway copy so the first real sample is not late."""
        scratch = MracObaAugmenter(self.augmenter.design, gamma=self.augmenter.gamma)
        for k in range(3):
            scratch.step([0.0, 0.0], -10.0, 0.004)

    # --- parameters -------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        values = current_values(self, DESIGN_PARAMETERS)
        values.update({k: v for k, v in changes.items() if k in DESIGN_PARAMETERS})
        try:
            design = (design_from(values) if set(changes) & set(DESIGN_PARAMETERS)
                      else None)
            if 'gamma' in changes:
                MracObaAugmenter._check_gamma(changes['gamma'])
            if 'on_disable' in changes and changes['on_disable'] not in ON_DISABLE_MODES:
                raise ValueError(f'on_disable must be one of {ON_DISABLE_MODES}, got '
                                 f'{changes["on_disable"]!r}')
        except (DesignError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if design is not None:
            self.augmenter.set_design(design)
            self.get_logger().info('design changed\n' + design.report())
        if 'gamma' in changes:
            self.augmenter.set_gamma(changes['gamma'])
        if 'on_disable' in changes:
            self.augmenter.on_disable = changes['on_disable']
        if 'max_future' in changes:
            self.gate.max_future_ns = seconds_to_ns(changes['max_future'])
        if 'adaptation_enabled' in changes:
            enabled = bool(changes['adaptation_enabled'])
            if enabled != self.augmenter.enabled:
                self.augmenter.set_enabled(enabled)
                self.get_logger().info(f'adaptation {"enabled" if enabled else "disabled"}')
            self.pub_enabled.publish(msgs.make_bool(enabled))
        return SetParametersResult(successful=True, reason='')

    # --- topics -----------------------------------------------------------------
    def _on_state(self, msg: Odometry) -> None:
        received = msgs.receive_state(self, msg, self.gate, self.health)
        if received is None:
            return
        kind, t_ns, altitude, speed = received
        if kind == 'repeat':
            self._republish()
            return
        self.pending_state[t_ns] = (altitude, speed)
        self._process()

    def _on_baseline(self, msg: WrenchStamped) -> None:
        try:
            t_ns, thrust_up = msgs.parse_force(msg)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'thrust_baseline', str(exc))
            return
        if self.gate.last_ns is not None and t_ns <= self.gate.last_ns:
            return                      # answer to a sample already processed (a retry)
        self.pending_baseline[t_ns] = thrust_up
        self._process()

    def _process(self) -> None:
        """Process every state sample whose baseline answer has arrived, in order."""
        for t_ns in sorted(set(self.pending_state) & set(self.pending_baseline)):
            altitude, speed = self.pending_state.pop(t_ns)
            self._step(t_ns, altitude, speed, self.pending_baseline.pop(t_ns))
        done = self.gate.last_ns
        for pending in (self.pending_state, self.pending_baseline):
            for t in [t for t in pending if done is not None and t <= done]:
                del pending[t]      # older than what was processed: never completed
            while len(pending) > PENDING_LIMIT:
                del pending[min(pending)]
                self.health.count('unmatched_samples')

    def _step(self, t_ns: int, altitude: float, speed: float, thrust_baseline_up: float) -> None:
        last = self.gate.last_ns
        dt = 0.0 if last is None else ns_to_seconds(t_ns - last)
        if last is not None and dt > self.get_parameter('state_timeout').value:
            self.health.count('state_gaps')
            self.augmenter.reset()      # restart the observer at y; weights kept
        out = self.augmenter.step(state_enu_to_ned(altitude, speed),
                                  force_up_to_ned(thrust_baseline_up), dt)
        thrust_up = float(ned_to_force_up(out.thrust_adaptive))
        estimate_up = float(ned_to_force_up(out.matched_uncertainty))
        if not (math.isfinite(thrust_up) and math.isfinite(estimate_up)):
            self.health.reject(self.get_logger(), 'state',
                               'augmenter output not finite; observer restarted')
            self.augmenter.reset()
            return
        self.gate.accept(t_ns)
        self.health.sample_processed()
        ref_alt, ref_speed = state_ned_to_enu(out.x_ref)
        self.last_answer = (t_ns, thrust_up, thrust_baseline_up)
        self._republish()
        self.pub_reference.publish(msgs.make_state(t_ns, ref_alt, ref_speed, out=self._msg_ref))
        self.pub_estimate.publish(msgs.make_force(t_ns, estimate_up, topics.WORLD_FRAME,
                                                  out=self._msg_estimate))
        self.pub_weights.publish(msgs.make_weights(out.weights))
        self.health.put('loop_gain_kappa', round(out.loop_gain, 4))
        self.health.put('matched_uncertainty_n', round(estimate_up, 4))

    def _republish(self) -> None:
        if self.last_answer is None:
            return
        t_ns, thrust_up, thrust_baseline_up = self.last_answer
        self.pub_adaptive.publish(msgs.make_force(t_ns, thrust_up, topics.BODY_FRAME,
                                                  out=self._msg_adaptive))
        if self.get_parameter('publish_command').value:
            self.pub_command.publish(msgs.make_force(t_ns, thrust_up + thrust_baseline_up,
                                                     topics.BODY_FRAME))

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.health.report_samples(self.get_parameter('diagnostics_period').value,
                                   self.get_parameter('state_timeout').value,
                                   'no sample processed within state_timeout')
        self.health.warn('baseline', len(self.pending_state) > 5,
                         'state arriving without thrust/baseline')
        self.health.put('adaptation_enabled', self.augmenter.enabled)
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude augmenter`."""
    return run(AugmenterNode, args, 'augmenter')


if __name__ == '__main__':
    raise SystemExit(main())
