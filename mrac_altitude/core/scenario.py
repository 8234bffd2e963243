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

Profiles are breakpoints with linear interpolation, held constant before the
first and after the last.  Two breakpoints at the same time make a step: from
that time on the later value holds.
"""

import bisect
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import yaml

REQUIRED_KEYS = ('duration', 'rate_hz', 'setpoint', 'mass', 'disturbance')
OPTIONAL_KEYS = ('adaptation', 'gamma')
MAX_RATE_HZ = 10000.0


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
            return self._scalar(t)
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

    def _scalar(self, t: float) -> float:
        times, values = self._times_list, self._values_list
        idx = bisect.bisect_right(times, t) - 1
        if idx < 0:
            return values[0]
        if idx >= len(times) - 1:
            return values[-1]
        frac = (t - times[idx]) / (times[idx + 1] - times[idx])
        return values[idx] + frac * (values[idx + 1] - values[idx])

    def step_times(self) -> np.ndarray:
        """Return the times where the profile jumps (repeated time, new value)."""
        same = np.nonzero((np.diff(self.times) == 0.0) & (np.diff(self.values) != 0.0))[0]
        return self.times[same]

    def to_list(self) -> list:
        """Breakpoints as [[t, value], ...]."""
        return [[float(t), float(v)] for t, v in zip(self.times, self.values)]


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

    @property
    def sample_time(self) -> float:
        """Return the controller sample time (s)."""
        return 1.0 / self.rate_hz

    @property
    def num_samples(self) -> int:
        """Return the number of samples from t = 0 to t = duration inclusive."""
        return int(np.floor(self.duration * self.rate_hz + 1e-9)) + 1


def _number(key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{key}: must be a number, got {value!r}')
    v = float(value)
    if not np.isfinite(v):
        raise ScenarioError(f'{key}: must be finite, got {value!r}')
    if positive and v <= 0.0:
        raise ScenarioError(f'{key}: must be positive, got {value!r}')
    return v


def _profile(key: str, value: Any, positive: bool = False) -> Profile:
    if not isinstance(value, list) or not value:
        raise ScenarioError(f'{key}: must be a non-empty list of [t, value] pairs, '
                            f'got {value!r}')
    times, values = [], []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 2:
            raise ScenarioError(f'{key}[{i}]: must be a [t, value] pair, got {row!r}')
        t = _number(f'{key}[{i}] time', row[0])
        if t < 0.0:
            raise ScenarioError(f'{key}[{i}]: time must be >= 0, got {t}')
        v = _number(f'{key}[{i}] value', row[1], positive=positive)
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
    duration = _number('duration', data['duration'], positive=True)
    rate_hz = _number('rate_hz', data['rate_hz'], positive=True)
    if rate_hz > MAX_RATE_HZ:
        raise ScenarioError(f'rate_hz: must be at most {MAX_RATE_HZ:g}, got {rate_hz:g}')
    adaptation = data.get('adaptation', True)
    if not isinstance(adaptation, bool):
        raise ScenarioError(f'adaptation: must be true or false, got {adaptation!r}')
    gamma = data.get('gamma')
    if gamma is not None:
        if not isinstance(gamma, list) or len(gamma) != 5:
            raise ScenarioError(f'gamma: must be a list of 5 numbers (g, z, w, u_b, 1), '
                                f'got {gamma!r}')
        gamma = tuple(_number(f'gamma[{i}]', g) for i, g in enumerate(gamma))
        if any(g < 0.0 for g in gamma):
            raise ScenarioError(f'gamma: values must be >= 0, got {list(gamma)}')
    return Scenario(duration=duration, rate_hz=rate_hz,
                    setpoint=_profile('setpoint', data['setpoint']),
                    mass=_profile('mass', data['mass'], positive=True),
                    disturbance=_profile('disturbance', data['disturbance']),
                    adaptation=adaptation, gamma=gamma)


def load_scenario(path: Union[str, Path]) -> Scenario:
    """Read and validate a scenario YAML file; ScenarioError on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ScenarioError(f'{path}: cannot be read: {exc.strerror or exc}') from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{path}: not valid YAML: {exc}') from exc
    try:
        return parse_scenario(data)
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from exc
