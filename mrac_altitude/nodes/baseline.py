"""
Baseline altitude controller node: state -> thrust/baseline (u_b, N up).

Thin shell around the scenario's baseline, built by core.models.make_baseline
as the offline simulator builds it: ``controller: thesis`` (default) is the
thesis's integral state feedback (core.baseline.BaselineController),
``controller: cascade`` the PX4-style cascade (core.cascade.CascadeController,
gains ``cascade.*``, the scenario's ``cascade`` keys).  The sample time comes
from the state stamps, so one parameter set serves any plant rate.
"""

import math
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from .main import EXIT_BAD_INPUT, NodeStartError, run
from ..core.cascade import CascadeGains
from ..core.checks import check_loop
from ..core.design import DesignError, MAX_SAMPLE_RATE_HZ
from ..core.frames import altitude_to_ned_z, ned_to_force_up, state_enu_to_ned
from ..core.intake import SampleKind, SetpointIntake, StateIntake
from ..core.models import baseline_limits, BASELINES, make_baseline, ModelOptions
from ..core.plant import DEFAULT_THRUST_LIMITS
from ..core.scenario import MAX_THRUST_N
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import (check_running_rate, current_values, declare, declare_design,
                          declare_intake, declare_options, design_from, DESIGN_PARAMETERS,
                          intake_limits, INTAKE_PARAMETERS, option_names, options_from,
                          ParameterError)

CASCADE_PARAMETERS = tuple(option_names('cascade', CascadeGains))


class BaselineNode(Node):
    """Altitude controller: the thesis's integral state feedback (4.2-4.8) or the cascade."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the controller, wire the topics."""
        super().__init__('baseline', **kwargs)
        try:
            self._declare_parameters()
            self.controller = self._make_controller(
                current_values(self, self._param_names() + ['setpoint']), MAX_SAMPLE_RATE_HZ)
            limits = intake_limits(current_values(self, INTAKE_PARAMETERS))
        except (ParameterError, DesignError, ValueError) as exc:
            raise NodeStartError(f'baseline: {exc}', EXIT_BAD_INPUT) from None
        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/baseline')
        self.setpoint = float(self.get_parameter('setpoint').value)
        self.intake = StateIntake(limits)
        self.setpoint_intake = SetpointIntake(limits.max_future_ns, limits.altitude)
        self.last_answer: Optional[tuple] = None
        self._msg_thrust = msgs.WrenchStamped()     # filled in place at every sample
        self.checked_rate_hz: Optional[float] = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.pub_thrust = qos.quiet_publisher(self, msgs.WrenchStamped, topics.THRUST_BASELINE,
                                              qos.LOOP_QOS)
        self.pub_diag = qos.quiet_publisher(self, DiagnosticArray, topics.DIAGNOSTICS,
                                            qos.DIAGNOSTICS_QOS)
        # Setpoint first: when both are ready at once the executor serves it first.
        self.create_subscription(PointStamped, topics.SETPOINT, self._on_setpoint,
                                 qos.SETPOINT_QOS)
        # Raw: the state is read from its bytes (ros.cdr), not built as a message.
        self.create_subscription(Odometry, topics.STATE, self._on_state, qos.LOOP_QOS, raw=True)
        self.create_timer(self.get_parameter('diagnostics_period').value, self._report)
        self.get_logger().info(f'baseline ready: {self._describe()}')

    # --- parameters -----------------------------------------------------------
    def _declare_parameters(self) -> None:
        declare(self, 'controller', 'thesis',
                "Which baseline: 'thesis' (integral state feedback on the design) or "
                "'cascade' (PX4-style altitude P -> vertical-speed PID with hover-thrust "
                'feedforward, gains cascade.*)', read_only=True,
                constraints="'thesis' or 'cascade'")
        declare_options(self, 'cascade', CascadeGains, 'Cascade')
        declare_design(self, with_observer=False, with_baseline=True)
        declare(self, 'setpoint', 1.0,
                'Altitude setpoint (m, up) used until a message arrives on altitude_setpoint',
                float_range=(-1.0e4, 1.0e4))
        declare(self, 'thrust_limits_enabled', True,
                "Apply thrust_min/thrust_max (the vehicle's thrust limits) to u_b with "
                "clamping anti-windup; false: the thesis's unlimited baseline (scenario "
                'baseline_thrust_limits: unlimited)')
        declare(self, 'thrust_min', DEFAULT_THRUST_LIMITS[0],
                "Lower limit of u_b (N, up): the vehicle's lowest total thrust, as the "
                "plant's thrust_min", float_range=(0.0, MAX_THRUST_N))
        declare(self, 'thrust_max', DEFAULT_THRUST_LIMITS[1],
                "Upper limit of u_b (N, up): the vehicle's highest total thrust, as the "
                "plant's thrust_max", float_range=(0.0, MAX_THRUST_N))
        declare(self, 'state_timeout', 0.1,
                'A gap between state samples longer than this (s) is not integrated and is '
                'reported as stale', float_range=(0.001, 60.0))
        declare_intake(self)
        declare(self, 'state_frame', topics.WORLD_FRAME,
                'Expected header.frame_id of state (empty: accept any)')
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))

    def _param_names(self) -> List[str]:
        return (list(DESIGN_PARAMETERS) + ['controller'] + list(CASCADE_PARAMETERS)
                + ['thrust_limits_enabled', 'thrust_min', 'thrust_max'])

    @staticmethod
    def _make_controller(values: dict, rate_hz: Optional[float] = None):
        """Build (and so validate) the baseline as core.models.make_baseline builds it."""
        design = design_from(values, rate_hz)
        if values['controller'] not in BASELINES:
            raise ValueError(f"controller must be one of {', '.join(BASELINES)}, got "
                             f"{values['controller']!r}")
        # Checked whichever controller runs, as the design's unused values are.
        gains = options_from(values, 'cascade', CascadeGains)
        if values['thrust_limits_enabled'] and values['thrust_min'] >= values['thrust_max']:
            raise ValueError('thrust_min must be below thrust_max')
        options = ModelOptions(baseline=values['controller'], cascade=gains,
                               baseline_thrust_limits=('vehicle' if values['thrust_limits_enabled']
                                                       else 'unlimited'))
        limits = baseline_limits(options, loop_limits=(values['thrust_min'],
                                                       values['thrust_max']))
        # The thesis baseline settles where the reference model (K1 = 0: nominal) rests.
        thesis = values['controller'] == 'thesis' and None not in limits
        check_loop(design, reference_model='nominal' if not any(design.k1) else 'thesis',
                   setpoints=[values.get('setpoint', 1.0)],
                   thrust_limits=limits if thesis else None)
        return make_baseline(options, design, *limits)

    def _describe(self) -> str:
        """Return the running controller and its gains, in words (log line)."""
        if self.get_parameter('controller').value == 'cascade':
            return f'cascade {self.controller.gains}'
        return f'thesis, Kt = {self.controller.gains.round(3).tolist()}'

    def _validate_parameters(self, params) -> SetParametersResult:
        """On-set: check the new values together with the others; change nothing."""
        names = {p.name for p in params}
        values = current_values(self, self._param_names() + list(INTAKE_PARAMETERS)
                                + ['setpoint'])
        values.update({p.name: p.value for p in params})
        try:
            if names & set(self._param_names() + ['setpoint']):
                self._make_controller(values, self.intake.rate_hz or MAX_SAMPLE_RATE_HZ)
            if names & set(INTAKE_PARAMETERS):
                intake_limits(values)
        except (DesignError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True, reason='')

    def _apply_parameters(self, params) -> None:
        """Post-set: apply accepted values (the integral is kept: no bump)."""
        names = {p.name for p in params}
        if names & set(self._param_names()):
            # controller is read-only: the new one is of the same kind and takes the state.
            controller = self._make_controller(current_values(self, self._param_names()))
            controller.state = self.controller.state
            self.controller = controller
        if names & set(INTAKE_PARAMETERS):
            limits = intake_limits(current_values(self, INTAKE_PARAMETERS))
            self.intake.limits = limits
            self.setpoint_intake.max_future_ns = limits.max_future_ns
            self.setpoint_intake.altitude_limit = limits.altitude
        if 'setpoint' in names:
            self.setpoint = float(self.get_parameter('setpoint').value)

    # --- topics -------------------------------------------------------------------
    def _on_setpoint(self, msg: PointStamped) -> None:
        try:
            t_ns, altitude = msgs.parse_setpoint(msg)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'setpoint', str(exc))
            return
        reason = self.setpoint_intake.offer(t_ns, altitude, self.get_clock().now().nanoseconds)
        if reason:
            self.health.reject(self.get_logger(), 'setpoint', reason)
            return
        self.setpoint = altitude

    def _on_state(self, data: bytes) -> None:
        sample = msgs.receive_state(self, data, self.intake, self.health)
        if sample is None:
            return
        if sample.kind is SampleKind.REPEAT:
            if self.last_answer is not None and self.last_answer[0] == sample.t_ns:
                self.pub_thrust.publish(msgs.make_force(*self.last_answer, topics.BODY_FRAME,
                                                        out=self._msg_thrust))
            return
        x = state_enu_to_ned(sample.altitude, sample.vertical_speed)
        u_b = self.controller.step(x, altitude_to_ned_z(self.setpoint), sample.dt)
        thrust_up = float(ned_to_force_up(u_b))
        if not math.isfinite(thrust_up):
            self.health.reject(self.get_logger(), 'state', 'controller output not finite')
            return
        self.health.sample_processed()
        self.last_answer = (sample.t_ns, thrust_up)
        self.pub_thrust.publish(msgs.make_force(sample.t_ns, thrust_up, topics.BODY_FRAME,
                                                out=self._msg_thrust))

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.health.report_samples(self.get_parameter('diagnostics_period').value,
                                   self.get_parameter('state_timeout').value,
                                   'no state received within state_timeout')
        self.health.put('setpoint_m', self.setpoint)
        self.health.put('controller', self.get_parameter('controller').value)
        self.health.report_publishers(self, topics.STATE)
        self.checked_rate_hz = check_running_rate(self, self.controller.design,
                                                  self.intake.rate_hz, self.checked_rate_hz)
        if self.last_answer is not None:
            self.health.put('thrust_baseline_n', round(self.last_answer[1], 4))
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude baseline`."""
    return run(BaselineNode, args, 'baseline')


if __name__ == '__main__':
    raise SystemExit(main())
