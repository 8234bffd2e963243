"""
Vertical plant simulator node: thrust/baseline + thrust/adaptive -> state.

Thin shell around the scenario's plant (``core.models.make_scenario_plant``:
the linear point mass of core.plant, or with ``model: nonlinear`` the vehicle
of core.vehicle), stepped per sample by ``core.models.plant_step`` as the
offline simulator steps it, a core.scenario.Scenario and
core.answers.AnswerRule, which decides which answers are applied over each
interval (pairing, hold, ``command_timeout``, and the scenario's faults);
core.runtime.plant.PlantRuntime clocks it in one of two timing modes, and the
node publishes what it returns:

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

With a ``state_filter`` in the scenario the controllers see the estimator
node's state (nodes/estimator.py): the plant publishes, instead of ``state``,
the seeded readings ``simulate`` draws on ``sensors/imu`` and
``sensors/altitude_pose``, and the true state on ``plant/state``.

Scenario keys that belong to other nodes are not silently dropped
(``scenario_key_notes``): they are logged with the node and parameters that fly them.
"""

import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, TimeReference
from std_msgs.msg import Bool, Float64

from .main import EXIT_BAD_INPUT, finish, NodeStartError, run
from ..core.answers import AnswerRule
from ..core.runtime.plant import (Finish, Interval, PlantRuntime, Sample, scenario_key_notes,
                                  scenario_plant, StartWait)
from ..core.scenario import Faults, load_scenario, Scenario, ScenarioError
from ..core.units import seconds_to_ns
from ..ros import messages as msgs, qos, topics
from ..ros.graph import PublisherGraph
from ..ros.health import Health
from ..ros.params import ParameterError
from ..ros.plant_params import declare_plant, plant_sensor_noise

SETPOINT_ACK_TIMEOUT_S = 1.0
"""
Lockstep: a setpoint change is acknowledged by its readers before the state goes out.

They are different topics, and an events-based executor runs callbacks in arrival
order: else the step's state could reach the baseline before the new setpoint.
"""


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
        declare_plant(self)
        p = self.get_parameter
        self.lockstep = bool(p('lockstep').value)
        if self.lockstep and p('use_sim_time').value:
            # The lockstep plant is the clock's source: waiting for its own /clock would
            # hang.  Like a simulator, it runs on its own time and ignores the request.
            self.get_logger().warn('use_sim_time:=true ignored: a lockstep plant publishes '
                                   '/clock itself (only the other nodes use sim time)')
            self.set_parameters([Parameter('use_sim_time', value=False)])
        self.scenario = self._load(p('scenario').value)
        if self.scenario is not None:
            refusals, notes = scenario_key_notes(self.scenario)
            if refusals:
                raise NodeStartError(f'plant: scenario {p("scenario").value}: offline only: '
                                     + '; '.join(refusals), code=EXIT_BAD_INPUT)
            for note in notes:
                self.get_logger().warn(f'scenario {note}')
        try:
            self.rate_hz, self.plant, disturbance, self.model = scenario_plant(
                self.scenario, p('rate_hz').value, p('mass').value,
                (p('thrust_min').value, p('thrust_max').value), p('initial_altitude').value,
                p('substeps').value, self.get_logger())
        except ValueError as exc:
            raise NodeStartError(f'plant: {exc}', code=EXIT_BAD_INPUT) from None
        self.noise = plant_sensor_noise(self, self.scenario)
        faults = self.scenario.faults if self.scenario else Faults()
        answers = AnswerRule(faults, p('command_timeout').value,
                             wait_adaptive=p('lockstep_wait_adaptive').value,
                             answer_limit=p('thrust_answer_limit').value)
        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/plant')
        self.recorder_ready = False
        # One message per per-sample publisher, filled in place (no construction per sample).
        self._msg_state, self._msg_dist, self._msg_total, self._msg_applied, self._msg_mass = (
            Odometry(), WrenchStamped(), WrenchStamped(), TimeReference(), Float64())
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if faults.active:
            self.get_logger().warn(
                f'scenario faults: adaptive_delay {faults.adaptive_delay:g} s, baseline_delay '
                f'{faults.baseline_delay:g} s, adaptive_drop {faults.adaptive_drop:g}')

        filtered = self.scenario is not None and self.scenario.models.state_filter is not None
        self.pub_state = (None if filtered else
                          qos.quiet_publisher(self, Odometry, topics.STATE, qos.LOOP_QOS))
        self.pub_imu, self.pub_pose, self.pub_truth = [
            qos.quiet_publisher(self, kind, topic, profile) if filtered else None
            for kind, topic, profile in ((Imu, topics.SENSOR_IMU, qos.LOOP_QOS),
                                         (PoseStamped, topics.SENSOR_ALTITUDE, qos.LOOP_QOS),
                                         (Odometry, topics.PLANT_STATE, qos.TELEMETRY_QOS))]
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
        log = self.get_logger()
        # Without a state publisher (the estimator's), wait on the readers of state instead.
        graph = PublisherGraph(self, self.pub_state, topics.STATE, self.pub_pose)
        start_wait = StartWait(graph, p('wait_subscribers').value,
                               bool(p('wait_for_recorder').value), p('recorder_timeout').value,
                               p('start_delay').value, log, time.monotonic)
        self.runtime = PlantRuntime(
            self.plant, self.noise, answers, self.rate_hz, self.lockstep, start_wait,
            self.scenario, disturbance, exit_at_end=bool(p('exit_at_end').value),
            clock_period_ns=seconds_to_ns(p('clock_period').value),
            publish_setpoint=bool(p('publish_setpoint').value),
            lockstep_retry=p('lockstep_retry').value, tally=self.health, log=log,
            wall_s=time.monotonic)
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_BASELINE, self._on_baseline,
                               qos.LOOP_QOS, raw=True)     # raw: read by ros.cdr
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_ADAPTIVE, self._on_adaptive,
                               qos.LOOP_QOS, raw=True)
        # Always: a recorder already on the graph is waited for (bounded), see StartWait.
        qos.quiet_subscription(self, Bool, topics.RECORDER_READY, self._on_recorder_ready,
                               qos.LATCHED_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        if self.lockstep:
            self.create_timer(0.02, lambda: self._emit(self.runtime.watchdog()))
        else:
            self.create_timer(self.runtime.dt, lambda: self._emit(self.runtime.tick(
                self.get_clock().now().nanoseconds)))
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
                self.runtime.answers.set_command_timeout(prm.value)
            elif prm.name == 'publish_setpoint':
                self.runtime.publish_setpoint = bool(prm.value)
            elif prm.name == 'lockstep_retry':
                self.runtime.lockstep_retry = prm.value

    # --- answers ----------------------------------------------------------------------
    def _answer(self, data: bytes, what: str) -> None:
        try:
            t_ns, force_up = msgs.parse_force_data(data)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), what, str(exc))
            return
        self._emit(self.runtime.offer(what, t_ns, force_up))

    def _on_recorder_ready(self, msg: Bool) -> None:
        self.recorder_ready = self.recorder_ready or bool(msg.data)
        self.runtime.start_wait.recorder_ready = self.recorder_ready

    def _on_baseline(self, data: bytes) -> None:
        self._answer(data, 'thrust_baseline')

    def _on_adaptive(self, data: bytes) -> None:
        self._answer(data, 'thrust_adaptive')

    # --- the loop ---------------------------------------------------------------------
    def _emit(self, items: list) -> None:
        """Publish what the runtime returned, in order; end the job at a Finish."""
        for item in items:
            if isinstance(item, Interval):
                self.pub_total.publish(msgs.make_force(item.t_ns, item.thrust_up,
                                                       topics.BODY_FRAME, out=self._msg_total))
                self.pub_applied.publish(msgs.make_time_reference(
                    item.t_ns, item.answered_ns, item.source, out=self._msg_applied))
            elif isinstance(item, Sample):
                self._publish_sample(item)
            elif isinstance(item, Finish):
                self._finish(item)

    def _publish_sample(self, sample: Sample) -> None:
        """
        Publish /clock, the setpoint when it changes, the state (or sensors), ground truth.

        The setpoint goes out before the state so the baseline has it for this
        sample (transient local, so a late subscriber still gets the latest);
        ground truth goes out after the state, off the loop's critical path.
        """
        t_ns = sample.t_ns
        if sample.clock:
            self.pub_clock.publish(Clock(clock=msgs.ns_to_stamp(t_ns)))
        if sample.setpoint is not None:
            self.pub_setpoint.publish(msgs.make_setpoint(t_ns, sample.setpoint))
            if self.lockstep and not self.pub_setpoint.wait_for_all_acked(
                    Duration(seconds=SETPOINT_ACK_TIMEOUT_S)):
                self.get_logger().warn('a subscriber did not acknowledge the new setpoint '
                                       f'within {SETPOINT_ACK_TIMEOUT_S:g} s')
        if sample.specific_force is None:
            self.pub_state.publish(msgs.make_state(t_ns, sample.altitude, sample.vertical_speed,
                                                   *sample.variances, out=self._msg_state))
        else:
            self.pub_imu.publish(msgs.make_imu(t_ns, sample.specific_force))
            self.pub_pose.publish(msgs.make_altitude_pose(t_ns, sample.altitude))
        self.runtime.published(sample)
        if sample.true_state is not None:
            self.pub_truth.publish(msgs.make_state(t_ns, *sample.true_state))
        if sample.truth is not None:
            mass, disturbance_up = sample.truth
            self.pub_mass.publish(msgs.make_float(mass, out=self._msg_mass))
            self.pub_dist.publish(msgs.make_force(t_ns, disturbance_up, topics.WORLD_FRAME,
                                                  out=self._msg_dist))

    def _finish(self, end: Finish) -> None:
        """End at the scenario's end (once every reader has the last samples) or a divergence."""
        if end.code == 0:
            if getattr(self, 'exit_code', None) is None:
                self.get_logger().info(end.text)
                self._wait_delivered()
        else:
            self.get_logger().fatal(end.text)
        finish(self, end.code)

    def _wait_delivered(self, timeout_s: float = 2.0) -> None:
        """Before exiting, wait (bounded) until every reader has the last samples."""
        for pub in (self.pub_state, self.pub_imu, self.pub_pose, self.pub_truth,
                    self.pub_total, self.pub_applied, self.pub_mass, self.pub_dist):
            if pub is not None and not pub.wait_for_all_acked(Duration(seconds=timeout_s)):
                self.get_logger().warn(f'{pub.topic_name}: not every reader acknowledged '
                                       f'the last samples within {timeout_s:g} s')

    def _report(self) -> None:
        runtime = self.runtime
        now = runtime.sample_ns(max(runtime.k, 0)) if self.lockstep else \
            self.get_clock().now().nanoseconds
        runtime.report()
        self.health.put('model', self.model)
        if hasattr(self.plant, 'rotor_speed'):
            self.health.put('rotor_speed_rad_s', round(self.plant.rotor_speed, 3))
        for topic in (topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE):
            self.health.report_publishers(self, topic)
        self.pub_diag.publish(self.health.array(now))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude plant`."""
    return run(PlantNode, args, 'plant')


if __name__ == '__main__':
    raise SystemExit(main())
