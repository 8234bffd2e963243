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


def diverges_late(design: VehicleDesign, late: int, mass: float, adaptation: bool = True,
                  duration: float = 8.0) -> bool:
    """
    Whether the design's loop diverges with both answers ``late`` samples late (simulate).

    The linear vehicle (what core.margins linearises) of this mass hovering at the
    flight setpoint, nudged by a push of 1 % of the weight at 1 s; diverged: the
    deviation still growing in the last second beyond the first second's after it.
    """
    spec = design.spec
    h = design.flight_setpoint()
    push = 0.01 * mass * GRAVITY
    scenario = {'duration': duration, 'rate_hz': spec.rate_hz, 'setpoint': [[0.0, h]],
                'mass': [[0.0, mass]], 'disturbance': [[0.0, 0.0], [1.0, 0.0], [1.0, -push]],
                'thrust_limits': [0.0, 1.0e5], 'gamma': design.gamma_vector,
                'reference_model': design.reference_model, 'design': design.loop.to_dict(),
                'adaptation': adaptation, 'baseline_thrust_limits': 'unlimited'}
    if late:
        scenario['faults'] = {'adaptive_delay': late / spec.rate_hz,
                              'baseline_delay': late / spec.rate_hz}
    from .simulation import LoopConfig
    run = simulate(parse_scenario(scenario), loop=LoopConfig(initial_altitude=h))
    error = np.abs(run.x[:, 0] - run.setpoint_z)
    if not np.all(np.isfinite(error)):
        return True
    early = error[(run.t >= 1.0) & (run.t < 2.0)].max()
    late_peak = error[run.t >= duration - 1.0].max()
    return bool(late_peak > early)
