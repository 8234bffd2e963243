"""
State estimator node: sensors/imu + sensors/altitude_pose -> state.

Thin shell around core.runtime.estimator.EstimatorRuntime, which runs the
package's state filter (core.state_filter: the steady-state Kalman filter of
altitude and vertical speed that ``simulate`` runs for a scenario's
``state_filter``) on the sensors' messages:

* ``sensors/imu`` (sensor_msgs/Imu): ``linear_acceleration.z`` is the vertical
  specific force in a body-level ENU frame (REP-145: +9.81 m/s^2 at rest, 0 in
  free fall); the filter's input is the acceleration f_z - g (up), i.e.
  w' = -(f_z - g) in the core's NED.
* ``sensors/altitude_pose`` (geometry_msgs/PoseStamped, frame ``state_frame``):
  ``pose.position.z`` is the altitude (m, up) of the motion capture.

Per altitude sample it publishes ``state`` (nav_msgs/Odometry: altitude,
vertical speed, the filter's steady-state variances), stamped with the
sample's time.  A bad message (non-finite, out of order stamp, wrong frame) is
rejected, counted on /diagnostics and logged, never filtered.  With a plant
flying a scenario that has a ``state_filter`` (the plant then publishes the
sensors, not the state), start it with the same scenario, and the loop's
state is the filter's, as offline.
"""

from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from .main import EXIT_BAD_INPUT, NodeStartError, run
from ..core.runtime.estimator import config_from_scenario, EstimatorConfig, EstimatorRuntime
from ..core.scenario import load_scenario, ScenarioError
from ..ros import messages as msgs, qos, topics
from ..ros.estimator_params import declare_estimator, LIVE
from ..ros.health import Health
from ..ros.params import ParameterError


class EstimatorNode(Node):
    """The state filter over ROS: IMU and motion capture in, the estimated state out."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, design the filter, wire the topics."""
        super().__init__('estimator', **kwargs)
        try:
            declare_estimator(self)
            config = self._config()
        except (ParameterError, ScenarioError, ValueError) as exc:
            raise NodeStartError(f'estimator: {exc}', EXIT_BAD_INPUT) from None
        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/estimator')
        self.runtime = EstimatorRuntime(config, self.health, self.get_logger())
        self.frame = self.get_parameter('state_frame').value
        self._msg_state = Odometry()        # filled in place at every sample
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.pub_state = qos.quiet_publisher(self, Odometry, topics.STATE, qos.LOOP_QOS)
        self.pub_diag = qos.quiet_publisher(self, DiagnosticArray, topics.DIAGNOSTICS,
                                            qos.DIAGNOSTICS_QOS)
        # raw: the two fields each needs are read from the bytes (ros.cdr)
        qos.quiet_subscription(self, Imu, topics.SENSOR_IMU, self._on_imu, qos.LOOP_QOS,
                               raw=True)
        qos.quiet_subscription(self, PoseStamped, topics.SENSOR_ALTITUDE, self._on_altitude,
                               qos.LOOP_QOS, raw=True)
        self.create_timer(self.get_parameter('diagnostics_period').value, self._report)
        self.get_logger().info(
            f'estimator ready: {config.rate_hz:g} Hz, altitude_std {config.altitude_std:g} m, '
            f'acceleration_std {config.acceleration_std:g} m/s^2, gain '
            f'[{self.runtime.filter.gain[0]:.6g}, {self.runtime.filter.gain[1]:.6g}]')

    def _config(self) -> EstimatorConfig:
        """Return the filter's settings: the parameters, a scenario's taking precedence."""
        p = self.get_parameter
        config = EstimatorConfig(p('altitude_std').value, p('acceleration_std').value,
                                 p('rate_hz').value, p('imu_max_age').value,
                                 p('max_gap').value)
        path = p('scenario').value
        if not path:
            return config
        scenario = load_scenario(path)
        config = config_from_scenario(config, scenario)
        if scenario.models.state_filter is None:
            self.get_logger().warn(f'scenario {path} has no state_filter: its plant publishes '
                                   'state itself (not the sensors); filtering with the '
                                   'parameters altitude_std and acceleration_std')
        # Show the scenario's values on the parameters (read by the live checks too).
        self.set_parameters([Parameter('altitude_std', value=config.altitude_std),
                             Parameter('acceleration_std', value=config.acceleration_std)])
        return config

    def _check_parameters(self, params) -> SetParametersResult:
        """Validate only: every live parameter's range is checked by rclpy already."""
        return SetParametersResult(successful=True, reason='')

    def _apply_parameters(self, params) -> None:
        names = {prm.name: prm.value for prm in params}
        if not hasattr(self, 'runtime') or not set(names) & set(LIVE):
            return
        runtime = self.runtime
        if 'altitude_std' in names or 'acceleration_std' in names:
            runtime.set_noise(names.get('altitude_std', runtime.config.altitude_std),
                              names.get('acceleration_std', runtime.config.acceleration_std))
            self.get_logger().info(f'filter gain now [{runtime.filter.gain[0]:.6g}, '
                                   f'{runtime.filter.gain[1]:.6g}]')
        for name in ('imu_max_age', 'max_gap'):
            if name in names:
                runtime.config = runtime.config._replace(**{name: names[name]})

    # --- sensors ----------------------------------------------------------------------
    def _on_imu(self, data: bytes) -> None:
        try:
            t_ns, force_up = msgs.parse_imu_data(data)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'imu', str(exc))
            return
        self._publish(self.runtime.offer_imu(t_ns, force_up))

    def _on_altitude(self, data: bytes) -> None:
        try:
            t_ns, altitude = msgs.parse_altitude_pose_data(data, self.frame)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'altitude', str(exc))
            return
        self._publish(self.runtime.offer_altitude(t_ns, altitude))

    def _publish(self, estimates: list) -> None:
        """Publish each estimate on state, stamped with its altitude sample's time."""
        for est in estimates:
            self.pub_state.publish(msgs.make_state(
                est.t_ns, est.altitude, est.vertical_speed, *est.variances,
                frame_id=self.frame, out=self._msg_state))
            self.health.sample_processed()

    def _report(self) -> None:
        period = self.get_parameter('diagnostics_period').value
        self.health.report_samples(period, max(1.0, 3.0 * period), 'no estimate published')
        last = self.runtime.last
        self.health.put('gain', [round(float(g), 9) for g in self.runtime.filter.gain])
        self.health.report_publishers(self, topics.STATE)
        self.pub_diag.publish(self.health.array(
            last.t_ns if last is not None else self.get_clock().now().nanoseconds))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude estimator`."""
    return run(EstimatorNode, args, 'estimator')


if __name__ == '__main__':
    raise SystemExit(main())
