"""
From a vehicle's numbers to a complete, checked MRAC-OBA design (``design`` tool), ENU.

The vehicle spec (YAML; SI, thrust and forces positive up)::

    nominal_mass: 0.5            # kg
    mass_range: [0.45, 0.7]      # kg, must contain nominal_mass
    thrust_range: [0.1, 12.3]    # N, total; or thrust_to_weight: 2.5 (max / (m_nom g))
    max_disturbance: 1.0         # N, largest external force either way
    rate_hz: 250.0               # controller rate
    latency: 0.004               # s, expected answer latency (0: none)
    noise: {altitude_std: 0.005, vertical_speed_std: 0.02}   # m, m/s (optional)
    setpoint_range: [0.5, 20.0]  # m, the altitudes to fly (optional, default [1, 1])
    thrust_noise_budget: 2.0     # N, largest predicted hover thrust std (optional)
    reference_model: auto        # auto (default) | thesis | nominal
    rotor_count: 4               # for the scenario's nonlinear vehicle (optional)
    rotor_time_constant: 0.03    # s, rotor lag of that vehicle (optional)
    thrust_curve: {factor: 0.3}  # PX4 THR_MDL_FAC; max_thrust default thrust_range's max
    baseline_poles: [-5, -10, -20]   # 1/s (optional, the thesis's)

The design (``design_vehicle``), each choice with its reason in the report:

* reference model: the thesis's Ar scaled to the vehicle (K1 = m_nom [40, 14],
  so Ar = [[0, 1], [-40, -14]] as the thesis's) when its equilibrium thrust
  k1_z h stays within the thrust range at every setpoint, else the nominal
  model (K1 = 0, the augmenter fed u_b + m_nom g: hover thrust at any altitude);
* observer: the thesis's printed L (its poles depend only on Ar); baseline: the
  thesis's poles (-5, -10, -20) placed on the reference model, so Kt scales
  with the mass; checked on the nominal vehicle at the rate (core.checks);
* Gamma: the thesis's adaptation per sample at hover (``scaled_default_gamma``:
  the package default 1.7e4 I scaled by (m_nom / 1.51)^2 and by the hover
  regressor's size), lowered along a grid
  until the delay margin is at least the baseline alone's
  minus one and above the stated latency (smallest over the stated masses
  against the baseline alone's smallest), and the predicted hover thrust noise
  within the budget;
* the robust law's bounds from the stated uncertainty: mass range, |d| <=
  max_disturbance, |u_a| <= 1.25 times the u_a that box needs, the thrust range.

For the thesis's vehicle spec (1.51 kg, 0.7 .. 2 m_nom, 0 .. 1000 N, 60 N, 1 m)
it gives the thesis's design exactly (K1, L, P, Kt).
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, List, Mapping, Optional, Tuple, Union

import numpy as np

from .adaptive_law import RobustConfig
from .augmenter import effective_margin
from .checks import (check_loop, needed_adaptive_thrust, reference_equilibrium_thrust,
                     usable_setpoints)
from .design import Design, DesignError, GRAVITY, THESIS_BASELINE_POLES, THESIS_NOMINAL_MASS
from .loop_design import LoopDesign
from .margins import delay_margin
from .models import augmenter_robust, reference_input_offset
from .plant import SensorNoise, VerticalPlant
from .stack import ControllerStack
from .thrust_curve import ThrustCurve
from .vehicle import VehicleParams
from .yamlload import read_yaml, YamlInputError

THESIS_ACCELERATION_K1 = (40.0, 14.0)
"""The thesis's Ar as accelerations: K1 / m_nom (1/s^2, 1/s)."""
DEFAULT_GAMMA_VALUE = 1.7e4
"""The package's default Gamma entry at the thesis's 1.51 kg (docs/METHOD.md)."""
GAMMA_STEPS = (1.0, 0.6, 0.3, 0.1, 0.03, 0.01)
"""Factors on the scaled default Gamma tried, largest first."""
GAMMA_RULE = 'smallest against smallest'
"""
How Gamma's delay margin is compared over the stated masses: the smallest with adaptation
against the baseline alone's smallest minus one, not mass by mass.  Mass by mass, the
thesis's spec (1.51 kg, 1.057 .. 3.02 kg) gets Gamma 170 (0.01 x 1.7e4): at 3.02 kg the
baseline alone's margin is 10 samples and every larger Gamma's 7-9, and at 170 the
adaptation is too slow to take the mass ramp (peak 87 mm against the baseline alone's
4.9 mm; 0.56 mm at 1.7e4).  Smallest against smallest keeps 1.7e4 (7 >= 8 - 1).
"""
LATENCY_RESERVE = 1
"""Samples of delay margin kept beyond the stated latency: the margin is computed on the
linear vehicle, without the rotors' lag (at 100 Hz, 2 samples late and a margin of 2, the
nonlinear vehicle with a 30 ms lag oscillates, with adaptation and without)."""
ADAPTIVE_LIMIT_FACTOR = 1.25
"""|u_a| limit as a multiple of the largest u_a the stated uncertainty needs."""
NOISE_BUDGET_FACTOR = 3.0
"""Default thrust-noise budget: this times the baseline alone's predicted hover thrust std."""
ROTOR_SPEED_MAX = 1150.0
"""Highest rotor speed of the scenario's vehicle (rad/s; core.vehicle's default)."""
SPEC_KEYS = ('nominal_mass', 'mass_range', 'thrust_range', 'thrust_to_weight',
             'max_disturbance', 'rate_hz', 'latency', 'noise', 'setpoint_range',
             'thrust_noise_budget', 'reference_model', 'rotor_count', 'baseline_poles',
             'rotor_time_constant', 'thrust_curve')
REFERENCE_CHOICES = ('auto', 'thesis', 'nominal')


class SpecError(ValueError):
    """A vehicle spec that cannot be designed for; the message names the key (one line)."""


@dataclass(frozen=True)
class VehicleSpec:
    """A vehicle's numbers (SI, ENU), as the spec states them."""

    nominal_mass: float
    mass_range: Tuple[float, float]
    thrust_range: Tuple[float, float]
    max_disturbance: float
    rate_hz: float
    latency: float = 0.0
    noise: Tuple[float, float] = (0.0, 0.0)
    setpoint_range: Tuple[float, float] = (1.0, 1.0)
    thrust_noise_budget: Optional[float] = None
    reference_model: str = 'auto'
    rotor_count: int = 4
    baseline_poles: Tuple[float, float, float] = THESIS_BASELINE_POLES
    rotor_time_constant: float = 0.03
    """First-order lag (s) of the rotors' thrust, for the scenario's nonlinear vehicle."""
    thrust_curve: Optional[ThrustCurve] = None
    """Normalised command <-> N (core.thrust_curve), when the spec gives one."""

    @property
    def latency_samples(self) -> int:
        """Return the expected answer latency in whole samples (rounded up)."""
        return int(math.ceil(self.latency * self.rate_hz - 1e-9))


def _number(key: str, value: Any, low: float = -math.inf, above: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f'{key}: must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v):
        raise SpecError(f'{key}: must be finite, got {value!r}')
    if v < low or (above and v == low):
        raise SpecError(f"{key}: must be {'>' if above else '>='} {low:g}, got {value!r}")
    return v


def _pair(key: str, value: Any, low: float = -math.inf) -> Tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise SpecError(f'{key}: must be [min, max], got {value!r}')
    lo, hi = (_number(f'{key}[{i}]', v, low) for i, v in enumerate(value))
    if lo > hi:
        raise SpecError(f'{key}: min must not exceed max, got {value!r}')
    return lo, hi


def parse_vehicle_spec(data: Any) -> VehicleSpec:
    """Validate a spec mapping into a VehicleSpec; SpecError names the key."""
    if not isinstance(data, Mapping):
        raise SpecError(f'spec: must be a mapping of keys, got {type(data).__name__}')
    unknown = sorted(set(map(str, data)) - set(SPEC_KEYS))
    if unknown:
        raise SpecError(f'{unknown[0]}: unknown key (known: {", ".join(SPEC_KEYS)})')
    for key in ('nominal_mass', 'mass_range', 'max_disturbance', 'rate_hz'):
        if key not in data:
            raise SpecError(f'{key}: missing')
    mass = _number('nominal_mass', data['nominal_mass'], 0.0, above=True)
    masses = _pair('mass_range', data['mass_range'], 1e-6)
    if not masses[0] <= mass <= masses[1]:
        raise SpecError(f'mass_range: {list(masses)} kg does not contain the nominal mass '
                        f'{mass:g} kg')
    if ('thrust_range' in data) == ('thrust_to_weight' in data):
        raise SpecError('thrust_range: give either thrust_range or thrust_to_weight')
    if 'thrust_range' in data:
        thrust = _pair('thrust_range', data['thrust_range'], 0.0)
    else:
        ratio = _number('thrust_to_weight', data['thrust_to_weight'], 0.0, above=True)
        top = ratio * mass * GRAVITY
        thrust = ((100.0 / ROTOR_SPEED_MAX) ** 2 * top, top)
    disturbance = _number('max_disturbance', data['max_disturbance'], 0.0)
    rate = _number('rate_hz', data['rate_hz'], 1.0)
    weight = mass * GRAVITY
    key = 'thrust_range' if 'thrust_range' in data else 'thrust_to_weight'
    if thrust[1] <= weight:
        raise SpecError(f'{key}: the largest thrust {thrust[1]:.4g} N is not above the weight '
                        f'{weight:.4g} N of the nominal {mass:g} kg')
    heaviest = masses[1] * GRAVITY + disturbance
    if thrust[1] < heaviest:
        raise SpecError(f'{key}: the largest thrust {thrust[1]:.4g} N cannot hold the heaviest '
                        f'{masses[1]:g} kg against a {disturbance:g} N push ({heaviest:.4g} N)')
    if thrust[0] >= masses[0] * GRAVITY:
        raise SpecError(f'{key}: the smallest thrust {thrust[0]:.4g} N does not let the '
                        f'lightest {masses[0]:g} kg descend (weight '
                        f'{masses[0] * GRAVITY:.4g} N)')
    noise = data.get('noise') or {}
    if not isinstance(noise, Mapping) or set(noise) - {'altitude_std', 'vertical_speed_std'}:
        raise SpecError(f'noise: must be {{altitude_std, vertical_speed_std}}, got {noise!r}')
    noise_values = tuple(_number(f'noise.{k}', noise.get(k, 0.0), 0.0)
                         for k in ('altitude_std', 'vertical_speed_std'))
    reference = data.get('reference_model', 'auto')
    if reference not in REFERENCE_CHOICES:
        raise SpecError(f'reference_model: must be one of {", ".join(REFERENCE_CHOICES)}, '
                        f'got {reference!r}')
    rotors = data.get('rotor_count', 4)
    if isinstance(rotors, bool) or not isinstance(rotors, int) or not 1 <= rotors <= 16:
        raise SpecError(f'rotor_count: must be an integer 1 .. 16, got {rotors!r}')
    poles = data.get('baseline_poles', list(THESIS_BASELINE_POLES))
    if not isinstance(poles, (list, tuple)) or len(poles) != 3:
        raise SpecError(f'baseline_poles: must be 3 negative numbers, got {poles!r}')
    poles = tuple(_number(f'baseline_poles[{i}]', p) for i, p in enumerate(poles))
    if any(p >= 0.0 for p in poles):
        raise SpecError(f'baseline_poles: must be negative, got {list(poles)}')
    budget = data.get('thrust_noise_budget')
    curve = data.get('thrust_curve')
    if curve is not None:
        if not isinstance(curve, Mapping) or set(curve) - {'factor', 'max_thrust'}:
            raise SpecError(f'thrust_curve: must be {{factor, max_thrust}}, got {curve!r}')
        try:
            curve = ThrustCurve(_number('thrust_curve.max_thrust',
                                        curve.get('max_thrust', thrust[1]), 0.0, above=True),
                                _number('thrust_curve.factor', curve.get('factor', 0.0), 0.0))
        except ValueError as exc:
            raise SpecError(f'thrust_curve.factor: {exc}') from None
    return VehicleSpec(
        thrust_curve=curve,
        nominal_mass=mass, mass_range=masses, thrust_range=thrust, max_disturbance=disturbance,
        rate_hz=rate, latency=_number('latency', data.get('latency', 0.0), 0.0),
        noise=noise_values,
        setpoint_range=_pair('setpoint_range', data.get('setpoint_range', [1.0, 1.0])),
        thrust_noise_budget=None if budget is None else _number('thrust_noise_budget', budget,
                                                                0.0, above=True),
        reference_model=reference, rotor_count=rotors, baseline_poles=poles,
        rotor_time_constant=_number('rotor_time_constant', data.get('rotor_time_constant', 0.03),
                                    1e-6))


def load_vehicle_spec(path: Union[str, Path]) -> VehicleSpec:
    """Read and validate a spec file; SpecError (one line) for any problem."""
    try:
        return parse_vehicle_spec(read_yaml(path))
    except YamlInputError as exc:
        raise SpecError(str(exc)) from None


@dataclass
class Margins:
    """Delay margins (samples) at one mass, with and without adaptation."""

    mass: float
    adaptive: int
    baseline: int


@dataclass
class VehicleDesign:
    """The design ``design_vehicle`` computed for a spec, with every choice and its reason."""

    spec: VehicleSpec
    reference_model: str
    loop: LoopDesign
    design: Design
    gamma: float
    robust: RobustConfig
    """Robust law in the vehicle's frame (thrust limits N up; the stack shifts them)."""
    margins: List[Margins] = field(default_factory=list)
    thrust_noise: Tuple[float, float] = (0.0, 0.0)
    """Predicted hover thrust std (N): adaptation on, baseline alone."""
    choices: List[Tuple[str, str]] = field(default_factory=list)

    @property
    def gamma_vector(self) -> List[float]:
        """Diagonal of Gamma."""
        return [float(self.gamma)] * 5

    def setpoints(self) -> Tuple[float, float]:
        """Altitudes (m) the reference model's thrust allows within the thrust range."""
        return usable_setpoints(self.design, self.reference_model, self.spec.thrust_range)

    def stack(self, adaptation: bool = True, **kwargs) -> ControllerStack:
        """Return a ControllerStack flying this design (checked at the spec's rate)."""
        return ControllerStack(self.design, self.reference_model, self.gamma_vector,
                               self.spec.thrust_range, self.robust, adaptation=adaptation,
                               rate_hz=self.spec.rate_hz, setpoints=self.spec.setpoint_range,
                               thrust_curve=self.spec.thrust_curve, **kwargs)

    def vehicle_params(self) -> VehicleParams:
        """Nonlinear vehicle (core.vehicle) scaled to the spec: rotors, thrust range, size."""
        s = self.spec
        k = s.thrust_range[1] / (s.rotor_count * ROTOR_SPEED_MAX ** 2)
        scale = math.sqrt(s.nominal_mass / THESIS_NOMINAL_MASS)
        return VehicleParams(rotor_count=s.rotor_count, thrust_coefficient=k,
                             rotor_speed_min=ROTOR_SPEED_MAX * math.sqrt(
                                 s.thrust_range[0] / s.thrust_range[1]),
                             rotor_speed_max=ROTOR_SPEED_MAX, rotor_radius=0.127 * scale,
                             rotor_time_constant=s.rotor_time_constant,
                             rotor_height=0.10 * scale, drag_coefficient=0.06 * scale ** 2)

    def parameters(self, scenario_path: Optional[str] = None) -> dict:
        """Return the plant, baseline and augmenter nodes' parameter file as a mapping."""
        s = self.spec
        lo, hi = (float(v) for v in s.thrust_range)
        k1 = [float(v) for v in self.design.k1]
        plant = {'rate_hz': float(s.rate_hz), 'mass': float(s.nominal_mass),
                 'thrust_min': lo, 'thrust_max': hi,
                 'altitude_noise_std': float(s.noise[0]),
                 'vertical_speed_noise_std': float(s.noise[1])}
        if scenario_path is not None:
            plant['scenario'] = scenario_path
        baseline = {'controller': 'thesis', 'nominal_mass': float(s.nominal_mass), 'k1': k1,
                    'baseline_design': 'poles', 'poles': [float(p) for p in s.baseline_poles],
                    'setpoint': float(self.flight_setpoint()), 'thrust_limits_enabled': True,
                    'thrust_min': lo, 'thrust_max': hi}
        augmenter = {'gamma': self.gamma_vector, 'nominal_mass': float(s.nominal_mass),
                     'reference_model': self.reference_model, 'k1': k1,
                     'observer_design': 'gain',
                     'observer_gain': [float(v) for v in np.ravel(self.design.L)],
                     'thrust_min': lo, 'thrust_max': hi,
                     'mass_range': [float(v) for v in s.mass_range],
                     'max_disturbance': float(s.max_disturbance),
                     'adaptive_thrust_limit': float(self.robust.adaptive_thrust_limit),
                     'land_detector.enabled': True}
        if s.thrust_curve is not None:
            augmenter.update({'publish_command': True,
                              'thrust_curve_max': float(s.thrust_curve.max_thrust),
                              'thrust_curve_factor': float(s.thrust_curve.factor)})
        return {'/**/plant': {'ros__parameters': plant},
                '/**/baseline': {'ros__parameters': baseline},
                '/**/augmenter': {'ros__parameters': augmenter}}

    def flight_setpoint(self) -> float:
        """Altitude (m) the scenario flies: 1 m within the setpoint range, else its nearest end."""
        return result_setpoint(self.spec)

    def scenario(self) -> dict:
        """
        Return a scenario for ``simulate``: the nonlinear vehicle scaled to the spec.

        It flies this design: climb to the flight setpoint, a ramp to the heaviest mass
        at 5-7 s, the largest
        disturbance pushing down from 10 s, both answers ``latency`` late.
        """
        s = self.spec
        from .options import options_to_dict
        out = {'duration': 16.0, 'rate_hz': float(s.rate_hz),
               'setpoint': [[0.0, self.flight_setpoint()]],
               'mass': [[0.0, s.nominal_mass], [5.0, s.nominal_mass], [7.0, s.mass_range[1]]],
               'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -float(s.max_disturbance)]],
               'gamma': self.gamma_vector, 'model': 'nonlinear',
               'vehicle': options_to_dict(self.vehicle_params()),
               'reference_model': self.reference_model, 'design': self.loop.to_dict()}
        if any(s.noise):
            out['noise'] = {'altitude_std': float(s.noise[0]),
                            'vertical_speed_std': float(s.noise[1]), 'seed': 0}
        if s.latency > 0.0:
            out['faults'] = {'adaptive_delay': float(s.latency),
                             'baseline_delay': float(s.latency)}
        return out

    def report(self) -> str:
        """Return the design report: matrices, margins, setpoints, thrust noise, choices."""
        s = self.spec
        lo, hi = self.setpoints()
        lines = [f'Vehicle design: {s.nominal_mass:g} kg (mass {s.mass_range[0]:g} .. '
                 f'{s.mass_range[1]:g} kg), thrust {s.thrust_range[0]:.4g} .. '
                 f'{s.thrust_range[1]:.4g} N, |d| <= {s.max_disturbance:g} N, '
                 f'{s.rate_hz:g} Hz, latency {s.latency:g} s ({s.latency_samples} samples)',
                 '', self.design.report(), '',
                 f'reference model: {self.reference_model}',
                 f'setpoints the thrust range allows: {lo:.4g} .. {hi:.4g} m '
                 f'(requested {s.setpoint_range[0]:g} .. {s.setpoint_range[1]:g} m)',
                 f'Gamma = {self.gamma:.4g} I',
                 f'robust law: mass {s.mass_range[0]:g} .. {s.mass_range[1]:g} kg, '
                 f'|d| <= {s.max_disturbance:g} N, |u_a| <= '
                 f'{self.robust.adaptive_thrust_limit:.4g} N, W_max = '
                 f'{self.robust.weight_bound(self.design):.4g}',
                 f'delay margin at {s.rate_hz:g} Hz (samples, both answers late; stated '
                 f'latency {s.latency_samples}):']
        for m in self.margins:
            lines.append(f'  mass {m.mass:.4g} kg: with adaptation {m.adaptive}, '
                         f'baseline alone {m.baseline}')
        lines.append(f'predicted hover thrust noise (std): {self.thrust_noise[0]:.4g} N with '
                     f'adaptation, {self.thrust_noise[1]:.4g} N baseline alone')
        curve = s.thrust_curve
        if curve is not None:
            hover = s.nominal_mass * GRAVITY
            lines.append(f'thrust curve: T = {curve.max_thrust:.4g} N ((1 - {curve.factor:g}) u '
                         f'+ {curve.factor:g} u^2); hover {hover:.4g} N at u = '
                         f'{curve.command(hover):.4f}, heaviest {s.mass_range[1]:g} kg at u = '
                         f'{curve.command(s.mass_range[1] * GRAVITY):.4f}')
        lines.append('choices:')
        lines.extend(f'  {what}: {why}' for what, why in self.choices)
        return '\n'.join(lines)


def predicted_thrust_noise(design: Design, reference_model: str, gamma: float,
                           robust: RobustConfig, spec: VehicleSpec, adaptation: bool,
                           duration: float = 4.0) -> float:
    """Hover thrust std (N) from the spec's sensor noise: the linear vehicle, last half."""
    if not any(spec.noise):
        return 0.0
    stack = ControllerStack(design, reference_model, [gamma] * 5, spec.thrust_range, robust,
                            adaptation=adaptation)
    h = min(max(1.0, spec.setpoint_range[0]), spec.setpoint_range[1])
    dt = 1.0 / spec.rate_hz
    plant = VerticalPlant(lambda t: spec.nominal_mass, lambda t: 0.0, x0_ned=(-h, 0.0),
                          thrust_min_up=spec.thrust_range[0], thrust_max_up=spec.thrust_range[1])
    noise = SensorNoise(spec.noise[0], spec.noise[1], 0)
    n = int(round(duration * spec.rate_hz))
    thrust = np.empty(n)
    applied = None
    for k in range(n):
        y = noise.measure(plant.x.copy())
        out = stack.step(-y[0], -y[1], h, dt, applied)
        u = plant.applied_thrust(-out.thrust, 0.0)
        plant.step(u, dt)
        applied = thrust[k] = -u
    return float(np.std(thrust[n // 2:]))


def result_setpoint(spec: VehicleSpec) -> float:
    """Altitude (m) flown and designed at: 1 m within the setpoint range, else its nearest end."""
    lo, hi = spec.setpoint_range
    return float(min(max(1.0, lo), hi))


def hover_regressor_norm2(design: Design, reference_model: str, altitude: float) -> float:
    """|f*|^2 of the regressor [g, z, w, u_b, 1] at rest at ``altitude`` (m), augmenter frame."""
    offset = reference_input_offset(reference_model, design)
    u_b = float(reference_equilibrium_thrust(design, reference_model, altitude)) - offset
    return GRAVITY ** 2 + altitude ** 2 + 1.0 + u_b ** 2


def scaled_default_gamma(design: Design, reference_model: str, mass: float,
                         altitude: float) -> float:
    """
    Gamma entry giving this vehicle the thesis's adaptation per sample at hover.

    The law moves u_a / m by Gamma |f*|^2 (e^T P Bo) per sample, P Bo ~ 1 / m: the
    package default 1.7e4 at the thesis's 1.51 kg and 1 m (|f*|^2 = 3746, u_b = 60.4 N)
    scaled by (m / 1.51)^2 and by the ratio of |f*|^2 (the nominal model's u_b entry is
    0 at hover, so it needs about 38 times more).
    """
    thesis = LoopDesign(k1=_scaled_k1(THESIS_NOMINAL_MASS)).design()
    reference = hover_regressor_norm2(thesis, 'thesis', 1.0)
    return (DEFAULT_GAMMA_VALUE * (mass / THESIS_NOMINAL_MASS) ** 2 * reference
            / hover_regressor_norm2(design, reference_model, altitude))


def _choose_reference(spec: VehicleSpec) -> Tuple[str, str]:
    thesis = LoopDesign(nominal_mass=spec.nominal_mass,
                        k1=_scaled_k1(spec.nominal_mass)).design()
    lo, hi = usable_setpoints(thesis, 'thesis', spec.thrust_range)
    fits = lo <= spec.setpoint_range[0] and spec.setpoint_range[1] <= hi
    if spec.reference_model != 'auto':
        return spec.reference_model, 'stated in the spec'
    if fits:
        return 'thesis', (f"the thesis's Ar fits: its thrust k1_z h stays within the thrust "
                          f'range for {lo:.3g} .. {hi:.3g} m, which holds the setpoint range')
    return 'nominal', (f"the thesis's Ar holds only {lo:.3g} .. {hi:.3g} m within the thrust "
                       f'range, not the setpoint range {spec.setpoint_range[0]:g} .. '
                       f'{spec.setpoint_range[1]:g} m; the nominal model asks the hover thrust '
                       'at any altitude')


def _scaled_k1(mass: float) -> Tuple[float, float]:
    return tuple(round(mass * a, 10) for a in THESIS_ACCELERATION_K1)


def _margins(design: Design, gamma: float, robust: RobustConfig, spec: VehicleSpec
             ) -> List[Margins]:
    masses = sorted({spec.mass_range[0], spec.nominal_mass, spec.mass_range[1]})
    g = np.full(5, gamma)
    return [Margins(m, delay_margin(design, spec.rate_hz, g, robust, mass=m).samples,
                    delay_margin(design, spec.rate_hz, g, robust, mass=m,
                                 adaptation=False).samples) for m in masses]


def _margins_text(design: Design, spec: VehicleSpec) -> str:
    robust = augmenter_robust(0.0, RobustConfig(), spec.thrust_range)
    return ', '.join(f'{m.baseline} at {m.mass:.4g} kg' for m in _margins(design, 0.0, robust,
                                                                          spec))


def design_vehicle(spec: VehicleSpec) -> VehicleDesign:
    """Compute and check the design for a spec; SpecError naming the key it cannot meet."""
    reference, why_reference = _choose_reference(spec)
    k1 = (0.0, 0.0) if reference == 'nominal' else _scaled_k1(spec.nominal_mass)
    design_probe = LoopDesign(nominal_mass=spec.nominal_mass, k1=k1,
                              baseline_poles=spec.baseline_poles)
    try:
        design = design_probe.design()
    except DesignError as exc:
        raise SpecError(f'baseline_poles: {exc}') from None
    offset = reference_input_offset(reference, design)
    needed = needed_adaptive_thrust(design, reference, spec.setpoint_range, spec.mass_range,
                                    spec.max_disturbance, spec.thrust_range)
    limit = float(f'{max(ADAPTIVE_LIMIT_FACTOR * needed, 1e-3):.3g}')
    loop = LoopDesign(nominal_mass=spec.nominal_mass, k1=k1, baseline_poles=spec.baseline_poles,
                      observer_gain=tuple(float(v) for v in np.ravel(design.L)),
                      mass_range=spec.mass_range, max_disturbance=spec.max_disturbance,
                      adaptive_thrust_limit=limit)
    robust = loop.robust()
    try:
        check_loop(design, spec.rate_hz, reference, spec.setpoint_range, spec.thrust_range,
                   augmenter_robust(offset, robust, spec.thrust_range))
    except DesignError as exc:
        key = ('rate_hz' if 'Hz' in str(exc) else
               'setpoint_range' if 'reference-model thrust' in str(exc) else 'mass_range')
        raise SpecError(f'{key}: {exc}') from None
    # core.margins linearises the loop without the input offset (u_b = k1_z z at hover):
    # the same deviations, with the limits where the vehicle's are.
    robust_frame = augmenter_robust(0.0, robust, spec.thrust_range)
    base_gamma = scaled_default_gamma(design, reference, spec.nominal_mass, result_setpoint(spec))
    base_noise = predicted_thrust_noise(design, reference, base_gamma, robust, spec, False)
    budget = (spec.thrust_noise_budget if spec.thrust_noise_budget is not None
              else NOISE_BUDGET_FACTOR * base_noise)
    chosen = None
    for factor in GAMMA_STEPS:
        gamma = float(f'{base_gamma * factor:.4g}')
        margins = _margins(design, gamma, robust_frame, spec)
        # Smallest against smallest, not mass by mass: see GAMMA_RULE.
        need = max(min(m.baseline for m in margins) - 1,
                   spec.latency_samples + LATENCY_RESERVE)
        if min(m.adaptive for m in margins) < need:
            continue
        noise = predicted_thrust_noise(design, reference, gamma, robust, spec, True)
        if noise <= budget or budget == 0.0:
            chosen = (gamma, factor, margins, noise)
            break
    if chosen is None:
        raise SpecError(f'latency: no Gamma down to {GAMMA_STEPS[-1]:g} x the scaled default '
                        "keeps the delay margin at the baseline alone's smallest minus one "
                        f'and above the stated {spec.latency_samples} samples (+ '
                        f'{LATENCY_RESERVE})'
                        + (f', with the thrust noise within {budget:.3g} N' if budget else '')
                        + '; '
                        f"the baseline alone's margin is {_margins_text(design, spec)}")
    gamma, factor, margins, noise = chosen
    choices = [
        ('reference model', f'{reference}: {why_reference}'),
        ('K1', f'{list(k1)} N/m, N s/m: '
         + ('0, the nominal vehicle' if reference == 'nominal'
            else "m_nom [40, 14], the thesis's Ar")),
        ('observer L', f"the thesis's printed L, poles {np.round(design.observer_poles, 2)} "
                       '1/s (they depend on Ar only); within the rate (|pole| dt <= 10)'),
        ('baseline', f'poles {list(spec.baseline_poles)} 1/s placed on the reference model: Kt '
                     f'= {np.round(design.Kt, 4).tolist()}; the baseline alone flies the '
                     f'nominal vehicle at {spec.rate_hz:g} Hz (checked)'),
        ('Gamma', f"{gamma:.4g} I = {factor:g} x {base_gamma:.4g}, the thesis's adaptation per "
                  'sample at hover (scaled_default_gamma): the largest of the '
                  f'grid {list(GAMMA_STEPS)} x that whose smallest delay margin over the '
                  "stated masses is at least the baseline alone's smallest minus one and "
                  f'the latency + {LATENCY_RESERVE}, and hover thrust noise {noise:.3g} N <= '
                  f'{budget:.3g} N' + (" (the spec's budget)" if spec.thrust_noise_budget
                                       is not None else " (3 x the baseline alone's)")),
        ('adaptive_thrust_limit', f'{limit:g} N = 1.25 x the {needed:.4g} N of u_a the mass '
                                  'range and the disturbance need at the setpoints'),
        ('projection', f'W_max = {robust.weight_bound(design):.4g}: 1.25 x max |W*| over the '
                       'stated mass range and disturbance'),
        ('thrust limits', f'{spec.thrust_range[0]:.4g} .. {spec.thrust_range[1]:.4g} N: the '
                          "spec's; u_b clamped with anti-windup, u_b + u_a within them + "
                          f'{effective_margin(robust, spec.thrust_range):.3g} N'),
    ]
    return VehicleDesign(spec=spec, reference_model=reference, loop=loop, design=design,
                         gamma=gamma, robust=robust, margins=margins,
                         thrust_noise=(noise, base_noise), choices=choices)
