"""
Baseline altitude controller node: state -> thrust/baseline (u_b, N up).

Thin shell around core.baseline.BaselineController.  The sample time comes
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
from ..core.baseline import BaselineController
from ..core.design import DesignError
from ..core.frames import altitude_to_ned_z, ned_to_force_up, state_enu_to_ned
from ..core.units import ns_to_seconds, seconds_to_ns
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import current_values, declare, declare_design, design_from, DESIGN_PARAMETERS


class BaselineNode(Node):
    """Integral state-feedback altitude controller (thesis 4.2-4.8)."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the controller, wire the topics."""
        super().__init__('baseline', **kwargs)
        declare_design(self, with_observer=False, with_baseline=True)
        declare(self, 'setpoint', 1.0,
                'Altitude setpoint (m, up) used until a message arrives on altitude_setpoint',
                float_range=(-1.0e4, 1.0e4))
        declare(self, 'thrust_limits_enabled', False,
                'Apply thrust_min/thrust_max to u_b with clamping anti-windup')
        declare(self, 'thrust_min', 0.0, 'Lower limit of u_b (N, up)', float_range=(0.0, 1.0e5))
        declare(self, 'thrust_max', 100.0, 'Upper limit of u_b (N, up)',
                float_range=(0.0, 1.0e5))
        declare(self, 'state_timeout', 0.1,
                'A gap between state samples longer than this (s) is not integrated and is '
                'reported as stale', float_range=(0.001, 60.0))
        declare(self, 'max_future', 0.5,
                'Reject messages stamped more than this (s) ahead of the node clock',
                float_range=(0.0, 3600.0))
        declare(self, 'state_frame', topics.WORLD_FRAME,
                'Expected header.frame_id of state (empty: accept any)')
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))

        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/baseline')
        try:
            self.controller = self._make_controller(current_values(self, self._param_names()))
        except (DesignError, ValueError) as exc:
            raise NodeStartError(f'bad parameter: {exc}', EXIT_BAD_INPUT) from exc
        self.setpoint = float(self.get_parameter('setpoint').value)
        self.state_gate = msgs.StampGate(self._ns('max_future'))
        self.last_answer: Optional[tuple] = None
        self._msg_thrust = msgs.WrenchStamped()     # filled in place at every sample
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.pub_thrust = qos.quiet_publisher(self, msgs.WrenchStamped, topics.THRUST_BASELINE,
                                              qos.LOOP_QOS)
        self.pub_diag = qos.quiet_publisher(self, DiagnosticArray, topics.DIAGNOSTICS,
                                            qos.DIAGNOSTICS_QOS)
        # Setpoint first: when both are ready at once the executor serves it first.
        self.create_subscription(PointStamped, topics.SETPOINT, self._on_setpoint,
                                 qos.SETPOINT_QOS)
        self.create_subscription(Odometry, topics.STATE, self._on_state, qos.LOOP_QOS)
        self.create_timer(self.get_parameter('diagnostics_period').value, self._report)
        self.get_logger().info(f'baseline ready: Kt = {self.controller.gains.round(3).tolist()}')

    # --- parameters -----------------------------------------------------------
    def _param_names(self) -> List[str]:
        return list(DESIGN_PARAMETERS) + ['thrust_limits_enabled', 'thrust_min', 'thrust_max']

    def _ns(self, name: str) -> int:
        return seconds_to_ns(self.get_parameter(name).value)

    @staticmethod
    def _make_controller(values: dict) -> BaselineController:
        design = design_from(values)
        if values['thrust_limits_enabled']:
            if values['thrust_min'] >= values['thrust_max']:
                raise ValueError('thrust_min must be below thrust_max')
            return BaselineController(design, values['thrust_min'], values['thrust_max'])
        return BaselineController(design)

    def _on_set_parameters(self, params) -> SetParametersResult:
        values = current_values(self, self._param_names())
        values.update({p.name: p.value for p in params})
        names = {p.name for p in params}
        if names & set(self._param_names()):
            try:
                controller = self._make_controller(values)
            except (DesignError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            controller.state = self.controller.state     # keep the integral: no bump
            self.controller = controller
        for p in params:
            if p.name == 'setpoint':
                self.setpoint = float(p.value)
            elif p.name == 'max_future':
                self.state_gate.max_future_ns = seconds_to_ns(p.value)
        return SetParametersResult(successful=True, reason='')

    # --- topics -------------------------------------------------------------------
    def _on_setpoint(self, msg: PointStamped) -> None:
        try:
            t_ns, altitude = msgs.parse_setpoint(msg)
            now = self.get_clock().now().nanoseconds
            if now > 0 and t_ns > now + self.state_gate.max_future_ns:
                raise msgs.RejectedMessage('stamped in the future')
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'setpoint', str(exc))
            return
        self.setpoint = altitude

    def _on_state(self, msg: Odometry) -> None:
        received = msgs.receive_state(self, msg, self.state_gate, self.health)
        if received is None:
            return
        kind, t_ns, altitude, speed = received
        if kind == 'repeat':
            if self.last_answer is not None:
                self.pub_thrust.publish(msgs.make_force(*self.last_answer, topics.BODY_FRAME,
                                                        out=self._msg_thrust))
            return
        last = self.state_gate.last_ns
        dt = 0.0 if last is None else ns_to_seconds(t_ns - last)
        if dt > self.get_parameter('state_timeout').value:
            self.health.count('state_gaps')
            dt = 0.0
        x = state_enu_to_ned(altitude, speed)
        u_b = self.controller.step(x, altitude_to_ned_z(self.setpoint), dt)
        thrust_up = float(ned_to_force_up(u_b))
        if not math.isfinite(thrust_up):
            self.health.reject(self.get_logger(), 'state', 'controller output not finite')
            return
        self.state_gate.accept(t_ns)
        self.health.sample_processed()
        self.last_answer = (t_ns, thrust_up)
        self.pub_thrust.publish(msgs.make_force(t_ns, thrust_up, topics.BODY_FRAME,
                                                out=self._msg_thrust))

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.health.report_samples(self.get_parameter('diagnostics_period').value,
                                   self.get_parameter('state_timeout').value,
                                   'no state received within state_timeout')
        self.health.put('setpoint_m', self.setpoint)
        if self.last_answer is not None:
            self.health.put('thrust_baseline_n', round(self.last_answer[1], 4))
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude baseline`."""
    return run(BaselineNode, args, 'baseline')


if __name__ == '__main__':
    raise SystemExit(main())
