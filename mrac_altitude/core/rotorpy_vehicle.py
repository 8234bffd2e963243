"""
RotorPy's 6-DoF multirotor as the scenario's plant (``model: rotorpy``), NED outside.

RotorPy (``rotorpy`` 3.0.0, University of Pennsylvania) integrates a rigid
body with first-order motors, rotor drag, parasitic drag and ground contact.
This module flies it behind the interface of ``core.vehicle.NonlinearVehicle``
(``x``, ``applied_thrust``, ``step``, ``delivered_thrust_up``), so the
simulator, the plant node and the campaigns fly it through
``core.models.make_scenario_plant`` and ``plant_step`` unchanged::

    rotorpy:
      airframe: hummingbird      # hummingbird | crazyflie | crazyflie_brushless | px4_sih_quadx
      params: {tau_m: 0.01}      # overrides of RotorPy's airframe parameters (scalars)
      start: ground              # ground (landed, rotors idle) | hover (at the first
                                 # setpoint, rotors at the hover speed of the first mass)
      integrator: {method: rk4, steps: 1}   # rk4 (fixed steps per sample) or a
                                 # scipy solve_ivp method (RK45, RK23, DOP853) with rtol/atol
      wind: {constant: [vx, vy, vz]}        # or sinusoid / ladder / dryden, see WIND_MODELS
      sensors: {seed: 0, mocap: {...}, imu: {...}}   # see SENSOR_KEYS

How the package drives it:

- the collective thrust command goes through RotorPy's ``cmd_ctatt`` control
  abstraction with the attitude held level (quaternion [0, 0, 0, 1]); its
  attitude loop turns thrust and attitude into rotor speeds once per sample;
- the weight: RotorPy caches ``weight = [0, 0, -m g]`` in ``__init__``, so the
  subclass here sets ``mass`` and ``weight`` from the scenario's mass profile at
  every evaluation of the dynamics (each integrator stage, at its own time);
- the external vertical force: RotorPy has no force input, so the scenario's
  disturbance (N, up) is added to the same ``weight`` vector, the one force
  RotorPy adds to the rotors' in its translational dynamics; its ground
  reaction sees it too;
- the thrust the observer is told (``delivered_thrust_up``) is the mean over the
  interval of the rotors' thrust k_eta sum(omega^2) along the vertical: each
  rotor speed follows its held command exactly as RotorPy's first-order motor
  model does, omega(t) = c + (omega_0 - c) exp(-t / tau_m), so the mean of
  omega^2 is computed in closed form;
- RotorPy's world is z up (ENU-like); the conversion to the core's NED is
  ``core.frames`` in ``_ned_state`` and ``_force_up``, nowhere else.

Every random draw RotorPy makes (Dryden gusts, random ladders, sensor and motor
noise) calls numpy.random's global functions; here each vehicle keeps its own
generators, seeded from ``sensors.seed`` and the wind's ``seed``, and points
those functions at them only around RotorPy's calls, so a run repeats exactly
(offline and in the plant node) and the global generator never moves.

rotorpy is imported only here, and only when a scenario needs it.
"""

from contextlib import contextmanager
import dataclasses
from dataclasses import dataclass
import importlib
import math
import sys
import types
from typing import Any, Callable, Dict, Mapping, Optional, Tuple

import numpy as np

from .design import GRAVITY
from .frames import force_up_to_ned, ned_to_force_up, state_enu_to_ned
from .options import check_mapping, OptionError

Profile = Callable[[float], float]

AIRFRAMES = {'hummingbird': 'rotorpy.vehicles.hummingbird_params',
             'crazyflie': 'rotorpy.vehicles.crazyflie_params',
             'crazyflie_brushless': 'rotorpy.vehicles.crazyfliebrushless_params',
             'px4_sih_quadx': 'rotorpy.vehicles.px4_sihsim_quadx_params'}
"""Airframe name -> RotorPy module holding its ``quad_params``."""
STARTS = ('ground', 'hover')
SOLVE_IVP_METHODS = ('RK45', 'RK23', 'DOP853')
INTEGRATOR_METHODS = ('rk4',) + SOLVE_IVP_METHODS
MAX_STEPS = 100
"""Most fixed RK4 steps per sample."""
ROTORPY_KEYS = ('airframe', 'params', 'start', 'integrator', 'wind', 'sensors')
FIXED_PARAMS = ('num_rotors', 'rotor_pos', 'rotor_directions', 'mass')
"""Airframe parameters a scenario may not override (the geometry; the mass profile is
the scenario's ``mass``)."""
POSITIVE_PARAMS = ('Ixx', 'Iyy', 'Izz', 'k_eta', 'k_m', 'tau_m', 'rotor_speed_max')
NON_NEGATIVE_PARAMS = ('c_Dx', 'c_Dy', 'c_Dz', 'k_d', 'k_z', 'k_h', 'k_flap',
                       'rotor_speed_min', 'motor_noise_std', 'k_w', 'k_v', 'kp_att', 'kd_att')
MAX_PARAM = 1.0e6
MAX_WIND_SPEED = 50.0
"""Largest wind speed of any model (m/s, about a violent storm)."""
MAX_WIND_PERIOD = 1.0e4
MAX_SEED = 2 ** 31 - 1
WIND_MODELS = {
    'constant': 'constant: [vx, vy, vz] (m/s, ENU world)',
    'sinusoid': 'sinusoid: {amplitudes: [3] m/s, frequencies: [3] Hz, phase: [3] rad}',
    'ladder': 'ladder: {min: [3], max: [3] m/s, duration: [3] s, steps: [3], '
              'random: false, seed: 0}',
    'dryden': 'dryden: {mean: [3] m/s, sigma: [3] m/s, altitude: 2.0 m, seed: 0}',
}
"""Wind models (one per scenario) and their keys."""
MOCAP_KEYS = ('pos_noise_density', 'vel_noise_density', 'att_noise_density',
              'rate_noise_density')
IMU_KEYS = ('accel_noise_density', 'accel_random_walk', 'gyro_noise_density',
            'gyro_random_walk')
SENSOR_KEYS = ('seed', 'mocap', 'imu')
"""``sensors``: ``mocap`` (RotorPy's MotionCapture, noise densities per axis, units of
RotorPy: m/sqrt(Hz), m/s/sqrt(Hz), rad/sqrt(Hz), rad/s/sqrt(Hz)) makes the controllers see
its altitude and vertical speed instead of the true state; ``imu`` (RotorPy's Imu) feeds the
``state_filter``'s accelerometer with its vertical specific force, when there is one."""
MAX_NOISE_DENSITY = 10.0
RANDOM_FUNCTIONS = ('normal', 'uniform', 'choice')
"""numpy.random's functions RotorPy's wind, sensor and motor models draw from."""


@dataclass(frozen=True)
class RotorpyOptions:
    """The ``rotorpy`` section of a scenario, validated (hashable: nested tuples)."""

    airframe: str = 'hummingbird'
    params: Tuple[Tuple[str, float], ...] = ()
    start: str = 'ground'
    method: str = 'rk4'
    steps: int = 1
    rtol: float = 1.0e-6
    atol: float = 1.0e-9
    wind: Tuple[str, Tuple[Tuple[str, Any], ...]] = ('none', ())
    sensors: Tuple[Tuple[str, Any], ...] = ()
    thrust_min_up: float = 0.0
    """Lowest total thrust (N, up): every rotor at its lowest speed."""
    thrust_max_up: float = 0.0
    """Highest total thrust (N, up)."""
    sample_time: float = 0.004
    """The scenario's sample time (s): the Dryden model's and the sensors' step."""
    start_altitude: float = 0.0
    """``start: hover``: the altitude (m, up) it hovers at, the scenario's first setpoint."""

    def quad_params(self) -> dict:
        """Return RotorPy's parameter dictionary of the airframe, with the overrides."""
        base = importlib.import_module(AIRFRAMES[self.airframe]).quad_params
        return {**base, **dict(self.params)}

    @property
    def sensor_settings(self) -> Dict[str, Any]:
        """``sensors`` as a mapping (``seed``, ``mocap``, ``imu`` as mappings)."""
        return {k: (dict(v) if isinstance(v, tuple) else v) for k, v in self.sensors}

    def to_dict(self) -> dict:
        """Scenario keys that reproduce these options (YAML-ready)."""
        out: Dict[str, Any] = {'airframe': self.airframe, 'params': dict(self.params),
                               'start': self.start}
        out['integrator'] = ({'method': 'rk4', 'steps': self.steps} if self.method == 'rk4'
                             else {'method': self.method, 'rtol': self.rtol, 'atol': self.atol})
        if self.wind[0] != 'none':
            name, items = self.wind
            out['wind'] = {name: (list(items[0][1]) if name == 'constant'
                                  else {k: (list(v) if isinstance(v, tuple) else v)
                                        for k, v in items})}
        if self.sensors:
            out['sensors'] = {k: (dict(v) if isinstance(v, tuple) else v)
                              for k, v in self.sensors}
        return out


# --- parsing -------------------------------------------------------------------------

def _import_rotorpy() -> None:
    try:
        importlib.import_module('rotorpy.vehicles.multirotor')
    except ImportError as exc:
        raise OptionError(f'model: rotorpy needs the rotorpy package (pip install '
                          f'rotorpy==3.0.0; rosdep key python3-rotorpy-pip): {exc}') from None


def _number(key: str, value: Any, lo: float = -MAX_PARAM, hi: float = MAX_PARAM) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OptionError(f'{key}: must be a number, got {value!r}')
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise OptionError(f'{key}: must be within {lo:g} .. {hi:g}, got {value!r}')
    return v


def _vector(key: str, value: Any, lo: float, hi: float, size: int = 3) -> Tuple[float, ...]:
    if not isinstance(value, list) or len(value) != size:
        raise OptionError(f'{key}: must be a list of {size} numbers, got {value!r}')
    return tuple(_number(f'{key}[{i}]', v, lo, hi) for i, v in enumerate(value))


def _seed(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise OptionError(f'{key}: must be an integer 0..{MAX_SEED}, got {value!r}')
    return int(value)


def _params(airframe: str, value: Any) -> Tuple[Tuple[str, float], ...]:
    base = importlib.import_module(AIRFRAMES[airframe]).quad_params
    overrides = check_mapping('rotorpy.params', value, sorted(base))
    out = []
    for name in sorted(overrides):
        key = f'rotorpy.params.{name}'
        if name in FIXED_PARAMS:
            why = ("the scenario's mass profile is the mass" if name == 'mass'
                   else "the airframe's geometry cannot be overridden")
            raise OptionError(f'{key}: not settable ({why})')
        if not isinstance(base[name], (int, float)):
            raise OptionError(f'{key}: only scalar parameters can be overridden')
        lo = (0.0 if name in POSITIVE_PARAMS + NON_NEGATIVE_PARAMS else -MAX_PARAM)
        v = _number(key, overrides[name], lo)
        if name in POSITIVE_PARAMS and v <= 0.0:
            raise OptionError(f'{key}: must be positive, got {overrides[name]!r}')
        out.append((name, v))
    return tuple(out)


def _integrator(value: Any) -> Dict[str, Any]:
    data = check_mapping('rotorpy.integrator', value, ('method', 'steps', 'rtol', 'atol'))
    method = data.get('method', 'rk4')
    if method not in INTEGRATOR_METHODS:
        raise OptionError(f'rotorpy.integrator.method: must be one of '
                          f'{", ".join(INTEGRATOR_METHODS)}, got {method!r}')
    steps = data.get('steps', 1)
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
        raise OptionError(f'rotorpy.integrator.steps: must be an integer 1..{MAX_STEPS}, '
                          f'got {steps!r}')
    if method != 'rk4' and 'steps' in data:
        raise OptionError('rotorpy.integrator.steps: only with method rk4 (solve_ivp '
                          'chooses its own steps from rtol and atol)')
    if method == 'rk4' and ('rtol' in data or 'atol' in data):
        raise OptionError('rotorpy.integrator.rtol: only with a solve_ivp method '
                          f'({", ".join(SOLVE_IVP_METHODS)})')
    return {'method': method, 'steps': steps,
            'rtol': _number('rotorpy.integrator.rtol', data.get('rtol', 1.0e-6), 1e-13, 1.0),
            'atol': _number('rotorpy.integrator.atol', data.get('atol', 1.0e-9), 1e-15, 1.0)}


def _wind(value: Any) -> Tuple[str, Tuple[Tuple[str, Any], ...]]:
    if value is None:
        return ('none', ())
    data = check_mapping('rotorpy.wind', value, sorted(WIND_MODELS))
    if len(data) != 1:
        raise OptionError(f'rotorpy.wind: give exactly one model of '
                          f'{", ".join(WIND_MODELS)}, got {sorted(data)}')
    name = next(iter(data))
    spec = data[name]
    key = f'rotorpy.wind.{name}'
    speed = (-MAX_WIND_SPEED, MAX_WIND_SPEED)
    if name == 'constant':
        return (name, (('velocity', _vector(key, spec, *speed)),))
    if name == 'sinusoid':
        m = check_mapping(key, spec, ('amplitudes', 'frequencies', 'phase'))
        return (name, (('amplitudes', _vector(f'{key}.amplitudes', m.get('amplitudes', [1, 1, 1]),
                                              0.0, MAX_WIND_SPEED)),
                       ('frequencies', _vector(f'{key}.frequencies',
                                               m.get('frequencies', [1, 1, 1]), 0.0, 1.0e3)),
                       ('phase', _vector(f'{key}.phase', m.get('phase', [0, 0, 0]),
                                         -1.0e3, 1.0e3))))
    if name == 'ladder':
        m = check_mapping(key, spec, ('min', 'max', 'duration', 'steps', 'random', 'seed'))
        lo = _vector(f'{key}.min', m.get('min', [-1, -1, -1]), *speed)
        hi = _vector(f'{key}.max', m.get('max', [1, 1, 1]), *speed)
        if any(a > b for a, b in zip(lo, hi)):
            raise OptionError(f'{key}: min must not exceed max on any axis, got {lo}, {hi}')
        duration = _vector(f'{key}.duration', m.get('duration', [1, 1, 1]), 1e-3,
                           MAX_WIND_PERIOD)
        steps = m.get('steps', [5, 5, 5])
        if not (isinstance(steps, list) and len(steps) == 3 and all(
                isinstance(s, int) and not isinstance(s, bool) and 1 <= s <= 1000
                for s in steps)):
            raise OptionError(f'{key}.steps: must be 3 integers 1..1000, got {steps!r}')
        random_flag = m.get('random', False)
        if not isinstance(random_flag, bool):
            raise OptionError(f'{key}.random: must be true or false, got {random_flag!r}')
        return (name, (('min', lo), ('max', hi), ('duration', duration),
                       ('steps', tuple(steps)), ('random', random_flag),
                       ('seed', _seed(f'{key}.seed', m.get('seed', 0)))))
    m = check_mapping(key, spec, ('mean', 'sigma', 'altitude', 'seed'))
    return (name, (('mean', _vector(f'{key}.mean', m.get('mean', [0, 0, 0]), *speed)),
                   ('sigma', _vector(f'{key}.sigma', m.get('sigma', [1, 1, 1]), 0.0,
                                     MAX_WIND_SPEED)),
                   ('altitude', _number(f'{key}.altitude', m.get('altitude', 2.0), 0.1, 1.0e4)),
                   ('seed', _seed(f'{key}.seed', m.get('seed', 0)))))


def _sensors(value: Any) -> Tuple[Tuple[str, Any], ...]:
    data = check_mapping('rotorpy.sensors', value, SENSOR_KEYS)
    out = [('seed', _seed('rotorpy.sensors.seed', data.get('seed', 0)))] if data else []
    for name, keys in (('imu', IMU_KEYS), ('mocap', MOCAP_KEYS)):
        if name in data:
            m = check_mapping(f'rotorpy.sensors.{name}', data[name] or {}, keys)
            out.append((name, tuple(
                (k, _number(f'rotorpy.sensors.{name}.{k}', m[k], 0.0, MAX_NOISE_DENSITY))
                for k in keys if k in m)))
    return tuple(out)


def parse_rotorpy(value: Any, model: str) -> Optional[RotorpyOptions]:
    """
    Read the ``rotorpy`` key of a scenario; OptionError names the key.

    None unless ``model: rotorpy``; the key with another model is refused.
    Imports rotorpy (the airframe's parameters) and builds its vehicle once, so
    parameters RotorPy refuses are refused here, at validation.
    """
    if model != 'rotorpy':
        if value is not None:
            raise OptionError(f'rotorpy: only with model: rotorpy, got model: {model}')
        return None
    _import_rotorpy()
    data = check_mapping('rotorpy', value, ROTORPY_KEYS)
    airframe = data.get('airframe', 'hummingbird')
    if airframe not in AIRFRAMES:
        raise OptionError(f'rotorpy.airframe: must be one of {", ".join(AIRFRAMES)}, '
                          f'got {airframe!r}')
    start = data.get('start', 'ground')
    if start not in STARTS:
        raise OptionError(f'rotorpy.start: must be one of {", ".join(STARTS)}, got {start!r}')
    integrator = _integrator(data.get('integrator'))
    options = RotorpyOptions(airframe=airframe, params=_params(airframe, data.get('params')),
                             start=start, wind=_wind(data.get('wind')),
                             sensors=_sensors(data.get('sensors')), **integrator)
    qp = options.quad_params()
    if qp['rotor_speed_min'] >= qp['rotor_speed_max']:
        raise OptionError(f'rotorpy.params.rotor_speed_min: {qp["rotor_speed_min"]:g} must be '
                          f'below rotor_speed_max ({qp["rotor_speed_max"]:g})')
    if options.wind[0] == 'dryden':
        _dryden_class()
    try:
        _multirotor(qp, _initial_state(qp, 0.0, qp['rotor_speed_min']), options)
    except Exception as exc:  # noqa: B902 - whatever RotorPy raises is a refusal
        raise OptionError(f'rotorpy.params: RotorPy refuses the parameters: {exc}') from None
    n, k = qp['num_rotors'], qp['k_eta']
    return dataclasses.replace(options, thrust_min_up=n * k * qp['rotor_speed_min'] ** 2,
                               thrust_max_up=n * k * qp['rotor_speed_max'] ** 2)


def hover_rotor_speed(options: RotorpyOptions, mass: float, force_up: float = 0.0) -> float:
    """Rotor speed (rad/s) at which the airframe hovers with a mass (kg) and a force (N, up)."""
    qp = options.quad_params()
    return math.sqrt(max(mass * GRAVITY - force_up, 0.0) / (qp['num_rotors'] * qp['k_eta']))


def for_scenario(options: RotorpyOptions, rate_hz: float, first_setpoint: float,
                 first_mass: float, first_force_up: float = 0.0) -> RotorpyOptions:
    """Return the options told the scenario's rate and start; OptionError if it cannot hover."""
    check_start(options, first_mass, first_force_up)
    if options.start == 'hover' and first_setpoint <= 0.0:
        raise OptionError(f'rotorpy.start: hover needs a first setpoint above the ground, '
                          f'got {first_setpoint:g} m')
    return dataclasses.replace(options, sample_time=1.0 / rate_hz, start_altitude=(
        float(first_setpoint) if options.start == 'hover' else 0.0))


def check_start(options: RotorpyOptions, mass0: float, force_up: float = 0.0) -> None:
    """Raise OptionError if ``start: hover`` needs a rotor speed outside the rotors' range."""
    if options.start != 'hover':
        return
    qp = options.quad_params()
    omega = hover_rotor_speed(options, mass0, force_up)
    if not qp['rotor_speed_min'] <= omega <= qp['rotor_speed_max']:
        raise OptionError(f'rotorpy.start: hover at {mass0:g} kg needs {omega:.0f} rad/s, '
                          f'outside the rotors\' {qp["rotor_speed_min"]:g} .. '
                          f'{qp["rotor_speed_max"]:g} rad/s')


# --- RotorPy objects -----------------------------------------------------------------

def _initial_state(qp: Mapping, altitude: float, rotor_speed: float) -> dict:
    return {'x': np.array([0.0, 0.0, float(altitude)]), 'v': np.zeros(3),
            'q': np.array([0.0, 0.0, 0.0, 1.0]), 'w': np.zeros(3), 'wind': np.zeros(3),
            'rotor_speeds': np.full(int(qp['num_rotors']), float(rotor_speed))}


_VEHICLE_CLASS = None


def _vehicle_class():
    """Return RotorPy's Multirotor with a time-varying weight and external force (once)."""
    global _VEHICLE_CLASS
    if _VEHICLE_CLASS is not None:
        return _VEHICLE_CLASS
    from rotorpy.vehicles.multirotor import Multirotor

    class ScenarioMultirotor(Multirotor):
        """Multirotor whose weight vector carries the scenario's mass and external force."""

        external: Callable[[float], Tuple[float, float]] = staticmethod(
            lambda t: (1.0, 0.0))
        """t (s from the step's start) -> (mass kg, external vertical force N up)."""
        fixed_steps: int = 0
        """>0: that many RK4 steps per step() instead of solve_ivp."""

        def _s_dot_fn(self, t, s, cmd_rotor_speeds):
            mass, force_up = self.external(t)
            self.mass = mass
            self.weight = np.array([0.0, 0.0, force_up - mass * GRAVITY])
            return super()._s_dot_fn(t, s, cmd_rotor_speeds)

        def step(self, state, control, t_step):
            if not self.fixed_steps:
                return super().step(state, control, t_step)
            cmd = np.clip(self.get_cmd_motor_speeds(state, control), self.rotor_speed_min,
                          self.rotor_speed_max)
            return self.step_rotor_command(state, cmd, t_step)

        def step_rotor_command(self, state, cmd, t_step):
            """Multirotor.step with fixed RK4 steps, for rotor commands already clipped."""
            s = Multirotor._pack_state(state)
            h = t_step / self.fixed_steps
            f = self._s_dot_fn
            for i in range(self.fixed_steps):
                t = i * h
                k1 = f(t, s, cmd)
                k2 = f(t + 0.5 * h, s + 0.5 * h * k1, cmd)
                k3 = f(t + 0.5 * h, s + 0.5 * h * k2, cmd)
                k4 = f(t + h, s + h * k3, cmd)
                s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            # RotorPy's own post-step (Multirotor.step); it draws motor noise only when
            # there is some, so a noiseless vehicle draws nothing.
            state = Multirotor._unpack_state(s)
            state['q'] = state['q'] / np.linalg.norm(state['q'])
            if self._enable_ground and self._on_ground(state):
                state = self._handle_vehicle_on_ground(state)
            if self.motor_noise:
                state['rotor_speeds'] += np.random.normal(scale=np.abs(self.motor_noise),
                                                          size=(self.num_rotors,))
            state['rotor_speeds'] = np.clip(state['rotor_speeds'], self.rotor_speed_min,
                                            self.rotor_speed_max)
            return state

    _VEHICLE_CLASS = ScenarioMultirotor
    return ScenarioMultirotor


def _multirotor(qp: Mapping, state: dict, options: RotorpyOptions):
    cls = _vehicle_class()
    kwargs = (None if options.method == 'rk4' else
              {'method': options.method, 'rtol': options.rtol, 'atol': options.atol})
    vehicle = cls(dict(qp), initial_state=state, control_abstraction='cmd_ctatt', aero=True,
                  enable_ground=True, integrator_kwargs=kwargs)
    vehicle.fixed_steps = options.steps if options.method == 'rk4' else 0
    return vehicle


def _dryden_class():
    """Return RotorPy's DrydenWind (rotorpy 3.0.0 imports torch for its batched model only)."""
    try:
        return importlib.import_module('rotorpy.wind.dryden_utils').DrydenWind
    except ImportError:
        pass
    # torch is imported at the top of dryden_utils but used only by the batched classes:
    # import it with an empty stand-in, then take the stand-in away again.
    stand_in = types.ModuleType('torch')
    sys.modules['torch'] = stand_in
    try:
        return importlib.import_module('rotorpy.wind.dryden_utils').DrydenWind
    except Exception as exc:  # noqa: B902 - any failure means the model is unavailable
        raise OptionError("rotorpy.wind.dryden: RotorPy's Dryden model cannot be "
                          f'loaded: {exc}') from None
    finally:
        if sys.modules.get('torch') is stand_in:
            del sys.modules['torch']


def _wind_model(options: RotorpyOptions, dt: float):
    """Return the scenario's wind: an object with RotorPy's ``update(t, position)``."""
    name, items = options.wind
    spec = dict(items)
    if name == 'none':
        return None
    winds = importlib.import_module('rotorpy.wind.default_winds')
    if name == 'constant':
        return winds.ConstantWind(*spec['velocity'])
    if name == 'sinusoid':
        return winds.SinusoidWind(np.array(spec['amplitudes']), np.array(spec['frequencies']),
                                  np.array(spec['phase']))
    if name == 'ladder':
        return winds.LadderWind(np.array(spec['min']), np.array(spec['max']),
                                np.array(spec['duration']), np.array(spec['steps']),
                                spec['random'])
    dryden = _dryden_class()(*spec['mean'], *spec['sigma'], spec['altitude'])

    class Gust:

        def update(self, t, position):
            return dryden.getWind(dt)

    return Gust()


class RotorpyVehicle:
    """
    RotorPy's multirotor stepped per sample, with NonlinearVehicle's interface (NED).

    ``mass(t)`` (kg) and ``disturbance_ned(t)`` (N, NED) are the scenario's
    profiles; ``x`` is [z, w] (NED) of the centre of mass; ``state`` RotorPy's
    full state (its world frame, z up).
    """

    def __init__(self, mass: Profile, disturbance_ned: Profile, options: RotorpyOptions,
                 t0: float = 0.0) -> None:
        """Vehicle on the ground (or hovering, ``options.start``) at time t0 (s)."""
        self.options = options
        self.mass = mass
        self.disturbance_ned = disturbance_ned
        self.t = float(t0)
        self.dt = float(options.sample_time)
        start_altitude = options.start_altitude
        qp = options.quad_params()
        self.params = qp
        self.k_eta = float(qp['k_eta'])
        self.tau_m = float(qp['tau_m'])
        self.thrust_min_up = options.thrust_min_up
        self.thrust_max_up = options.thrust_max_up
        if options.start == 'hover':
            mass0, force0 = float(mass(self.t)), self._force_up(disturbance_ned(self.t))
            check_start(options, mass0, force0)
            state = _initial_state(qp, start_altitude,
                                   hover_rotor_speed(options, mass0, force0))
        else:
            state = _initial_state(qp, 0.0, qp['rotor_speed_min'])
        self.vehicle = _multirotor(qp, state, options)
        self.state = state
        sensors = options.sensor_settings
        self._rng = np.random.RandomState(sensors.get('seed', 0))
        self._wind_rng = np.random.RandomState(dict(options.wind[1]).get('seed', 0))
        self._draws = bool(self.params.get('motor_noise_std', 0.0)) or options.method != 'rk4'
        """Whether a step draws random numbers (RotorPy's motor noise)."""
        self.wind = _wind_model(options, self.dt)
        self.mocap = self.imu = None
        if 'mocap' in sensors:
            from rotorpy.sensors.external_mocap import MotionCapture
            noise = {'pos_noise_density': 0.0005, 'vel_noise_density': 0.005,
                     'att_noise_density': 0.0005, 'rate_noise_density': 0.0005}
            noise.update(sensors['mocap'])
            params = {k: np.full(3, v) for k, v in noise.items()}
            params.update(vel_artifact_max=5.0, vel_artifact_prob=0.0, rate_artifact_max=1.0,
                          rate_artifact_prob=0.0)
            self.mocap = MotionCapture(1.0 / self.dt, params, with_artifacts=False)
        if 'imu' in sensors:
            from rotorpy.sensors.imu import Imu
            noise = {'accel_noise_density': 0.038 ** 2, 'accel_random_walk': 0.0,
                     'gyro_noise_density': 0.01 ** 2, 'gyro_random_walk': 0.0}
            noise.update(sensors['imu'])
            self.imu = Imu(accelerometer_params={
                'initial_bias': np.zeros(3), 'noise_density': np.full(3, noise[
                    'accel_noise_density']), 'random_walk': np.full(3, noise[
                        'accel_random_walk'])},
                gyroscope_params={'initial_bias': np.zeros(3), 'noise_density': np.full(
                    3, noise['gyro_noise_density']), 'random_walk': np.full(
                        3, noise['gyro_random_walk'])},
                sampling_rate=1.0 / self.dt, gravity_vector=np.array([0.0, 0.0, -GRAVITY]))
        self._control = {'cmd_thrust': 0.0, 'cmd_q': np.array([0.0, 0.0, 0.0, 1.0])}
        self._update_wind()
        self.x = self._ned_state()
        self.delivered_thrust_up = self.thrust_up()

    # --- the one conversion between RotorPy's world (z up) and the core's NED ----------
    def _ned_state(self) -> np.ndarray:
        return state_enu_to_ned(float(self.state['x'][2]), float(self.state['v'][2]))

    @staticmethod
    def _force_up(force_ned: float) -> float:
        return float(ned_to_force_up(force_ned))

    @contextmanager
    def _own_random(self, wind: bool = False):
        """Let numpy.random's functions RotorPy calls draw from this vehicle's generator."""
        generator = self._wind_rng if wind else self._rng
        module = np.random
        outside = {name: getattr(module, name) for name in RANDOM_FUNCTIONS}
        for name in RANDOM_FUNCTIONS:
            setattr(module, name, getattr(generator, name))
        try:
            yield
        finally:
            for name, function in outside.items():
                setattr(module, name, function)

    def _update_wind(self) -> None:
        if self.wind is None:
            return
        with self._own_random(wind=True):
            self.state['wind'] = np.asarray(self.wind.update(self.t, self.state['x']), float)

    # --- NonlinearVehicle's interface --------------------------------------------------
    def applied_thrust(self, thrust_baseline_ned: float, thrust_adaptive_ned: float) -> float:
        """Total NED thrust command u_b + u_a within the rotors' range."""
        return float(np.clip(thrust_baseline_ned + thrust_adaptive_ned,
                             -self.thrust_max_up, -self.thrust_min_up))

    @property
    def rotor_speed(self) -> float:
        """Mean rotor speed (rad/s)."""
        return float(np.mean(self.state['rotor_speeds']))

    def _vertical_share(self) -> float:
        q = self.state['q']
        return float(1.0 - 2.0 * (q[0] ** 2 + q[1] ** 2))

    def thrust_up(self) -> float:
        """Vertical component (N, up) of the rotors' thrust now."""
        return self.k_eta * float(np.sum(self.state['rotor_speeds'] ** 2)) * self._vertical_share()

    def step(self, thrust_ned: float, dt: float) -> np.ndarray:
        """
        Command a total NED thrust for dt (s), attitude level; return the new [z, w].

        ``delivered_thrust_up`` is then the mean vertical thrust (N, up) the rotors
        made over the interval (they lag the command by RotorPy's ``tau_m``).
        """
        t0 = self.t
        mass, disturbance = self.mass, self.disturbance_ned

        def external(t: float) -> Tuple[float, float]:
            return float(mass(t0 + t)), self._force_up(disturbance(t0 + t))

        vehicle = self.vehicle
        vehicle.external = external
        self._control['cmd_thrust'] = self._force_up(thrust_ned)
        state = self.state
        share = self._vertical_share()
        cmd = np.clip(vehicle.get_cmd_motor_speeds(state, self._control),
                      vehicle.rotor_speed_min, vehicle.rotor_speed_max)
        omega0 = state['rotor_speeds']
        if self._draws:
            with self._own_random():
                self.state = (vehicle.step_rotor_command(state, cmd, dt) if vehicle.fixed_steps
                              else vehicle.step(state, self._control, dt))
        else:
            self.state = vehicle.step_rotor_command(state, cmd, dt)
        # Mean of omega^2 over the interval for omega(t) = c + (omega0 - c) exp(-t / tau).
        a = dt / self.tau_m
        lag = omega0 - cmd
        mean_sq = (cmd ** 2 + 2.0 * cmd * lag * (-math.expm1(-a)) / a
                   + lag ** 2 * (-math.expm1(-2.0 * a)) / (2.0 * a))
        self.delivered_thrust_up = self.k_eta * float(np.sum(mean_sq)) * share
        self.t = t0 + dt
        self._update_wind()
        self.x = self._ned_state()
        return self.x

    # --- sensors ---------------------------------------------------------------------
    def sensed(self) -> Optional[np.ndarray]:
        """[z, w] (NED) the motion capture measures now (noisy); None without a mocap."""
        if self.mocap is None:
            return None
        with self._own_random():
            m = self.mocap.measurement(self.state, with_noise=True, with_artifacts=False)
        return state_enu_to_ned(float(m['x'][2]), float(m['v'][2]))

    def accelerometer_ned(self) -> Optional[float]:
        """Vertical acceleration (m/s^2, NED) from the IMU now (noisy); None without one."""
        if self.imu is None:
            return None
        vehicle = self.vehicle
        t0 = self.t
        vehicle.external = lambda t: (float(self.mass(t0 + t)),
                                      self._force_up(self.disturbance_ned(t0 + t)))
        state_dot = vehicle.statedot(self.state, self._control, self.dt)
        with self._own_random():
            reading = self.imu.measurement(self.state, state_dot, with_noise=True)
        q = self.state['q']
        from scipy.spatial.transform import Rotation
        world = Rotation.from_quat(q).as_matrix() @ reading['accel']
        return float(force_up_to_ned(world[2] - GRAVITY))
