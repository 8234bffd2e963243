"""
Flight scenarios: the YAML schema, parsed and validated in one place (ENU).

Schema (all SI, REP-103 ENU: altitude and forces positive up)::

    duration: 20.0            # s, > 0
    rate_hz: 250.0            # controller sample rate, > 0
    setpoint: [[0.0, 1.0]]    # [t s, altitude m] breakpoints
    mass: [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]           # [t s, kg], kg > 0
    disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]   # [t s, N, + up]
    adaptation: true          # optional, default true
    gamma: [g, z, w, u_b, 1]  # optional: diagonal of Gamma
    noise:                    # optional sensor noise (default none)
      altitude_std: 0.005     #   m, >= 0
      vertical_speed_std: 0.02  # m/s, >= 0
      seed: 0                 #   0 .. 2**31 - 1
    thrust_limits: [0.0, 1000.0]   # optional [min, max] total thrust (N, up)
    thrust_effectiveness: [[0.0, 1.0], [20.0, 0.8]]   # optional [t s, force made / modelled]
                              # (battery sag, a thrust curve's error; 0.05 .. 2; default 1)
    faults:                   # optional (default none)
      adaptive_delay: 0.008   #   s: u_a takes effect this long after its sample
      baseline_delay: 0.0     #   s: the same for u_b
      adaptive_drop: 0.1      #   0..1: share of u_a answers lost
      seed: 0                 #   seed of the drops
    model: linear             # optional, and vehicle, baseline, cascade, state_filter,
                              # land_detector, reference_model: see core.models

Profiles are breakpoints with linear interpolation, held constant before the
first and after the last.  Two breakpoints at the same time make a step: from
that time on the later value holds.

Missing sub-keys of ``noise`` and ``faults`` take the defaults above (0).
Without ``thrust_limits`` the simulator uses ``core.plant.DEFAULT_THRUST_LIMITS``,
the plant node its ``thrust_min``/``thrust_max`` parameters (same default);
without ``noise`` the plant node uses its noise parameters (default none).
How faults act (pairing, hold, timeout, delay, drop) is ``core.answers``.
"""

import bisect
import dataclasses
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from .models import MODEL_KEYS, ModelOptions, parse_model_options
from .options import check_mapping, OptionError
from .vehicle import MAX_THRUST_N
from .yamlload import read_yaml, YamlInputError

REQUIRED_KEYS = ('duration', 'rate_hz', 'setpoint', 'mass', 'disturbance')
OPTIONAL_KEYS = ('adaptation', 'gamma', 'noise', 'thrust_limits', 'faults',
                 'thrust_effectiveness') + MODEL_KEYS
EFFECTIVENESS_RANGE = (0.05, 2.0)
"""Accepted thrust effectiveness (force made / force modelled)."""
MAX_RATE_HZ = 10000.0
MAX_SEED = 2 ** 31 - 1
"""Largest seed (the plant node's noise_seed range)."""
MAX_DURATION_S = 1.0e8
"""Longest scenario and latest breakpoint time (s, about 3 years)."""
MIN_RATE_HZ = 1.0
"""Slowest controller rate accepted (Hz)."""
MAX_ALTITUDE_M = 1.0e4
"""Largest |setpoint| (m)."""
MASS_RANGE_KG = (1.0e-3, 1.0e4)
"""Vehicle mass range (kg): at 1e4 kg hover needs about the largest thrust, 1e5 N."""
MAX_GAMMA = 1.0e9
"""Largest diagonal entry of Gamma."""
MAX_NOISE_STD = 100.0
"""Largest sensor noise standard deviation (m, m/s)."""
MAX_DELAY_S = 10.0
"""Largest answer delay fault (s)."""
MAX_SCENARIO_SAMPLES = 10 ** 12
"""Most samples a scenario may have (about 127 years at 250 Hz): beyond, counts overflow."""


class ScenarioError(ValueError):
    """A scenario that does not follow the schema; the message names the key."""


class Profile:
    """Piecewise-linear breakpoint profile; callable on a time (s) or an array."""

    def __init__(self, times: Sequence[float], values: Sequence[float]) -> None:
        """Build from non-decreasing times and values of the same length."""
        self.times = np.asarray(times, dtype=float)
        self.values = np.asarray(values, dtype=float)
        self._times_list = self.times.tolist()
        self._values_list = self.values.tolist()

    def __call__(self, t: Union[float, np.ndarray]) -> Union[float, np.ndarray]:
        """Value at time t (s)."""
        if isinstance(t, float):
            # one float: the breakpoints as lists, no numpy call
            times, values = self._times_list, self._values_list
            idx = bisect.bisect_right(times, t) - 1
            if idx < 0:
                return values[0]
            if idx >= len(times) - 1:
                return values[-1]
            frac = (t - times[idx]) / (times[idx + 1] - times[idx])
            return values[idx] + frac * (values[idx + 1] - values[idx])
        t_arr = np.asarray(t, dtype=float)
        idx = np.searchsorted(self.times, t_arr, side='right') - 1
        last = len(self.times) - 1
        lo = np.clip(idx, 0, last)
        hi = np.clip(idx + 1, 0, last)
        t_lo, t_hi = self.times[lo], self.times[hi]
        v_lo, v_hi = self.values[lo], self.values[hi]
        span = np.where(t_hi > t_lo, t_hi - t_lo, 1.0)
        frac = np.where((idx >= 0) & (idx < last), np.clip((t_arr - t_lo) / span, 0.0, 1.0),
                        0.0)
        out = np.where(idx < 0, self.values[0], v_lo + frac * (v_hi - v_lo))
        return float(out) if np.ndim(out) == 0 else out

    def constant_over(self, t_first: float, t_last: float) -> Optional[float]:
        """
        Return the value if the profile holds still from t_first to t_last (s), else None.

        It is then exactly what the profile gives at every time in between.
        """
        times, values = self._times_list, self._values_list
        idx = bisect.bisect_right(times, t_first) - 1
        if idx != bisect.bisect_right(times, t_last) - 1:
            return None
        if idx < 0:
            return values[0]
        if idx >= len(times) - 1:
            return values[-1]
        return values[idx] if values[idx + 1] == values[idx] else None

    def constant_interval(self, t: float) -> Tuple[Optional[float], float, float]:
        """
        Return (value, lo, hi): the breakpoint segment [lo, hi) (s) that holds t (s).

        ``constant_over(t_first, t_last)`` is ``value`` for every t_first, t_last
        within [lo, hi), and None across its ends (value None: the profile moves there).
        """
        times, values = self._times_list, self._values_list
        idx = bisect.bisect_right(times, t) - 1
        if idx < 0:
            return values[0], -math.inf, times[0]
        if idx >= len(times) - 1:
            return values[-1], times[-1], math.inf
        return (values[idx] if values[idx + 1] == values[idx] else None,
                times[idx], times[idx + 1])

    def step_times(self) -> np.ndarray:
        """Return the times where the profile jumps (repeated time, new value)."""
        same = np.nonzero((np.diff(self.times) == 0.0) & (np.diff(self.values) != 0.0))[0]
        return self.times[same]

    def to_list(self) -> list:
        """Breakpoints as [[t, value], ...]."""
        return [[float(t), float(v)] for t, v in zip(self.times, self.values)]


@dataclass(frozen=True)
class Noise:
    """Additive white Gaussian sensor noise on the measured state (seeded)."""

    altitude_std: float = 0.0
    """Standard deviation of the measured altitude (m)."""
    vertical_speed_std: float = 0.0
    """Standard deviation of the measured vertical speed (m/s)."""
    seed: int = 0


@dataclass(frozen=True)
class Faults:
    """
    Faults of the answer path, applied by the plant (see ``core.answers``).

    A delay makes an answer take effect only that long (s of plant time)
    after the state sample it answers; ``adaptive_drop`` is the share of u_a
    answers lost (drawn per sample from ``seed``).
    """

    adaptive_delay: float = 0.0
    baseline_delay: float = 0.0
    adaptive_drop: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """Return True if any fault is set."""
        return bool(self.adaptive_delay or self.baseline_delay or self.adaptive_drop)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (ENU)."""

    duration: float
    rate_hz: float
    setpoint: Profile
    """Altitude setpoint (m, up)."""
    mass: Profile
    """True vehicle mass (kg)."""
    disturbance: Profile
    """External vertical force (N, up)."""
    adaptation: bool = True
    gamma: Optional[tuple] = None
    noise: Optional[Noise] = None
    """Sensor noise; None: not given (no noise offline, the plant node's parameters)."""
    thrust_limits: Optional[Tuple[float, float]] = None
    """Total thrust [min, max] (N, up); None: not given (``DEFAULT_THRUST_LIMITS``)."""
    faults: Faults = Faults()
    models: ModelOptions = ModelOptions()
    """Vehicle model, baseline and sensor chain (core.models)."""
    thrust_effectiveness: Optional[Profile] = None
    """Force the thrust makes / the force modelled, over time (battery sag); None: 1."""

    @property
    def sample_time(self) -> float:
        """Return the controller sample time (s)."""
        return 1.0 / self.rate_hz

    @property
    def num_samples(self) -> int:
        """Return the number of samples from t = 0 to t = duration inclusive."""
        return int(np.floor(self.duration * self.rate_hz + 1e-9)) + 1


def _number(key: str, value: Any, positive: bool = False,
            bounds: Tuple[float, float] = (-np.inf, np.inf)) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = (' (write exponents with a dot, 1.0e-9, or as a plain number)'
                if isinstance(value, str) and 'e' in value.lower() else '')
        raise ScenarioError(f'{key}: must be a number, got {value!r}{hint}')
    try:
        v = float(value)
    except OverflowError:
        raise ScenarioError(f'{key}: must be finite, got an integer of {len(str(value))} '
                            'digits') from None
    if not np.isfinite(v):
        raise ScenarioError(f'{key}: must be finite, got {value!r}')
    if positive and v <= 0.0:
        raise ScenarioError(f'{key}: must be positive, got {value!r}')
    lo, hi = bounds
    if not lo <= v <= hi:
        raise ScenarioError(f'{key}: must be within {lo:g} .. {hi:g}, got {value!r}')
    return v


def _seed(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ScenarioError(f'{key}: must be an integer 0..{MAX_SEED}, got {value!r}')
    return int(value)


def _section(key: str, value: Any, fields: dict) -> dict:
    """Check a mapping sub-section: known sub-keys only, each through its checker."""
    if value is None:       # an empty section is written {}
        raise ScenarioError(f'{key}: must be a mapping with keys {", ".join(fields)}, '
                            'got None')
    try:
        check_mapping(key, value, fields)
    except OptionError as exc:
        raise ScenarioError(str(exc)) from None
    return {name: check(f'{key}.{name}', value[name])
            for name, check in fields.items() if name in value}


def _non_negative(key: str, value: Any, upper: float = float('inf')) -> float:
    v = _number(key, value)
    if not 0.0 <= v <= upper:
        raise ScenarioError(f'{key}: must be within 0..{upper:g}, got {value!r}')
    return v


def _noise(value: Any) -> Noise:
    def std(key: str, v: Any) -> float:
        return _non_negative(key, v, MAX_NOISE_STD)

    return Noise(**_section('noise', value, {
        'altitude_std': std, 'vertical_speed_std': std, 'seed': _seed}))


def _faults(value: Any) -> Faults:
    def delay(key: str, v: Any) -> float:
        return _non_negative(key, v, MAX_DELAY_S)

    def share(key: str, v: Any) -> float:
        return _non_negative(key, v, 1.0)

    return Faults(**_section('faults', value, {
        'adaptive_delay': delay, 'baseline_delay': delay, 'adaptive_drop': share,
        'seed': _seed}))


def _thrust_limits(value: Any) -> Tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f'thrust_limits: must be [min, max] (N, up), got {value!r}')
    lo = _non_negative('thrust_limits[0] (min)', value[0], MAX_THRUST_N)
    hi = _non_negative('thrust_limits[1] (max)', value[1], MAX_THRUST_N)
    if not lo < hi:
        raise ScenarioError(f'thrust_limits: min must be below max, got {value!r}')
    return (lo, hi)


def _profile(key: str, value: Any, bounds: Tuple[float, float]) -> Profile:
    if not isinstance(value, list) or not value:
        raise ScenarioError(f'{key}: must be a non-empty list of [t, value] pairs, '
                            f'got {value!r}')
    times, values = [], []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 2:
            raise ScenarioError(f'{key}[{i}]: must be a [t, value] pair, got {row!r}')
        t = _number(f'{key}[{i}] time', row[0], bounds=(0.0, MAX_DURATION_S))
        v = _number(f'{key}[{i}] value', row[1], bounds=bounds)
        times.append(t)
        values.append(v)
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise ScenarioError(f'{key}: times must be sorted, but {times[i]} follows '
                                f'{times[i - 1]} at index {i}')
        if i >= 2 and times[i] == times[i - 1] == times[i - 2]:
            raise ScenarioError(f'{key}: at most two breakpoints may share a time '
                                f'(a step), got three at t = {times[i]}')
    return Profile(times, values)


def parse_scenario(data: Any) -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) into a Scenario."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f'scenario: must be a mapping of keys, got {type(data).__name__}')
    unknown = sorted(set(map(str, data)) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise ScenarioError(f'unknown key(s) {", ".join(unknown)}; allowed: '
                            f'{", ".join(REQUIRED_KEYS + OPTIONAL_KEYS)}')
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise ScenarioError(f'missing key(s) {", ".join(missing)}')
    duration = _number('duration', data['duration'], positive=True,
                       bounds=(0.0, MAX_DURATION_S))
    rate_hz = _number('rate_hz', data['rate_hz'], bounds=(MIN_RATE_HZ, MAX_RATE_HZ))
    if duration * rate_hz >= MAX_SCENARIO_SAMPLES:
        raise ScenarioError(f'duration: {duration:g} s at {rate_hz:g} Hz is '
                            f'{duration * rate_hz:.3g} samples, more than '
                            f'{MAX_SCENARIO_SAMPLES:.0e}')
    adaptation = data.get('adaptation', True)
    if not isinstance(adaptation, bool):
        raise ScenarioError(f'adaptation: must be true or false, got {adaptation!r}')
    gamma = data.get('gamma')
    if gamma is not None:
        if not isinstance(gamma, list) or len(gamma) != 5:
            raise ScenarioError(f'gamma: must be a list of 5 numbers (g, z, w, u_b, 1), '
                                f'got {gamma!r}')
        gamma = tuple(_number(f'gamma[{i}]', g, bounds=(0.0, MAX_GAMMA))
                      for i, g in enumerate(gamma))
    try:
        models = parse_model_options(data)
    except OptionError as exc:
        raise ScenarioError(str(exc)) from exc
    setpoint = _profile('setpoint', data['setpoint'], (-MAX_ALTITUDE_M, MAX_ALTITUDE_M))
    mass = _profile('mass', data['mass'], MASS_RANGE_KG)
    disturbance = _profile('disturbance', data['disturbance'], (-MAX_THRUST_N, MAX_THRUST_N))
    if models.rotorpy is not None:
        from .rotorpy_vehicle import for_scenario
        try:
            models = dataclasses.replace(models, rotorpy=for_scenario(
                models.rotorpy, rate_hz, setpoint(0.0), mass(0.0), disturbance(0.0)))
        except OptionError as exc:
            raise ScenarioError(str(exc)) from exc
    return Scenario(duration=duration, rate_hz=rate_hz, models=models,
                    setpoint=setpoint, mass=mass, disturbance=disturbance,
                    adaptation=adaptation, gamma=gamma,
                    noise=_noise(data['noise']) if 'noise' in data else None,
                    thrust_limits=(_thrust_limits(data['thrust_limits'])
                                   if 'thrust_limits' in data else None),
                    faults=_faults(data['faults']) if 'faults' in data else Faults(),
                    thrust_effectiveness=(_profile('thrust_effectiveness',
                                                   data['thrust_effectiveness'],
                                                   EFFECTIVENESS_RANGE)
                                          if 'thrust_effectiveness' in data else None))


def load_scenario(path: Union[str, Path]) -> Scenario:
    """Read and validate a scenario YAML file; ScenarioError on any problem."""
    path = Path(path)
    try:
        data = read_yaml(path)
    except YamlInputError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        return parse_scenario(data)
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
