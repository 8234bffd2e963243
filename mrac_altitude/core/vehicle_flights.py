"""
A design flown on the nonlinear vehicle scaled to its spec: peaks off and on (ENU, SI).

``fly_design`` flies ``VehicleDesign.scenario()`` (take-off to the flight
setpoint, a ramp to the heaviest stated mass at 5-7 s, the largest stated
disturbance pushing down from 10 s, both answers ``latency`` late) with
adaptation off and on, through ``core.simulation.simulate``, and returns the
peak altitude deviations after the ramp and after the push.  ``VEHICLE_SPECS``
are the four specs of docs/YOUR_VEHICLE.md (30 % mass ramp, a push of 20 % of
the weight).
"""

from dataclasses import dataclass

import numpy as np

from .design import GRAVITY
from .scenario import parse_scenario
from .simulation import simulate
from .vehicle_design import VehicleDesign


def _spec(mass: float, thrust_to_weight: float) -> dict:
    return {'nominal_mass': mass, 'mass_range': [0.9 * mass, 1.3 * mass],
            'thrust_to_weight': thrust_to_weight, 'max_disturbance': 0.2 * mass * GRAVITY,
            'rate_hz': 250.0, 'setpoint_range': [0.5, 20.0]}


VEHICLE_SPECS = {
    '0.03 kg, T/W 1.9': _spec(0.03, 1.9),
    '0.5 kg, T/W 2.5': _spec(0.5, 2.5),
    "thesis's 1.51 kg, T/W 5.4": _spec(1.51, 79.35 / (1.51 * GRAVITY)),
    '6 kg, T/W 1.8': _spec(6.0, 1.8),
}
"""Four vehicle specs (mass range 0.9 .. 1.3 m_nom, |d| <= 20 % of the weight, 250 Hz)."""

RAMP_WINDOW = (5.0, 10.0)
PUSH_WINDOW = (10.0, 16.0)


@dataclass(frozen=True)
class FlightPeaks:
    """Peak |altitude - setpoint| (m) after the ramp and after the push, off and on."""

    ramp_off: float
    ramp_on: float
    push_off: float
    push_on: float
    thrust_peak_on: float
    """Largest total thrust command u_b + u_a with adaptation on (N, up)."""
    diverged_off: bool
    diverged_on: bool


def _peaks(result, window) -> float:
    t = result.t
    inside = (t >= window[0]) & (t < window[1])
    return float(np.max(np.abs(result.x[inside, 0] - result.setpoint_z[inside])))


def fly_design(design: VehicleDesign, substeps: int = 4) -> FlightPeaks:
    """Fly the design's scenario with adaptation off and on; return the peaks."""
    from .simulation import LoopConfig
    scenario = parse_scenario(design.scenario())
    runs = {}
    for on in (False, True):
        flown = simulate(parse_scenario(dict(design.scenario(), adaptation=on)),
                         loop=LoopConfig(substeps=substeps))
        runs[on] = flown
    off, on = runs[False], runs[True]
    limit = 2.0 * design.flight_setpoint()

    def diverged(r) -> bool:
        return bool(not np.all(np.isfinite(r.x)) or np.max(np.abs(r.x[:, 0] - r.setpoint_z))
                    > limit)
    del scenario
    return FlightPeaks(ramp_off=_peaks(off, RAMP_WINDOW), ramp_on=_peaks(on, RAMP_WINDOW),
                       push_off=_peaks(off, PUSH_WINDOW), push_on=_peaks(on, PUSH_WINDOW),
                       thrust_peak_on=float(np.max(-(on.thrust_baseline + on.thrust_adaptive))),
                       diverged_off=diverged(off), diverged_on=diverged(on))
