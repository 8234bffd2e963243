"""
MRAC-OBA augmenter node: (state, thrust/baseline) -> thrust/adaptive (u_a, N up).

Thin shell around core.augmenter.MracObaAugmenter: the observer, the update
law and u_a.  A state sample is processed once the baseline's answer with the
same stamp has arrived; the sample time comes from the stamps.  The parameter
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

from concurrent.futures import ProcessPoolExecutor
import math
import multiprocessing
import os
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import TimeReference
from std_msgs.msg import Bool, Float64MultiArray

from .main import EXIT_BAD_INPUT, NodeStartError, run
from ..core.adaptive_law import RobustConfig
from ..core.answers import DEFAULT_ADAPTIVE_FADE
from ..core.augmenter import DEFAULT_GAMMA, MracObaAugmenter, ON_DISABLE_MODES
from ..core.design import check_gamma, DesignError, MAX_SAMPLE_RATE_HZ
from ..core.frames import (force_up_to_ned, ned_to_force_up, state_enu_to_ned,
                           state_ned_to_enu)
from ..core.intake import check_stamp, JUMP_FACTOR, SampleKind, StateIntake, THRUST_LIMIT
from ..core.land_detector import LandDetectorParams
from ..core.margins import robust_report
from ..core.models import (augmenter_robust, make_land_detector, ModelOptions,
                           reference_input_offset, REFERENCE_MODELS)
from ..core.plant import DEFAULT_THRUST_LIMITS
from ..core.supervisor import (applied_lag, delay_margin_of, finite_weights, GuardConfig,
                               interruption, NEVER_APPLIED, PeriodStats, PlantShare,
                               resumed_share, stall_made, TimingGuard)
from ..core.units import ns_to_seconds
from ..io import margin_cache
from ..io.weights import load_weights, save_weights, WeightsFileError
from ..ros import messages as msgs, qos, topics
from ..ros.health import Health
from ..ros.params import (check_running_rate, current_values, declare, declare_design,
                          declare_intake, declare_options, design_from, DESIGN_PARAMETERS,
                          intake_limits, INTAKE_PARAMETERS, option_names, options_from,
                          ParameterError)

PENDING_LIMIT = 50
WAIT_LOG_S = 1.0
"""A sample unprocessed this long (s, wall time) is logged with what it waits for."""
LAND_PARAMETERS = tuple(option_names('land_detector', LandDetectorParams))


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
        declare(self, 'reference_model', 'thesis',
                "Reference model: 'thesis' (Ar = A - Bo K1) or 'nominal' (the nominal "
                'vehicle, k1 must be [0.0, 0.0]; the augmenter is fed u_b + m_nom g, for a '
                'baseline with its own hover feedforward such as the cascade)',
                read_only=True, constraints="'thesis' or 'nominal'")
        declare(self, 'land_detector.enabled', False,
                'Freeze the weights while the land detector says landed (thrust below '
                'land_thrust_share of hover, no vertical motion); starts landed. Off as '
                "the simulator's default for the linear model (on for model: nonlinear)",
                read_only=True)
        declare_options(self, 'land_detector', LandDetectorParams, 'Land detector')
        declare(self, 'thrust_min', DEFAULT_THRUST_LIMITS[0],
                "Vehicle's lowest total thrust (N, up): the robust law does not adapt deeper "
                'into it and u_b + u_a stays within saturation_margin of it (model: '
                "nonlinear: the rotors' range, as the plant logs)", read_only=True,
                float_range=(0.0, THRUST_LIMIT))
        declare(self, 'thrust_max', DEFAULT_THRUST_LIMITS[1],
                "Vehicle's highest total thrust (N, up), as thrust_min; more than thrust_min",
                read_only=True, float_range=(0.0, THRUST_LIMIT))
        declare(self, 'state_timeout', 0.1,
                'A gap between samples longer than this (s) restarts the observer at the '
                'measured state (weights kept) and is reported as stale; in real time so '
                'does this long (wall time) without answering a sample; after a gap u_a '
                'is held at what the plant applied until the guard re-engages it',
                float_range=(0.001, 60.0))
        declare_intake(self)
        declare(self, 'state_frame', topics.WORLD_FRAME,
                'Expected header.frame_id of state (empty: accept any)')
        declare(self, 'publish_command', False,
                'Also publish u_b + u_a on thrust/command for autopilots that take one '
                'thrust command')
        declare(self, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
                read_only=True, float_range=(0.05, 60.0))
        self._declare_guard_parameters()

        self.health = Health(self.get_fully_qualified_name(), 'mrac_altitude/augmenter')
        p = self.get_parameter
        self.weights_save_refused = ''
        """Why weights_file is not saved to (it holds something else), '' when it is."""
        warm = self._weights_from_file()
        # In real time u_a engages once timing has been seen good (lockstep is exact).
        prove_timing = not p('use_sim_time').value
        try:
            self._check_reference(current_values(self, DESIGN_PARAMETERS))
            design_from(current_values(self, DESIGN_PARAMETERS), MAX_SAMPLE_RATE_HZ)
            check_gamma(p('gamma').value)
            if not p('thrust_min').value < p('thrust_max').value:
                raise ValueError(f"thrust_min ({p('thrust_min').value:g} N) must be below "
                                 f"thrust_max ({p('thrust_max').value:g} N)")
            self.augmenter = self._make_core(enabled=p('adaptation_enabled').value
                                             and warm is None and not prove_timing)
            self.detector = None
            self.landed = False
            land = self._land_params()          # checked also while the detector is off
            if p('land_detector.enabled').value:
                self.detector = make_land_detector(ModelOptions(land_detector=land),
                                                   self.augmenter.design)
                self.landed = self.detector.landed
                self.augmenter.set_frozen(self.landed)
        except (DesignError, ValueError) as exc:
            raise NodeStartError(f'bad parameter: {exc}', EXIT_BAD_INPUT) from exc
        self._warm_up()
        self._init_guard()
        if prove_timing:
            self.start_disengaged = 'start: waiting for good timing'
        self.intake = StateIntake(intake_limits(current_values(self, INTAKE_PARAMETERS)))
        self.last_done_ns: Optional[int] = None
        self.answered_at: Optional[float] = None    # monotonic s of the last answer
        self.checked_rate_hz: Optional[float] = None
        self.pending_state: Dict[int, tuple] = {}
        self.pending_baseline: Dict[int, float] = {}
        self.last_answer: Optional[tuple] = None
        # One message per per-sample publisher, filled in place (no construction per sample).
        self._msg_adaptive, self._msg_estimate = WrenchStamped(), WrenchStamped()
        self._msg_ref = Odometry()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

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
        qos.quiet_subscription(self, WrenchStamped, topics.THRUST_TOTAL, self._on_total,
                               qos.LOOP_QOS)
        qos.quiet_subscription(self, TimeReference, topics.PLANT_APPLIED_ANSWER,
                               self._on_applied_answer, qos.LOOP_QOS)
        self.create_timer(p('diagnostics_period').value, self._report)
        # On wall time: in lockstep the sim clock stands still while the loop waits.
        self.create_timer(0.5, self._log_waits, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._start_warm(warm)
        self.pub_enabled.publish(msgs.make_bool(self.user_enabled))
        # The delay margins take seconds to compute: the guard's worker logs them later.
        self.get_logger().info('augmenter ready\n' + self.augmenter.design.report() + '\n'
                               + robust_report(self.augmenter.design, MAX_SAMPLE_RATE_HZ,
                                               self.augmenter.gamma, self.augmenter.robust,
                                               with_margins=False))

    def _declare_guard_parameters(self) -> None:
        """Parameters of bumpless switching, the timing guard and the warm start."""
        declare(self, 'transition_time', 0.5,
                'Fade u_a in or out over this long (s) when adaptation is switched (the '
                'guard holds u_a instead; 0: instant switch)', read_only=True,
                float_range=(0.0, 60.0))
        declare(self, 'delay_margin', 0.0,
                'Answers applied later than this (s) hold u_a at its value and freeze '
                "adaptation (0: the design's delay margin)", float_range=(0.0, 10.0))
        declare(self, 'guard_trip_count', 3,
                'Late observations among the last guard_window that disengage u_a',
                read_only=True, int_range=(1, 1000))
        declare(self, 'guard_window', 25,
                'Recent observations (state ages and applied lags) the guard considers',
                read_only=True, int_range=(1, 1000))
        declare(self, 'guard_resume_after', 1.0,
                'Seconds (sample time) without a late observation before a held u_a goes on '
                'without a step (the weights adapt again, u_a still held, after half of it)',
                float_range=(0.0, 600.0))
        declare(self, 'weights_file', '',
                'Save What here every weights_save_period (atomic) and warm-start from it '
                "on start ('': no file)", read_only=True)
        declare(self, 'weights_overwrite', False,
                'Replace a weights_file that exists but is not a readable weights file '
                '(default: such a file is left untouched and nothing is saved)',
                read_only=True)
        declare(self, 'weights_save_period', 1.0,
                'Period (s, wall time) of saving What to weights_file', read_only=True,
                float_range=(0.05, 3600.0))
        declare(self, 'warm_start_wait', 0.0,
                'Without a usable weights_file, wait this long (s, wall time) for '
                'augmenter/weights of another publisher to warm-start from (0: cold start)',
                read_only=True, float_range=(0.0, 60.0))

    def _make_core(self, enabled: bool) -> MracObaAugmenter:
        """Build the core augmenter from the parameters (limits as simulate sets them)."""
        p = self.get_parameter
        design = design_from(current_values(self, DESIGN_PARAMETERS))
        return MracObaAugmenter(design, gamma=p('gamma').value, on_disable=p('on_disable').value,
                                enabled=enabled, initial_weights=p('initial_weights').value,
                                transition_time=p('transition_time').value,
                                robust=self._robust(design))

    def _robust(self, design) -> RobustConfig:
        """Return the default robust law with the vehicle's thrust limits (input frame)."""
        p = self.get_parameter
        return augmenter_robust(self._input_offset(design),
                                thrust_limits=(p('thrust_min').value, p('thrust_max').value))

    def _input_offset(self, design) -> float:
        """Offset (N, NED) of the augmenter's thrust inputs: m_nom g for 'nominal', else 0."""
        return reference_input_offset(self.get_parameter('reference_model').value, design)

    def _check_reference(self, values: dict) -> None:
        """Cross-parameter rule: the nominal reference model is the vehicle itself (K1 = 0)."""
        model = self.get_parameter('reference_model').value
        if model not in REFERENCE_MODELS:
            raise ValueError(f"reference_model must be one of {', '.join(REFERENCE_MODELS)}, "
                             f'got {model!r}')
        k1 = [float(v) for v in values.get('k1', [])]
        if model == 'nominal' and k1 != [0.0, 0.0]:
            raise ValueError("reference_model 'nominal' is the nominal vehicle (K1 = 0): k1 "
                             f'must be [0.0, 0.0], got {k1}')

    def _land_params(self, changes: Optional[dict] = None) -> LandDetectorParams:
        """Return the land detector's thresholds from the parameters (and pending changes)."""
        values = current_values(self, LAND_PARAMETERS)
        values.update({k: v for k, v in (changes or {}).items() if k in LAND_PARAMETERS})
        return options_from(values, 'land_detector', LandDetectorParams)

    def _warm_up(self) -> None:
        """Run the core once on a throwaway copy so the first real sample is not late."""
        scratch = MracObaAugmenter(self.augmenter.design, gamma=self.augmenter.gamma)
        for k in range(3):
            scratch.step([0.0, 0.0], -10.0, 0.004)

    # --- guard, faults, warm start ----------------------------------------------
    def _init_guard(self) -> None:
        p = self.get_parameter
        self.user_enabled = bool(p('adaptation_enabled').value)
        self.lockstep_inputs = bool(p('use_sim_time').value)
        self.fault = ''
        self.warming = False
        self.applied_ned: Dict[int, float] = {}
        self.age_stats = PeriodStats()
        self.lag_stats = PeriodStats()
        self.margin: Optional[float] = None
        self.margin_source = ''
        self.guard: Optional[TimingGuard] = None
        self.last_saved_ns: Optional[int] = None
        self.pending_guard_change = False
        self.margin_job = None
        self.sample_times: List[float] = []
        self.rate_settled = False
        self.margin_pool: Optional[ProcessPoolExecutor] = None
        self.design_margin: Optional[tuple] = None      # (rate Hz, seconds or None)
        self.start_disengaged = ''
        self.last_authority: Optional[float] = None
        self.plant_share = PlantShare(DEFAULT_ADAPTIVE_FADE)
        self.interrupted_ns: Optional[int] = None
        self.good_weights: Optional[np.ndarray] = None
        self.state_seen_at: Optional[float] = None      # monotonic s of the last state
        self.retried_ns: Optional[int] = None   # a lockstep retry of an unprocessed sample
        self.waiting_since: Dict[int, float] = {}   # stamp -> monotonic s it began to wait
        self.starved_s = 0.0            # wall time without any state before the latest

    def _note_sample_time(self, dt: float) -> None:
        """Collect sample times until the rate is settled (median of 25 regular ones)."""
        if self.rate_settled or dt > self.get_parameter('state_timeout').value:
            self.sample_times = self.sample_times or [dt]
            return
        self.sample_times.append(dt)
        if len(self.sample_times) >= 25:
            self.sample_times = [float(np.median(self.sample_times))]
            self.rate_settled = True
            self.pending_guard_change = True

    def _guard_config(self) -> GuardConfig:
        """Thresholds from the parameters; the margin from the design unless set."""
        p = self.get_parameter
        margin = p('delay_margin').value
        rate = 1.0 / min(self.sample_times)
        if margin > 0.0:
            self.margin, self.margin_source = margin, 'parameter delay_margin'
        elif self.design_margin is not None and self.design_margin[1] is not None:
            self.margin = self.design_margin[1]
            self.margin_source = f'design, linearised loop at {self.design_margin[0]:g} Hz'
        else:
            self.margin, self.margin_source = delay_margin_of(self.augmenter, rate)
            if self.rate_settled and self.design_margin is None and self._cached_margin(rate):
                return self._guard_config()
            if self.rate_settled and self.design_margin is None:
                self._start_margin_job(rate)
            if self.design_margin is None:
                self.margin_source += ' until the design margin is computed'
        return GuardConfig(delay_margin=self.margin, trip_count=p('guard_trip_count').value,
                           window=max(p('guard_window').value, p('guard_trip_count').value),
                           resume_after=p('guard_resume_after').value)

    def _cached_margin(self, rate_hz: float) -> bool:
        """Take the margin from the cache if it is there (a file read, no computing)."""
        key = margin_cache.margin_key(self.augmenter.design, round(rate_hz, 3),
                                      list(self.augmenter.gamma),
                                      self.augmenter.robust)
        seconds = margin_cache.lookup(key)
        if seconds is not None:
            self.design_margin = (round(rate_hz, 3), seconds)
        return seconds is not None

    def _start_margin_pool(self) -> None:
        """Start the (niced) worker process, only when a margin is not in the cache."""
        if self.get_parameter('delay_margin').value > 0.0:
            return
        self.margin_pool = ProcessPoolExecutor(
            max_workers=1, mp_context=multiprocessing.get_context('spawn'),
            initializer=margin_cache.worker_init)

    def _start_margin_job(self, rate_hz: float) -> None:
        """Compute the design's delay margin in a worker process (it takes seconds)."""
        if self.margin_job is not None:
            return
        if self.margin_pool is None:
            self._start_margin_pool()
        if self.margin_pool is None:
            return
        self.margin_rate = round(rate_hz, 3)
        self.margin_job = self.margin_pool.submit(
            margin_cache.compute_and_cache, self.augmenter.design, self.margin_rate,
            list(self.augmenter.gamma), self.augmenter.robust)

    def _collect_margin_job(self) -> None:
        """Take the worker's margin once it is there; the guard switches to it."""
        job = self.margin_job
        if job is None or not job.done():
            return
        self.margin_job = None
        try:
            seconds = job.result()
        except Exception as exc:  # noqa: B902 - a failed computation keeps the fallback
            self.get_logger().warn(f'delay margin not computed ({exc}); keeping '
                                   f'{self.margin_source}')
            seconds = None
        self.design_margin = (self.margin_rate, seconds)
        if seconds is not None:
            self.guard.set_config(self._guard_config())
            self.get_logger().info(f'timing guard: delay margin {1e3 * self.margin:.1f} ms '
                                   f'({self.margin_source})')

    def close(self) -> None:
        """Stop the margin worker (run() calls this after destroy_node)."""
        if self.margin_pool is not None:
            self.margin_pool.shutdown(wait=False, cancel_futures=True)

    def _observe_timing(self, t_ns: int, lag_s: float, what: str) -> None:
        """
        One lag observation for the guard; fade out / back in when it decides so.

        In lockstep (use_sim_time) the lags are measured and reported but the guard
        does not act: there the timing is the scenario's own (its delay faults), and
        the run must replay the offline simulator exactly.
        """
        if self.guard is not None and not self.lockstep_inputs:
            self._guard_decided(self.guard.observe(ns_to_seconds(t_ns), lag_s, what))

    def _interrupt_guard(self, t_ns: int, reason: str) -> None:
        if self.guard is not None and not self.lockstep_inputs:
            self._guard_decided(self.guard.interrupt(ns_to_seconds(t_ns), reason))

    def _guard_decided(self, decision) -> None:
        if decision.changed:
            if decision.engaged:
                self.get_logger().info('timing back within the delay margin: u_a fades in')
            elif decision.adapting:
                self.get_logger().info('timing good again: the weights adapt, u_a held out '
                                       'until it fades in')
            else:
                self.get_logger().warn(f'{decision.reason}: u_a fades out, adaptation frozen')
            self._apply_enabled()

    def _apply_enabled(self) -> None:
        """Give the core the effective switch: the user's, the guard's, faults, warm start."""
        guard = self.guard
        engaged = not self.start_disengaged if guard is None else guard.engaged
        adapting = engaged if guard is None else guard.adapting
        want = self.user_enabled and not self.fault and not self.warming
        self.augmenter.set_held(not engaged)
        self.augmenter.set_frozen(not adapting or self.landed)
        if want != self.augmenter.enabled:
            self.augmenter.set_enabled(want)

    def _on_total(self, msg: WrenchStamped) -> None:
        """Thrust the plant applied over the interval from the stamp: the law's input."""
        try:
            t_ns, thrust_up = msgs.parse_force(msg)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'thrust_total', str(exc))
            return
        self.applied_ned[t_ns] = float(force_up_to_ned(thrust_up))
        while len(self.applied_ned) > PENDING_LIMIT:
            del self.applied_ned[min(self.applied_ned)]
        if self.lockstep_inputs:
            self._process()

    def _on_applied_answer(self, msg: TimeReference) -> None:
        """Which sample's answers the plant applied over the interval: the applied lag."""
        self.plant_share.report(msgs.stamp_to_ns(msg.time_ref), msg.source)
        lag = applied_lag(msgs.stamp_to_ns(msg.header.stamp), msgs.stamp_to_ns(msg.time_ref),
                          msg.source)
        if lag is not None:
            self.lag_stats.add(lag)
            self._observe_timing(msgs.stamp_to_ns(msg.header.stamp), lag, 'applied lag')

    def _applied_ready(self) -> bool:
        """
        In lockstep, wait for the thrust applied over the last interval (exact replay).

        The plant publishes it with the next state, before any answer, but the
        executor may take thrust/baseline first; in real time nothing waits (the
        core assumes the commanded thrust when it is missing).
        """
        last = self.last_done_ns
        return (not self.lockstep_inputs or last is None or last in self.applied_ned
                or len(self.pending_state) > 2 or self.retried_ns in self.pending_state)

    def _on_fault(self, fault: str, t_ns: int) -> None:
        """Handle a core fault: adaptation off (the parameter too), ERROR diagnostic, logged."""
        self.health.count('faults')
        if self.fault:
            return                  # already off; the core repeats it while e is out
        since = (None if self.interrupted_ns is None
                 else ns_to_seconds(t_ns - self.interrupted_ns))
        if (not self.lockstep_inputs and self.good_weights is not None
                and stall_made(since)):
            # The stall's error, not the law's (core.supervisor.stall_made): the weights
            # it had, u_a held at its value until timing is good.
            self.health.count('stall_faults')
            self.augmenter.resume_after_fault(self.good_weights)
            self.get_logger().warn(f'{fault} {since:.3f} s after an interruption: taken for '
                                   "the stall's, weights kept, u_a held until timing is good")
            self._interrupt_guard(t_ns, 'estimation error after an interruption')
            self._apply_enabled()
            return
        self.fault = fault
        self.health.error('fault', True, f'adaptation switched off: {fault}')
        self.get_logger().error(f'augmenter fault, adaptation switched off and weights '
                                f'reset: {fault}')
        self.set_parameters([Parameter('adaptation_enabled', Parameter.Type.BOOL, False)])

    def _weights_from_file(self):
        """Weights of weights_file if it holds valid ones (logged either way), else None."""
        path = self.get_parameter('weights_file').value
        if not path:
            return None
        if not os.path.exists(path):
            self.get_logger().info(f'no weights file {path} yet: cold start')
            return None
        try:
            weights, stamp_ns = load_weights(path)
        except (WeightsFileError, ValueError) as exc:
            if self.get_parameter('weights_overwrite').value and os.path.isfile(path) \
                    and not os.path.islink(path):
                self.get_logger().warn(f'weights file ignored: {exc}; it will be replaced at '
                                       'the first save (weights_overwrite is true)')
            else:
                self.weights_save_refused = str(exc)
                self.get_logger().warn(f'weights file ignored: {exc}; it is left untouched '
                                       'and the weights are not saved (give a new '
                                       'weights_file, or weights_overwrite:=true to replace '
                                       'it)')
            return None
        self.get_logger().info(f'warm start from {path} (saved at stamp '
                               f'{ns_to_seconds(stamp_ns):.3f} s): {list(weights)}')
        return weights

    def _start_warm(self, weights) -> None:
        """Warm-start from file weights, or wait for the graph's, then fade in."""
        p = self.get_parameter
        if p('weights_file').value and not self.weights_save_refused:
            self.create_timer(p('weights_save_period').value, self._save_weights)
        if weights is not None:
            self._engage_warm(weights, 'file')
        elif p('warm_start_wait').value > 0.0:
            self.warming = True
            self._apply_enabled()
            self.warm_deadline = time.monotonic() + p('warm_start_wait').value
            self.warm_sub = self.create_subscription(
                Float64MultiArray, topics.WEIGHTS, self._on_graph_weights, qos.TELEMETRY_QOS)
            self.warm_timer = self.create_timer(0.05, self._warm_wait_tick)
            self.get_logger().info(f'waiting up to {p("warm_start_wait").value:g} s for '
                                   f'{topics.WEIGHTS} to warm-start from')

    def _engage_warm(self, weights, source: str) -> None:
        """Take warm weights; u_a fades in once the guard has seen good timing."""
        try:
            self.augmenter.set_weights(weights)     # the core validates (projection bound)
        except ValueError as exc:
            self.get_logger().warn(f'warm-start weights from {source} ignored: {exc}')
            source = f'none ({source} refused)'
        else:
            self.start_disengaged = f'warm start from {source}: waiting for good timing'
        self.health.put('warm_start', source)
        self.warming = False
        self._apply_enabled()

    def _on_graph_weights(self, msg: Float64MultiArray) -> None:
        if not self.warming:
            return
        try:
            weights = finite_weights(msg.data)
        except ValueError as exc:
            self.health.reject(self.get_logger(), 'weights', str(exc))
            return
        self.get_logger().info(f'warm start from {topics.WEIGHTS}: {list(weights)}')
        self._end_warm_wait()
        self._engage_warm(weights, 'graph')

    def _warm_wait_tick(self) -> None:
        if self.warming and time.monotonic() >= self.warm_deadline:
            self.get_logger().info(f'no {topics.WEIGHTS} within warm_start_wait: cold start')
            self._end_warm_wait()
            self.health.put('warm_start', 'none (cold)')
            self.warming = False
            self._apply_enabled()

    def _end_warm_wait(self) -> None:
        self.destroy_timer(self.warm_timer)
        self.destroy_subscription(self.warm_sub)

    def _save_weights(self) -> None:
        """Save What to weights_file (atomic) if a sample moved it and no fault is raised."""
        last = self.last_done_ns
        if last is None or last == self.last_saved_ns or self.fault or self.warming:
            return
        try:
            save_weights(self.get_parameter('weights_file').value, self.augmenter.weights, last,
                         overwrite=self.get_parameter('weights_overwrite').value)
            self.last_saved_ns = last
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
                self._check_reference(values)
                design_from(values, self.intake.rate_hz or MAX_SAMPLE_RATE_HZ)
            if set(changes) & set(LAND_PARAMETERS):
                self._land_params(changes)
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
        design = None
        if set(changes) & set(DESIGN_PARAMETERS):
            design = design_from(current_values(self, DESIGN_PARAMETERS),
                                 self.intake.rate_hz or MAX_SAMPLE_RATE_HZ)
            # The input offset (nominal: m_nom g) moves the limits with nominal_mass.
            self.augmenter.robust = self._robust(design)
            self.augmenter.set_design(design)
            self.get_logger().info('design changed\n' + design.report())
        if self.detector is not None and (design is not None
                                          or set(changes) & set(LAND_PARAMETERS)):
            detector = make_land_detector(ModelOptions(land_detector=self._land_params()),
                                          self.augmenter.design)
            detector.landed, detector.low_time = self.detector.landed, self.detector.low_time
            self.detector = detector
        if 'gamma' in changes:
            self.augmenter.set_gamma(changes['gamma'])
        if 'on_disable' in changes:
            self.augmenter.on_disable = changes['on_disable']
        if set(changes) & set(INTAKE_PARAMETERS):
            self.intake.limits = intake_limits(current_values(self, INTAKE_PARAMETERS))
        if 'adaptation_enabled' in changes:
            self._set_user_enabled(bool(changes['adaptation_enabled']))
        if design is not None or 'gamma' in changes:
            self.design_margin = None           # recomputed for the new loop
        if self.guard is not None and (design is not None or {
                'delay_margin', 'guard_resume_after', 'gamma'} & set(changes)):
            self.pending_guard_change = True

    def _set_user_enabled(self, enabled: bool) -> None:
        """Take the user's (or a fault's) adaptation_enabled: fades; true clears a fault."""
        if enabled != self.user_enabled:
            self.get_logger().info(f'adaptation {"enabled" if enabled else "disabled"}')
        self.user_enabled = enabled
        if enabled and self.fault:
            self.get_logger().info(f'fault cleared by adaptation_enabled true: {self.fault}')
            self.fault = ''
            self.health.error('fault', False)
        self._apply_enabled()
        self.pub_enabled.publish(msgs.make_bool(enabled))

    # --- topics -----------------------------------------------------------------
    def _on_state(self, msg: Odometry) -> None:
        now = time.monotonic()
        if self.state_seen_at is not None:
            self.starved_s = now - self.state_seen_at
        self.state_seen_at = now
        sample = msgs.receive_state(self, msg, self.intake, self.health)
        if sample is None:
            return
        if sample.kind is SampleKind.REPEAT:
            if self.last_answer is not None and self.last_answer[0] == sample.t_ns:
                self._republish()
            elif sample.t_ns in self.pending_state and self.lockstep_inputs:
                # The lockstep plant's retry of a sample still unprocessed: what it waits
                # for (thrust/total of the interval before) is not coming; go on without.
                self.retried_ns = sample.t_ns
                self._process()
            return
        if sample.reanchored:
            self.last_done_ns = None    # the last one processed may be the outlier
        self.pending_state[sample.t_ns] = (sample.altitude, sample.vertical_speed,
                                           sample.gap or bool(sample.reanchored))
        self.waiting_since.setdefault(sample.t_ns, time.monotonic())
        self._process()

    def _on_baseline(self, msg: WrenchStamped) -> None:
        try:
            t_ns, thrust_up = msgs.parse_force(msg)
            reason = check_stamp(t_ns, self.get_clock().now().nanoseconds,
                                 self.intake.limits.max_future_ns)
            if reason:
                raise msgs.RejectedMessage(reason)
        except msgs.RejectedMessage as exc:
            self.health.reject(self.get_logger(), 'thrust_baseline', str(exc))
            return
        if self.last_done_ns is not None and t_ns <= self.last_done_ns:
            return                      # answer to a sample already processed (a retry)
        newest, interval = self.intake.last_ns, self.intake.interval_ns
        if (self.lockstep_inputs and newest is not None and interval
                and t_ns > newest + JUMP_FACTOR * interval):
            # The lockstep baseline answers the states the plant published, never one two
            # samples ahead of the newest: a foreign answer, kept out of the pairing.
            self.health.reject(self.get_logger(), 'thrust_baseline',
                               f'stamp {ns_to_seconds(t_ns):.6f} s ahead of the state stream')
            return
        if t_ns not in self.pending_baseline:
            self.waiting_since.setdefault(t_ns, time.monotonic())
        self.pending_baseline[t_ns] = thrust_up
        self._process()

    def _process(self) -> None:
        """Process every state sample whose baseline answer has arrived, in order."""
        for t_ns in sorted(set(self.pending_state) & set(self.pending_baseline)):
            if not self._applied_ready():
                break
            altitude, speed, restart = self.pending_state.pop(t_ns)
            self._step(t_ns, altitude, speed, self.pending_baseline.pop(t_ns), restart)
        done = self.last_done_ns
        for t in [t for t in self.waiting_since
                  if t not in self.pending_state and t not in self.pending_baseline
                  or (done is not None and t <= done)]:
            del self.waiting_since[t]
        for pending in (self.pending_state, self.pending_baseline):
            for t in [t for t in pending if done is not None and t <= done]:
                del pending[t]      # older than what was processed: never completed
            while len(pending) > PENDING_LIMIT:
                del pending[min(pending)]
                self.health.count('unmatched_samples')

    def _step(self, t_ns: int, altitude: float, speed: float, thrust_baseline_up: float,
              restart: bool = False) -> None:
        last = self.last_done_ns
        dt = 0.0 if last is None else ns_to_seconds(t_ns - last)
        timeout = self.get_parameter('state_timeout').value
        gap = last is not None and dt > timeout
        now_mono = time.monotonic()
        idle = (None if self.lockstep_inputs or self.answered_at is None
                else now_mono - self.answered_at)
        reason = interruption(dt if last is not None else None, idle, timeout)
        if reason:
            self.health.count('state_gaps' if gap else 'answer_gaps')
            self.interrupted_ns = t_ns
            # u_a is held at the share the plant applied meanwhile (core.answers rule 4)
            # while the weights catch up with the samples this augmenter missed (the
            # guard), then goes on without a step (core.augmenter: held out, and back
            # without a bump); a frozen plant (one sample further) missed nothing.
            interval = self.intake.interval_ns
            share = resumed_share(self.plant_share.share, self.starved_s,
                                  dt if last is not None else 0.0, timeout,
                                  ns_to_seconds(interval) if interval else 0.0)
            if share < 1.0 or gap:
                self._interrupt_guard(t_ns, reason)
            if not self.lockstep_inputs:
                self.augmenter.limit_authority(share)
        if restart or gap or dt <= 0.0:
            # A gap, a re-anchor, or nothing to integrate from (no sample processed since
            # a re-anchor: a sample accepted before it whose answer came late): restart
            # the observer at y (weights kept), integrate nothing over the interval.
            self.augmenter.reset()
            last, dt = None, 0.0
        self._observe_age(t_ns, dt)
        try:
            out = self._core_step(t_ns, last, altitude, speed, thrust_baseline_up, dt)
        except ValueError as exc:
            # The core refuses what it cannot integrate; the node must not die of it.
            self.health.reject(self.get_logger(), 'state', f'{exc}; observer restarted')
            self.augmenter.reset()
            return
        if out.fault:
            self._on_fault(out.fault, t_ns)
        else:
            self.good_weights = out.weights
        self.last_authority = out.authority
        thrust_up = float(ned_to_force_up(out.thrust_adaptive))
        estimate_up = float(ned_to_force_up(out.matched_uncertainty))
        if not (math.isfinite(thrust_up) and math.isfinite(estimate_up)):
            self.health.reject(self.get_logger(), 'state',
                               'augmenter output not finite; observer restarted')
            self.augmenter.reset()
            return
        self.last_done_ns = t_ns
        self.answered_at = now_mono
        self.health.sample_processed()
        ref_alt, ref_speed = state_ned_to_enu(out.x_ref)
        self.last_answer = (t_ns, thrust_up, thrust_baseline_up)
        self._republish()
        self.pub_reference.publish(msgs.make_state(t_ns, ref_alt, ref_speed, out=self._msg_ref))
        self.pub_estimate.publish(msgs.make_force(t_ns, estimate_up, topics.WORLD_FRAME,
                                                  out=self._msg_estimate))
        if not self.warming:
            self.pub_weights.publish(msgs.make_weights(out.weights))
        self.health.put('loop_gain_kappa', round(out.loop_gain, 4))
        self.health.put('matched_uncertainty_n', round(estimate_up, 4))

    def _observe_age(self, t_ns: int, dt: float) -> None:
        """Measure the sample's age (node clock minus stamp); set the guard up at dt > 0."""
        if dt > 0.0:
            self._note_sample_time(dt)
            if self.guard is None:
                self.guard = TimingGuard(self._guard_config())
                self.get_logger().info(f'timing guard: delay margin {1e3 * self.margin:.1f} '
                                       f'ms ({self.margin_source})')
                if self.start_disengaged:
                    self._interrupt_guard(t_ns, self.start_disengaged)
            elif self.pending_guard_change:
                before = self.guard.config.delay_margin
                self.guard.set_config(self._guard_config())
                self.pending_guard_change = False
                if self.margin != before:
                    self.get_logger().info(f'timing guard: delay margin {1e3 * self.margin:.1f}'
                                           f' ms ({self.margin_source})')
            else:
                self._collect_margin_job()
        age = max(0.0, ns_to_seconds(self.get_clock().now().nanoseconds - t_ns))
        self.age_stats.add(age)         # reported, not a rule (core.supervisor says why)

    def _core_step(self, t_ns: int, last: Optional[int], altitude: float, speed: float,
                   thrust_baseline_up: float, dt: float):
        """One core step; the thrust applied over the interval ending now, if reported."""
        applied = self.applied_ned.pop(last, None) if last is not None else None
        for t in [t for t in self.applied_ned if last is not None and t < last]:
            del self.applied_ned[t]
        u_b = force_up_to_ned(thrust_baseline_up)
        if self.detector is not None:
            # As simulate: the detector sees the thrust applied over the last interval
            # (this sample's u_b when none is reported) and the measured speed.  dt is
            # 0 at the first sample (simulate: the sample time), which only delays a
            # landing verdict by one sample; the vehicle starts landed.
            landed = self.detector.update(thrust_baseline_up if applied is None
                                          else ned_to_force_up(applied), speed, dt)
            if landed != self.landed:
                self.landed = landed
                self.health.count('land_detector_changes')
                self.get_logger().info(f'land detector: {"landed" if landed else "in air"} at '
                                       f'{ns_to_seconds(t_ns):.3f} s (weights '
                                       f'{"frozen" if landed else "adapting"})')
                self._apply_enabled()
        offset = self._input_offset(self.augmenter.design)
        return self.augmenter.step(state_enu_to_ned(altitude, speed), u_b + offset, dt,
                                   thrust_applied_ned=None if applied is None
                                   else applied + offset)

    def _republish(self) -> None:
        if self.last_answer is None:
            return
        t_ns, thrust_up, thrust_baseline_up = self.last_answer
        self.pub_adaptive.publish(msgs.make_force(t_ns, thrust_up, topics.BODY_FRAME,
                                                  out=self._msg_adaptive))
        if self.get_parameter('publish_command').value:
            self.pub_command.publish(msgs.make_force(t_ns, thrust_up + thrust_baseline_up,
                                                     topics.BODY_FRAME))

    def _log_waits(self) -> None:
        """Say what the oldest unprocessed sample waits for, once it waited WAIT_LOG_S."""
        if not self.waiting_since:
            return
        t_ns = min(self.waiting_since)
        waited = time.monotonic() - self.waiting_since[t_ns]
        if waited < WAIT_LOG_S:
            return
        if t_ns not in self.pending_state:
            wanted = 'its state (a thrust/baseline came first)'
        elif t_ns not in self.pending_baseline:
            wanted = 'thrust/baseline'
        else:
            wanted = 'thrust/total of the interval before it'
        self.get_logger().warn(f'sample {ns_to_seconds(t_ns):.6f} s waits {waited:.1f} s '
                               f'(wall time) for {wanted}', throttle_duration_sec=3.0)

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.health.report_samples(self.get_parameter('diagnostics_period').value,
                                   self.get_parameter('state_timeout').value,
                                   'no sample processed within state_timeout')
        self.health.warn('baseline', len(self.pending_state) > 5,
                         'state arriving without thrust/baseline')
        self.health.put('adaptation_enabled', self.user_enabled)
        self.health.put('land_detector', 'off' if self.detector is None else
                        'landed' if self.landed else 'in air')
        self._report_guard()
        self.health.report_publishers(self, topics.STATE)
        self.checked_rate_hz = check_running_rate(self, self.augmenter.design, self.intake.rate_hz,
                                                  self.checked_rate_hz)
        self.pub_diag.publish(self.health.array(now))

    def _report_guard(self) -> None:
        """State age and applied lag (p50/max over the period), margin, guard state."""
        for key, stats in (('state_age', self.age_stats), ('applied_lag', self.lag_stats)):
            taken = stats.take()
            if taken is not None:
                p50, peak, _ = taken
                self.health.put(f'{key}_p50_ms', round(1e3 * p50, 3))
                self.health.put(f'{key}_max_ms', 'never applied' if peak == NEVER_APPLIED
                                else round(1e3 * peak, 3))
        if self.margin is not None:
            self.health.put('delay_margin_ms', round(1e3 * self.margin, 3))
            self.health.put('delay_margin_source', self.margin_source)
        guard = self.guard
        self.health.put('guard', 'engaged' if guard is None or guard.engaged
                        else 'adapting, u_a held out' if guard.adapting else 'faded out')
        self.health.put('guard_trips', 0 if guard is None else guard.trips)
        self.health.warn('timing', guard is not None and not guard.engaged,
                         f'u_a faded out: {guard.reason}' if guard is not None else '')
        if self.last_authority is not None:
            self.health.put('authority', round(self.last_authority, 3))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of `ros2 run mrac_altitude augmenter`."""
    return run(AugmenterNode, args, 'augmenter')


if __name__ == '__main__':
    raise SystemExit(main())
