"""
Which vehicle, baseline and sensors a scenario flies.

The scenario keys ``model``, ``vehicle``, ``baseline``, ``cascade``,
``state_filter``, ``land_detector`` and ``reference_model``, and the factories
the simulator and the nodes build from them.

    model: linear            # linear (thesis 3.1-3.2, default) | nonlinear (core.vehicle)
                             # | rotorpy (RotorPy's 6-DoF multirotor, core.rotorpy_vehicle)
    vehicle: {...}           # nonlinear vehicle parameters (core.vehicle.VehicleParams)
    rotorpy: {...}           # RotorPy airframe, parameters, wind, sensors (core.rotorpy_vehicle)
    baseline: thesis         # thesis (integral state feedback, default) | cascade (PX4-style)
    cascade: {...}           # cascade gains (core.cascade.CascadeGains)
    state_filter: {...}      # optional: Kalman filter between sensors and controllers
    land_detector: {...}     # in-air detection freezing adaptation on the ground;
                             # default on with the nonlinear model, off with the linear one
                             # (false / true / a mapping of thresholds)
    reference_model: nominal # nominal (default: the nominal vehicle, any setpoint the
                             # thrust range allows) | thesis (the thesis's Ar)
    baseline_thrust_limits: vehicle  # vehicle (default) | unlimited (the thesis's baseline)
    design: {...}            # the design and its robust bounds (core.loop_design);
                             # default the thesis's

Baseline thrust limits.  With ``baseline_thrust_limits: vehicle`` the baseline
knows the thrust the vehicle can make (the scenario's ``thrust_limits``, else
``DEFAULT_THRUST_LIMITS``; the nonlinear vehicle's rotor range) and clamps u_b
to it with anti-windup, so a push that asks for less than the minimum (or more
than the maximum) thrust does not wind its integrator up.  ``unlimited`` is the
thesis's baseline, without limits (it winds up where the plant clips).
``baseline_limits`` resolves them, for the simulator, the batch and the
baseline node alike.

Reference model.  The thesis's reference model Ar = A - Bo K1 (K1 = [60.4,
21.14]) has no gravity and a spring towards z = 0; its own baseline was designed
on it.  A user's baseline (the cascade) is designed for the vehicle itself and
carries a hover-thrust feedforward.  On such a baseline the thesis reference
model pulls the vehicle away from the setpoint (measured: 1 m setpoint, the
cascade with MRAC settles at 0.31 m).  ``reference_model: nominal`` makes the
reference model the nominal vehicle: K1 = 0 and the augmenter fed the baseline
thrust relative to the nominal hover thrust, u_b + m_nom g (NED).  The ideal
weights keep the thesis's regressor, W = [m - m_nom, 0, 0, 1 - m/m_nom, d], so
the nominal vehicle needs u_a = 0 and the augmenter only removes the mismatch.

``nominal`` is the default for every baseline: with the thesis's model the
baseline settles at u_b = k1_z h (60.4 N per metre on the thesis's vehicle), so
the thrust range bounds the setpoints (1.3 m on the nonlinear vehicle, where
MRAC-OBA then holds the vehicle below a setpoint the baseline alone reaches);
the nominal model asks the hover thrust at any altitude (docs/YOUR_VEHICLE.md).
``reference_model: thesis`` reproduces the thesis (config/scenarios/thesis.yaml).
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Tuple, Union

import numpy as np

from .adaptive_law import RobustConfig
from .baseline import BaselineController
from .cascade import CascadeController, CascadeGains
from .design import Design, GRAVITY, make_design
from .frames import altitude_to_ned_z
from .land_detector import LandDetector, LandDetectorParams
from .loop_design import LoopDesign, parse_loop_design
from .options import OptionError, options_to_dict, parse_options
from .plant import DEFAULT_THRUST_LIMITS, NedForce, VerticalPlant
from .state_filter import accelerometer_noise, StateFilter, StateFilterParams
from .vehicle import NonlinearVehicle, VehicleParams

MODELS = ('linear', 'nonlinear', 'rotorpy')
ROTOR_MODELS = ('nonlinear', 'rotorpy')
"""Models whose rotors bound the thrust (the scenario's thrust_limits do not apply)."""
BASELINES = ('thesis', 'cascade')
REFERENCE_MODELS = ('thesis', 'nominal')
BASELINE_THRUST_LIMITS = ('vehicle', 'unlimited')
"""Values of the scenario key ``baseline_thrust_limits``: the vehicle's, or none (thesis)."""
MODEL_KEYS = ('model', 'vehicle', 'baseline', 'cascade', 'state_filter', 'land_detector',
              'reference_model', 'baseline_thrust_limits', 'rotorpy', 'design')


@dataclass(frozen=True)
class ModelOptions:
    """The vehicle model, baseline and sensor chain of a scenario."""

    model: str = 'linear'
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    baseline: str = 'thesis'
    cascade: CascadeGains = field(default_factory=CascadeGains)
    state_filter: Optional[StateFilterParams] = None
    land_detector: Optional[LandDetectorParams] = None
    reference_model: str = 'thesis'
    baseline_thrust_limits: str = 'vehicle'
    """'vehicle': the baseline clamps u_b to the vehicle's thrust limits (anti-windup);
    'unlimited': the thesis's baseline, unclamped."""
    loop_design: Optional[LoopDesign] = None
    """The scenario's ``design`` key (core.loop_design); None: the thesis's design."""
    rotorpy: Optional[Any] = None
    """``model: rotorpy``: core.rotorpy_vehicle.RotorpyOptions."""

    @property
    def rotor_bounded(self) -> bool:
        """Return True if the vehicle's rotors bound the thrust (nonlinear, rotorpy)."""
        return self.model in ROTOR_MODELS

    def design(self) -> Design:
        """Return the scenario's design, else its reference model's default (nominal: K1 0)."""
        if self.loop_design is not None:
            return self.loop_design.design()
        return default_design(self.reference_model)

    def robust(self) -> RobustConfig:
        """Return the default robust law with the ``design`` key's bounds, if any."""
        return RobustConfig() if self.loop_design is None else self.loop_design.robust()

    def augmenter_input_offset(self, design: Design) -> float:
        """Add this to u_b (NED) before the augmenter: m_nom g for the nominal model, else 0."""
        return reference_input_offset(self.reference_model, design)

    def to_dict(self) -> dict:
        """Scenario keys that reproduce these options (YAML-ready)."""
        out = {'model': self.model, 'vehicle': options_to_dict(self.vehicle),
               'baseline': self.baseline, 'reference_model': self.reference_model,
               'baseline_thrust_limits': self.baseline_thrust_limits,
               'cascade': options_to_dict(self.cascade),
               'land_detector': (False if self.land_detector is None
                                 else options_to_dict(self.land_detector))}
        if self.state_filter is not None:
            out['state_filter'] = options_to_dict(self.state_filter)
        if self.rotorpy is not None:
            out['rotorpy'] = self.rotorpy.to_dict()
        if self.loop_design is not None:
            out['design'] = self.loop_design.to_dict()
        return out


def default_design(reference_model: str) -> Design:
    """Return the thesis's design for ``reference_model``: its K1, or K1 = 0 for 'nominal'."""
    return make_design(k1=(0.0, 0.0)) if reference_model == 'nominal' else make_design()


def reference_input_offset(reference_model: str, design: Design) -> float:
    """
    Offset (N, NED) added to u_b and to the applied thrust before the augmenter.

    m_nom g for ``reference_model: nominal`` (the augmenter sees the baseline
    thrust relative to the nominal hover thrust), 0 for ``thesis``; ValueError
    for another name.
    """
    if reference_model not in REFERENCE_MODELS:
        raise ValueError(f'reference_model must be one of {", ".join(REFERENCE_MODELS)}, '
                         f'got {reference_model!r}')
    return design.nominal_mass * GRAVITY if reference_model == 'nominal' else 0.0


def augmenter_robust(input_offset: float, robust: RobustConfig = RobustConfig(),
                     thrust_limits: Optional[Tuple[float, float]] = None) -> RobustConfig:
    """
    ``robust`` with its thrust limits moved into the augmenter's input frame.

    ``thrust_limits`` ([min, max] total thrust, N, up), when given, replace
    ``robust``'s first.  The augmenter sees u_b + offset (NED), so limits on the
    total thrust move by the same amount: [lo, hi] up becomes [lo - offset, hi - offset].
    """
    lo, hi = robust.thrust_limits if thrust_limits is None else thrust_limits
    return dataclasses.replace(robust, thrust_limits=(lo - input_offset, hi - input_offset))


def vehicle_thrust_limits(options: ModelOptions,
                          thrust_limits: Optional[Tuple[float, float]] = None
                          ) -> Tuple[float, float]:
    """
    [min, max] total thrust (N, up) the vehicle can make: what the plant clips to.

    The nonlinear vehicle's (or RotorPy airframe's) rotor range; else
    ``thrust_limits`` (a scenario's), or ``DEFAULT_THRUST_LIMITS``.
    """
    if options.model == 'nonlinear':
        return options.vehicle.thrust_min_up, options.vehicle.thrust_max_up
    if options.model == 'rotorpy':
        return options.rotorpy.thrust_min_up, options.rotorpy.thrust_max_up
    lo, hi = thrust_limits or DEFAULT_THRUST_LIMITS
    return float(lo), float(hi)


def scenario_robust(options: ModelOptions, design: Design,
                    thrust_limits: Optional[Tuple[float, float]] = None) -> RobustConfig:
    """
    Return the default robust law told the vehicle's thrust limits (augmenter input frame).

    So that its saturation awareness (no step deeper into saturation, u_b + u_a
    within the limits plus the margin) acts where the plant clips: the
    simulator's and the batch's augmenter; the node takes the limits from its
    ``thrust_min``/``thrust_max`` parameters.
    """
    return augmenter_robust(options.augmenter_input_offset(design), options.robust(),
                            thrust_limits=vehicle_thrust_limits(options, thrust_limits))


def parse_model_options(data: Mapping[str, Any]) -> ModelOptions:
    """Read the model keys of a scenario mapping; OptionError names the key."""
    model = data.get('model', 'linear')
    if model not in MODELS:
        raise OptionError(f'model: must be one of {", ".join(MODELS)}, got {model!r}')
    baseline = data.get('baseline', 'thesis')
    if baseline not in BASELINES:
        raise OptionError(f'baseline: must be one of {", ".join(BASELINES)}, got {baseline!r}')
    reference = data.get('reference_model', 'nominal')
    if reference not in REFERENCE_MODELS:
        raise OptionError(f'reference_model: must be one of {", ".join(REFERENCE_MODELS)}, '
                          f'got {reference!r}')
    baseline_thrust_limits = data.get('baseline_thrust_limits', 'vehicle')
    if baseline_thrust_limits not in BASELINE_THRUST_LIMITS:
        raise OptionError(f'baseline_thrust_limits: must be one of '
                          f'{", ".join(BASELINE_THRUST_LIMITS)}, got {baseline_thrust_limits!r}')
    state_filter = data.get('state_filter')
    if state_filter is not None and state_filter is not False:
        state_filter = parse_options('state_filter', {} if state_filter is True
                                     else state_filter, StateFilterParams)
    else:
        state_filter = None
    detector = data.get('land_detector', model == 'nonlinear')
    if detector is False or detector is None:
        detector = None
    else:
        detector = parse_options('land_detector', {} if detector is True else detector,
                                 LandDetectorParams)
    try:
        from .rotorpy_vehicle import parse_rotorpy
    except ImportError as exc:   # pragma: no cover - the module itself imports numpy only
        raise OptionError(f'rotorpy: {exc}') from None
    rotorpy = parse_rotorpy(data.get('rotorpy'), model)
    loop_design = parse_loop_design(data.get('design'))
    if loop_design is not None and reference == 'nominal' and any(loop_design.k1):
        raise OptionError(f'design.k1: reference_model nominal (the default) is the nominal '
                          f'vehicle (K1 = 0), got {list(loop_design.k1)}; set reference_model: '
                          "thesis for a K1 of the thesis's reference model")
    return ModelOptions(model=model, baseline=baseline, state_filter=state_filter,
                        loop_design=loop_design,
                        vehicle=parse_options('vehicle', data.get('vehicle'), VehicleParams),
                        cascade=parse_options('cascade', data.get('cascade'), CascadeGains),
                        land_detector=detector, reference_model=reference,
                        baseline_thrust_limits=baseline_thrust_limits, rotorpy=rotorpy)


def make_plant(options: ModelOptions, mass, disturbance_ned, x0_ned=(0.0, 0.0),
               substeps: int = 4, thrust_min_up: float = 0.0,
               thrust_max_up: float = float('inf'), effectiveness=None):
    """Plant of the scenario's model (the nonlinear one starts landed, ignoring x0)."""
    if options.model == 'nonlinear':
        return NonlinearVehicle(mass, disturbance_ned, options.vehicle, substeps=substeps,
                                effectiveness=effectiveness)
    if options.model == 'rotorpy':
        if effectiveness is not None:
            raise ValueError('thrust_effectiveness: not modelled with model: rotorpy (its '
                             "rotors' own thrust coefficient is the airframe's)")
        from .rotorpy_vehicle import RotorpyVehicle
        return RotorpyVehicle(mass, disturbance_ned, options.rotorpy)
    return VerticalPlant(mass, disturbance_ned, x0_ned=x0_ned, substeps=substeps,
                         thrust_min_up=thrust_min_up, thrust_max_up=thrust_max_up,
                         effectiveness=effectiveness)


def make_scenario_plant(options: ModelOptions, mass: Callable[[float], float],
                        disturbance_up: Callable[[float], float],
                        initial_altitude: float = 0.0, substeps: int = 4,
                        thrust_limits: Optional[Tuple[float, float]] = None,
                        effectiveness: Optional[Callable[[float], float]] = None
                        ) -> Union[VerticalPlant, NonlinearVehicle]:
    """
    Build the plant a scenario flies, as the simulator and the plant node build it.

    ``mass(t)`` (kg) and ``disturbance_up(t)`` (N, up: ENU, converted here) are
    the scenario's profiles; ``initial_altitude`` (m, up) and ``thrust_limits``
    ([min, max] total thrust, N, up; None: ``DEFAULT_THRUST_LIMITS``) are the
    linear model's.  The nonlinear vehicle starts landed at altitude 0 (any
    other ``initial_altitude`` is a ValueError, not ignored) and its rotors
    bound its thrust (``vehicle``), so ``thrust_limits`` do not apply to it.
    ``effectiveness(t)`` (the scenario's ``thrust_effectiveness``) scales the force the
    thrust makes.
    """
    if options.rotor_bounded and initial_altitude != 0.0:
        start = ('starts landed at altitude 0' if options.model == 'nonlinear' else
                 'starts landed at altitude 0 or, with rotorpy.start: hover, at the setpoint')
        raise ValueError(f'initial_altitude: {initial_altitude:g} m cannot be flown with '
                         f'model: {options.model}, whose vehicle {start}')
    thrust_min_up, thrust_max_up = thrust_limits or DEFAULT_THRUST_LIMITS
    return make_plant(options, mass, NedForce(disturbance_up),
                      x0_ned=(altitude_to_ned_z(initial_altitude), 0.0), substeps=substeps,
                      thrust_min_up=thrust_min_up, thrust_max_up=thrust_max_up,
                      effectiveness=effectiveness)


def plant_step(plant: Union[VerticalPlant, NonlinearVehicle], thrust_baseline_ned: float,
               thrust_adaptive_ned: float, dt: float) -> float:
    """
    Fly one sample interval: what the simulator and the plant node do per sample.

    The answers applied over the interval, u_b + u_a (N, NED), go through the
    plant's thrust limits (the nonlinear vehicle's: its rotors' range) and are
    held for dt (s) while the plant integrates (RK4 with substeps; the
    nonlinear vehicle with rotor lag, ground effect, drag and ground contact).
    Returns the total thrust (N, NED) applied over the interval: the command
    within the limits for the point mass; for the nonlinear vehicle the mean
    thrust its rotors delivered, which lags the command.  That is what the
    augmenter's observer is fed (``thrust/total``): fed the command instead, it
    would take the rotors' 30 ms lag for a mismatch and adapt against it (u_a
    chattering by +-20 N at hover in the thesis scenario).  ``plant.x`` is the
    state at the end.
    """
    thrust = plant.applied_thrust(thrust_baseline_ned, thrust_adaptive_ned)
    plant.step(thrust, dt)
    delivered = getattr(plant, 'delivered_thrust_up', None)
    return thrust if delivered is None else -delivered


def measure(plant, noise) -> np.ndarray:
    """
    Return the measured state [z, w] (NED) of this sample, as the simulator and the plant node.

    The plant's own sensors when it has them (``rotorpy.sensors.mocap``), else
    its true state, then the scenario's additive ``noise`` (core.plant.SensorNoise).
    """
    sensed = getattr(plant, 'sensed', None)
    reading = sensed() if sensed is not None else None
    return noise.measure(plant.x if reading is None else reading)


def baseline_limits(options: ModelOptions,
                    thrust_limits: Optional[Tuple[float, float]] = None,
                    loop_limits: Optional[Tuple[float, float]] = None
                    ) -> Tuple[Optional[float], Optional[float]]:
    """
    Thrust limits (N, up; None: unbounded) the baseline clamps u_b to, with anti-windup.

    The one rule, for ``simulate``, the batch and the baseline node:
    ``baseline_thrust_limits: unlimited`` (the thesis's baseline) gives (None,
    None); the nonlinear vehicle's baseline knows the rotors' range; else
    ``loop_limits`` when given (LoopConfig.baseline_thrust_limits, the node's
    ``thrust_min``/``thrust_max``), else the vehicle's: ``thrust_limits`` (a
    scenario's) or ``DEFAULT_THRUST_LIMITS``, what the plant clips to.
    """
    if options.baseline_thrust_limits == 'unlimited':
        return None, None
    if not options.rotor_bounded and loop_limits is not None:
        lo, hi = loop_limits
        return float(lo), float(hi)
    return vehicle_thrust_limits(options, thrust_limits)


def make_baseline(options: ModelOptions, design: Design, thrust_min_up: Optional[float],
                  thrust_max_up: Optional[float]):
    """Baseline of the scenario: the thesis's integral feedback or the cascade."""
    if options.baseline == 'cascade':
        return CascadeController(design, options.cascade, thrust_min_up, thrust_max_up)
    return BaselineController(design, thrust_min_up=thrust_min_up, thrust_max_up=thrust_max_up)


class SensorChain:
    """
    What the controllers see of the true state: measurement (noise), then the state filter.

    Without a filter the measurement is passed on.  With one, the altitude
    measurement and the accelerometer (delta velocity over the last sample plus
    its seeded noise) feed the filter and its estimate [z, w] is passed on.
    ``sense`` is the sensor half alone: what the plant node publishes for the
    estimator node, which runs the filter half (core.runtime.estimator).
    """

    def __init__(self, options: ModelOptions, dt: float, num_samples: int) -> None:
        """Chain for a run of num_samples samples dt (s) apart."""
        self.dt = float(dt)
        self.filter = (None if options.state_filter is None
                       else StateFilter(options.state_filter, self.dt))
        self.accel_noise = (None if options.state_filter is None
                            else accelerometer_noise(options.state_filter, num_samples))
        self._last_w: Optional[float] = None
        self._k = 0

    def sense(self, x_true_ned: np.ndarray,
              accelerometer_ned: Optional[float] = None) -> Optional[float]:
        """
        Return this sample's accelerometer reading (m/s^2, NED), or None without a filter.

        The modelled accelerometer: the true mean acceleration over the last
        sample (0 at the first) plus the sample's seeded noise; or
        ``accelerometer_ned``, the plant's own IMU (``rotorpy.sensors.imu``),
        when given.  Call once per sample, in order.
        """
        k = self._k
        self._k += 1
        if self.filter is None:
            return None
        w = float(x_true_ned[1])
        accel = 0.0 if self._last_w is None else (w - self._last_w) / self.dt
        self._last_w = w
        if accelerometer_ned is not None:
            return float(accelerometer_ned)
        if k >= len(self.accel_noise):
            # A flight longer than planned (a real-time plant past the scenario's end):
            # a longer draw of the same seed, whose first samples are the ones used so far.
            self.accel_noise = accelerometer_noise(self.filter.params,
                                                   max(2 * len(self.accel_noise), k + 1))
        return accel + self.accel_noise[k]

    def observe(self, x_true_ned: np.ndarray, measured_ned: np.ndarray,
                accelerometer_ned: Optional[float] = None) -> np.ndarray:
        """
        Return what the controllers see, [z, w] (NED), from the true and measured states.

        ``accelerometer_ned`` (m/s^2, NED), when given, is the plant's own IMU
        (``rotorpy.sensors.imu``) and replaces the modelled accelerometer.
        """
        if self.filter is None:
            self._k += 1            # sense's count of samples, without its call
            return measured_ned
        accel = self.sense(x_true_ned, accelerometer_ned)
        return self.filter.step(measured_ned[0], accel)


def make_land_detector(options: ModelOptions, design: Design) -> Optional[LandDetector]:
    """Return the land detector of the scenario, or None when it is off."""
    if options.land_detector is None:
        return None
    return LandDetector(design.nominal_mass, options.land_detector)
