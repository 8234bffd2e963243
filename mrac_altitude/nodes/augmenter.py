"""
MRAC-OBA augmenter node: (state, thrust/baseline) -> thrust/adaptive (u_a, N up).

Thin shell around core.runtime.augmenter.AugmenterRuntime (every rule it
applies per message) and core.augmenter.MracObaAugmenter (the observer, the
update law and u_a): parameters -> config -> runtime -> publish.  A state
sample is processed once the baseline's answer with the same stamp has
arrived; the sample time comes from the stamps.  The parameter
``adaptation_enabled`` switches the adaptive term at runtime
(``ros2 param set /augmenter adaptation_enabled false``), fading u_a over
``transition_time``.

``reference_model: nominal`` (with ``k1: [0.0, 0.0]``) is the scenario key of
the same name: the augmenter is fed u_b + m_nom g, for a baseline that carries
its own hover feedforward (the cascade).  ``land_detector.enabled`` runs the
scenario's land detector (core.land_detector) on the applied thrust and the
measured speed, as the simulator does: while landed the weights are frozen.

Guard (rules in core.supervisor): the age of each state sample when processed
and the lag of the answers the plant applied (from ``thrust/total``) are
measured and reported; answers later than the delay margin fade u_a out and
freeze adaptation until timing is back; a gap in the samples, or in real time
as long without answering one (core.supervisor.interruption), cuts u_a to 0 at
once.  A core fault switches adaptation off
(the parameter too) and raises an ERROR diagnostic.  With ``weights_file`` the
weights are saved periodically and a restart warm-starts from them (or from
``augmenter/weights`` of another publisher within ``warm_start_wait``) and
fades back in.  A weights_file that exists but does not load as weights is
left untouched and nothing is saved (the log says so), unless
``weights_overwrite`` is true.
"""

import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64MultiArray

from .main import EXIT_BAD_INPUT, NodeStartError, run
from ..core.augmenter import ON_DISABLE_MODES
from ..core.design import check_gamma, DesignError, MAX_SAMPLE_RATE_HZ
from ..core.margins import robust_report
from ..core.runtime.augmenter import (AdaptiveAnswer, AugmenterRuntime, check_reference,
                                      Outputs, SampleAnswer)
from ..io.margin_cache import MarginWorker
from ..io.weights import save_weights, warm_weights, WeightsFileError
from ..ros import messages as msgs, qos, topics
from ..ros.augmenter_params import (augmenter_config, checked_design, declare_augmenter,
                                    LAND_PARAMETERS, land_params, thrust_curve)
from ..ros.health import Health
from ..ros.params import (check_running_rate, current_values, design_from, DESIGN_PARAMETERS,
                          intake_limits, INTAKE_PARAMETERS, ParameterError)


class AugmenterNode(Node):
    """Observer, update law and adaptive thrust of the MRAC-OBA."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the augmenter, wire the topics."""
        super().__init__('augmenter', **kwargs)
        try:
            self._start()
        except (ParameterError, DesignError, ValueError) as exc:
            raise NodeStartError(f'augmenter: {exc}', EXIT_BAD_INPUT) from None

    def _start(self) -> None:
        declare_augmenter(self)

        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/augmenter')
        p = self.get_parameter
        log = self.get_logger()
        warm, self.weights_save_refused = warm_weights(p('weights_file').value,
                                                       p('weights_overwrite').value, log)
        """Why weights_file is not saved to (it holds something else), '' when it is."""
        try:
            check_reference(p('reference_model').value, p('k1').value)
            checked_design(self, current_values(self, DESIGN_PARAMETERS), MAX_SAMPLE_RATE_HZ)
            check_gamma(p('gamma').value)
            self.runtime = AugmenterRuntime(
                augmenter_config(self), lambda: self.get_clock().now().nanoseconds, time.monotonic,
                self.health, log, MarginWorker(), warm)
        except (DesignError, ValueError) as exc:
            raise NodeStartError(f'bad parameter: {exc}', EXIT_BAD_INPUT) from exc
        self.checked_rate_hz: Optional[float] = None
        # One message per per-sample publisher, filled in place (no construction per sample).
        self._msg_adaptive, self._msg_estimate = WrenchStamped(), WrenchStamped()
        self._msg_ref, self._msg_weights = Odometry(), None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.pub_adaptive = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_ADAPTIVE,
                                                qos.LOOP_QOS)
        self.pub_command = qos.quiet_publisher(self, WrenchStamped, topics.THRUST_COMMAND,
                                               qos.LOOP_QOS)
        self.thrust_curve = thrust_curve(self)
        self.pub_normalised = qos.quiet_publisher(self, WrenchStamped,
                                                  topics.THRUST_COMMAND_NORMALISED, qos.LOOP_QOS)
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
        # Raw: the loop's inputs are read from their bytes (ros.cdr), not built as messages.
        qos.quiet_subscription(self, Odometry, topics.STATE, self._on_state, qos.LOOP_QOS,
                               raw=True)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_BASELINE, self._on_baseline,
                               qos.LOOP_QOS, raw=True)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_TOTAL, self._on_total,
                               qos.LOOP_QOS, raw=True)
        qos.quiet_subscription(self, TimeReference, topics.PLANT_APPLIED_ANSWER,
                               self._on_applied_answer, qos.LOOP_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        # On wall time: in lockstep the sim clock stands still while the loop waits.
        self.create_timer(0.5, self._log_waits, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._start_warm()
        self.pub_enabled.publish(msgs.make_bool(self.runtime.user_enabled))
        # The delay margins take seconds to compute: the guard's worker logs them later.
        core = self.runtime.augmenter
        log.info('augmenter ready\n' + core.design.report() + '\n'
                 + robust_report(core.design, MAX_SAMPLE_RATE_HZ, core.gamma, core.robust,
                                 with_margins=False))

    def close(self) -> None:
        """Stop the margin worker (run() calls this after destroy_node)."""
        self.runtime.close()

    # --- warm start -------------------------------------------------------------
    def _start_warm(self) -> None:
        """Warm-start from file weights, or wait for the graph's, then fade in."""
        p = self.get_parameter
        if p('weights_file').value and not self.weights_save_refused:
            self.create_timer(p('weights_save_period').value, self._save_weights)
        if self.runtime.start_warm(p('warm_start_wait').value, topics.WEIGHTS):
            self.warm_sub = self.create_subscription(
                Float64MultiArray, topics.WEIGHTS, self._on_graph_weights, qos.TELEMETRY_QOS)
            self.warm_timer = self.create_timer(0.05, self._warm_wait_tick)

    def _on_graph_weights(self, msg: Float64MultiArray) -> None:
        if self.runtime.offer_graph_weights(msg.data):
            self._end_warm_wait()

    def _warm_wait_tick(self) -> None:
        if self.runtime.warm_tick():
            self._end_warm_wait()

    def _end_warm_wait(self) -> None:
        self.destroy_timer(self.warm_timer)
        self.destroy_subscription(self.warm_sub)

    def _save_weights(self) -> None:
        """Save What to weights_file (atomic) if a sample moved it and no fault is raised."""
        due = self.runtime.weights_to_save()
        if due is None:
            return
        try:
            save_weights(self.get_parameter('weights_file').value, *due,
                         overwrite=self.get_parameter('weights_overwrite').value)
            self.runtime.last_saved_ns = due[1]
        except (OSError, WeightsFileError) as exc:
            self.health.reject(self.get_logger(), 'weights_file', str(exc))

    # --- parameters -------------------------------------------------------------
    def _validate_parameters(self, params) -> SetParametersResult:
        """On-set callback: check a change (public core checks), apply nothing."""
        changes = {p.name: p.value for p in params}
        values = current_values(self, DESIGN_PARAMETERS)
        values.update({k: v for k, v in changes.items() if k in DESIGN_PARAMETERS})
        try:
            if set(changes) & set(DESIGN_PARAMETERS):
                check_reference(self.get_parameter('reference_model').value,
                                values.get('k1', []))
                checked_design(self, values, self.runtime.intake.rate_hz or MAX_SAMPLE_RATE_HZ)
            if set(changes) & set(LAND_PARAMETERS):
                land_params(self, changes)
            if 'gamma' in changes:
                check_gamma(changes['gamma'])
            if 'on_disable' in changes and changes['on_disable'] not in ON_DISABLE_MODES:
                raise ValueError(f'on_disable must be one of {ON_DISABLE_MODES}, got '
                                 f'{changes["on_disable"]!r}')
        except (DesignError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True, reason='')

    def _apply_parameters(self, params) -> None:
        """Post-set callback: apply a change the on-set callback accepted."""
        changes = {p.name: p.value for p in params}
        design = land = intake = None
        if set(changes) & set(DESIGN_PARAMETERS):
            design = design_from(current_values(self, DESIGN_PARAMETERS),
                                 self.runtime.intake.rate_hz or MAX_SAMPLE_RATE_HZ)
        if set(changes) & set(LAND_PARAMETERS):
            land = land_params(self)
        if set(changes) & set(INTAKE_PARAMETERS):
            intake = intake_limits(current_values(self, INTAKE_PARAMETERS))
        self.runtime.apply(changes, design, land, intake)
        if 'adaptation_enabled' in changes:
            self.pub_enabled.publish(msgs.make_bool(bool(changes['adaptation_enabled'])))

    # --- topics -----------------------------------------------------------------
    def _on_state(self, data: bytes) -> None:
        try:
            t_ns, altitude, speed = msgs.parse_state_data(
                data, self.get_parameter('state_frame').value)
        except msgs.RejectedMessage as exc:
            self.runtime.state_refused(str(exc))
            return
        self._publish(self.runtime.on_state(t_ns, altitude, speed))

    def _on_baseline(self, data: bytes) -> None:
        try:
            t_ns, thrust_up = msgs.parse_force_data(data)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'thrust_baseline', str(exc))
            return
        self._publish(self.runtime.on_baseline(t_ns, thrust_up))

    def _on_total(self, data: bytes) -> None:
        """Thrust the plant applied over the interval from the stamp: the law's input."""
        try:
            t_ns, thrust_up = msgs.parse_force_data(data)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'thrust_total', str(exc))
            return
        self._publish(self.runtime.on_total(t_ns, thrust_up))

    def _on_applied_answer(self, msg: TimeReference) -> None:
        """Which sample's answers the plant applied over the interval: the applied lag."""
        self.runtime.on_applied_answer(msgs.stamp_to_ns(msg.header.stamp),
                                       msgs.stamp_to_ns(msg.time_ref), msg.source)

    def _publish(self, out: Outputs) -> None:
        """Publish what the runtime answered, in order; a fault's switch-off on the parameter."""
        for item in out.items:
            if isinstance(item, SampleAnswer):
                self._publish_answer(item.answer)
                alt, speed = item.reference
                t_ns = item.answer.t_ns
                self.pub_reference.publish(msgs.make_state(t_ns, alt, speed, out=self._msg_ref))
                self.pub_estimate.publish(msgs.make_force(t_ns, item.estimate_up,
                                                          topics.WORLD_FRAME,
                                                          out=self._msg_estimate))
                if item.weights is not None:
                    self._msg_weights = msgs.make_weights(item.weights, out=self._msg_weights)
                    self.pub_weights.publish(self._msg_weights)
            else:
                self._publish_answer(item)
        if out.adaptation_switched_off:
            self.set_parameters([Parameter('adaptation_enabled', Parameter.Type.BOOL, False)])

    def _publish_answer(self, answer: AdaptiveAnswer) -> None:
        t_ns, thrust_up, thrust_baseline_up = answer
        self.pub_adaptive.publish(msgs.make_force(t_ns, thrust_up, topics.BODY_FRAME,
                                                  out=self._msg_adaptive))
        if self.get_parameter('publish_command').value:
            self.pub_command.publish(msgs.make_force(t_ns, thrust_up + thrust_baseline_up,
                                                     topics.BODY_FRAME))
            if self.thrust_curve is not None:
                self.pub_normalised.publish(msgs.make_force(
                    t_ns, self.thrust_curve.command(thrust_up + thrust_baseline_up),
                    topics.BODY_FRAME))

    def _log_waits(self) -> None:
        """Say what the oldest unprocessed sample waits for, once it waited long."""
        text = self.runtime.waiting()
        if text:
            self.get_logger().warn(text, throttle_duration_sec=3.0)

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.health.report_samples(self.get_parameter('diagnostics_period').value,
                                   self.get_parameter('state_timeout').value,
                                   'no sample processed within state_timeout')
        self.runtime.report()
        self.health.report_publishers(self, topics.STATE)
        self.checked_rate_hz = check_running_rate(self, self.runtime.augmenter.design,
                                                  self.runtime.intake.rate_hz,
                                                  self.checked_rate_hz)
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude augmenter`."""
    return run(AugmenterNode, args, 'augmenter')


if __name__ == '__main__':
    raise SystemExit(main())
