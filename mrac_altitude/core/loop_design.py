"""
The scenario key ``design``: the design a scenario flies, and its robust law's bounds.

    design:                        # optional; without it the thesis's design
      nominal_mass: 0.5            # kg
      k1: [20.0, 7.0]              # N/m, N s/m (0, 0 with reference_model: nominal)
      baseline_poles: [-5.0, -10.0, -20.0]   # 1/s
      observer_gain: [40.0, -40.0, 1.0, 146.0]   # L row-major (default: the thesis's)
      mass_range: [0.35, 0.65]     # kg: the stated uncertainty of the robust law
      max_disturbance: 2.0         # N
      adaptive_thrust_limit: 6.0   # N, |u_a| <= this

``python -m mrac_altitude design`` writes it into the scenario it makes; the
values are those of the nodes' parameters of the same names.
"""

from dataclasses import dataclass, replace
import math
from typing import Any, Mapping, Optional, Tuple

from .adaptive_law import RobustConfig
from .design import (Design, DesignError, make_design, THESIS_BASELINE_POLES, THESIS_K1,
                     THESIS_NOMINAL_MASS, THESIS_OBSERVER_GAIN)
from .options import OptionError

LOOP_DESIGN_KEYS = ('nominal_mass', 'k1', 'baseline_poles', 'observer_gain', 'mass_range',
                    'max_disturbance', 'adaptive_thrust_limit')


@dataclass(frozen=True)
class LoopDesign:
    """A design and its robust-law bounds, as a scenario's ``design`` key states them (SI)."""

    nominal_mass: float = THESIS_NOMINAL_MASS
    k1: Tuple[float, float] = THESIS_K1
    baseline_poles: Tuple[float, float, float] = THESIS_BASELINE_POLES
    observer_gain: Tuple[float, float, float, float] = tuple(
        v for row in THESIS_OBSERVER_GAIN for v in row)
    mass_range: Optional[Tuple[float, float]] = None
    max_disturbance: float = RobustConfig.max_disturbance
    adaptive_thrust_limit: float = RobustConfig.adaptive_thrust_limit

    def design(self) -> Design:
        """Return the design it states (DesignError naming the failed check)."""
        gain = self.observer_gain
        return make_design(nominal_mass=self.nominal_mass, k1=self.k1,
                           observer_gain=[list(gain[0:2]), list(gain[2:4])],
                           baseline_poles=self.baseline_poles)

    def robust(self, base: RobustConfig = RobustConfig()) -> RobustConfig:
        """Return ``base`` with this design's mass range, disturbance and u_a limit."""
        return replace(base, mass_range=self.mass_range, max_disturbance=self.max_disturbance,
                       adaptive_thrust_limit=self.adaptive_thrust_limit)

    def to_dict(self) -> dict:
        """Scenario key ``design`` (YAML-ready)."""
        out = {'nominal_mass': float(self.nominal_mass),
               'k1': [float(v) for v in self.k1],
               'baseline_poles': [float(v) for v in self.baseline_poles],
               'observer_gain': [float(v) for v in self.observer_gain],
               'max_disturbance': float(self.max_disturbance),
               'adaptive_thrust_limit': float(self.adaptive_thrust_limit)}
        if self.mass_range is not None:
            out['mass_range'] = [float(v) for v in self.mass_range]
        return out


def _numbers(key: str, value: Any, count: int) -> Tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and count == 1:
        value = [value]
    if not isinstance(value, (list, tuple)) or len(value) != count or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise OptionError(f'design.{key}: must be {count} number(s), got {value!r}')
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise OptionError(f'design.{key}: must be finite, got {value!r}')
    return out


def parse_loop_design(data: Any) -> Optional[LoopDesign]:
    """Read the scenario key ``design`` (None: absent); OptionError names the key."""
    if data is None:
        return None
    if not isinstance(data, Mapping):
        raise OptionError(f'design: must be a mapping, got {data!r}')
    unknown = sorted(set(data) - set(LOOP_DESIGN_KEYS))
    if unknown:
        raise OptionError(f'design.{unknown[0]}: unknown key (known: '
                          f'{", ".join(LOOP_DESIGN_KEYS)})')
    counts = {'nominal_mass': 1, 'k1': 2, 'baseline_poles': 3, 'observer_gain': 4,
              'mass_range': 2, 'max_disturbance': 1, 'adaptive_thrust_limit': 1}
    values = {k: _numbers(k, v, counts[k]) for k, v in data.items()}
    for key in ('nominal_mass', 'max_disturbance', 'adaptive_thrust_limit'):
        if key in values:
            values[key] = values[key][0]
    if values.get('nominal_mass', 1.0) <= 0.0:
        raise OptionError(f"design.nominal_mass: must be > 0, got {data['nominal_mass']!r}")
    if values.get('max_disturbance', 0.0) < 0.0:
        raise OptionError('design.max_disturbance: must be >= 0')
    if values.get('adaptive_thrust_limit', 1.0) <= 0.0:
        raise OptionError('design.adaptive_thrust_limit: must be > 0')
    if 'mass_range' in values and not 0.0 < values['mass_range'][0] <= values['mass_range'][1]:
        raise OptionError(f"design.mass_range: must be 0 < min <= max, got {data['mass_range']!r}")
    loop = LoopDesign(**values)
    try:
        loop.design()
    except DesignError as exc:
        raise OptionError(f'design: {exc}') from None
    return loop
