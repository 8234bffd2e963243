"""
``ControllerStack``: baseline and MRAC-OBA augmenter closing the loop around any simulator.

Inputs and outputs are ENU (altitude, vertical speed and thrust positive up).

Per sample k, at time t_k, ``step`` does, in this order (the order of
``core.simulation.simulate`` and of the nodes)::

    1. baseline:   u_b[k] from the state x_k and the setpoint (integral advanced by dt)
    2. land detector (optional): freezes the weights while landed
    3. augmenter:  told the thrust *applied* over [t_k-1, t_k], then u_a[k] from (x_k, u_b[k])
    4. command:    u_b[k] + u_a[k], within the vehicle's thrust limits, to apply over
                   [t_k, t_k+1]

"Applied" is the mean total thrust (N, up) the vehicle really produced over the
interval that ends at this sample, the one the previous command was meant for:
the command after the actuator's limits, and after the rotors' lag if the
simulator or the autopilot reports it (the package's nonlinear vehicle gives
the mean its rotors delivered).  Unknown (``None``): the stack assumes its own
previous command was applied.  Feeding the observer what was applied is what
keeps the adaptive loop out of the actuator's delay and saturation
(core/augmenter.py).

The robust law is told the vehicle's thrust limits in the augmenter's input
frame (``core.models.augmenter_robust``: shifted by m_nom g with the nominal
reference model), as the simulator and the nodes build it; ``make_stack_robust``
is that rule, and ``core.checks.check_loop`` refuses a design the limits, the
setpoints or the stated uncertainty cannot fly.
"""

from dataclasses import dataclass
from typing import Iterable, Optional, Sequence, Tuple

import numpy as np

from .adaptive_law import RobustConfig
from .augmenter import DEFAULT_GAMMA, MracObaAugmenter
from .checks import check_loop, DEFAULT_CHECK_SETPOINTS
from .design import Design
from .frames import altitude_to_ned_z, force_up_to_ned, ned_to_force_up, state_enu_to_ned
from .land_detector import LandDetectorParams
from .models import (augmenter_robust, make_baseline, make_land_detector, ModelOptions,
                     reference_input_offset)
from .plant import DEFAULT_THRUST_LIMITS
from .thrust_curve import ThrustCurve


@dataclass(frozen=True)
class StackOutput:
    """One sample of the stack (N, up: ENU)."""

    thrust: float
    """Total thrust command u_b + u_a within the thrust limits, to apply until the next sample."""
    thrust_baseline: float
    """u_b, the baseline's answer."""
    thrust_adaptive: float
    """u_a, the augmenter's answer (0 with adaptation off)."""
    matched_uncertainty: float
    """-What^T f: the estimated matched uncertainty as a force up (N)."""
    weights: np.ndarray
    """What (order g, z, w, u_b, 1)."""
    thrust_normalised: Optional[float] = None
    """``thrust`` as a normalised command 0..1 through the stack's thrust curve (None: none)."""


def make_stack_robust(design: Design, reference_model: str,
                      thrust_limits: Tuple[float, float],
                      robust: RobustConfig = RobustConfig()) -> RobustConfig:
    """``robust`` told the vehicle's thrust limits (N, up) in the augmenter's input frame."""
    return augmenter_robust(reference_input_offset(reference_model, design), robust,
                            thrust_limits=thrust_limits)


class ControllerStack:
    """
    Baseline + MRAC-OBA augmenter for one vehicle: state, setpoint, applied thrust in -> thrust.

    ``design`` (core.design.make_design, or ``core.vehicle_design``'s) with its
    ``reference_model`` ('thesis' or 'nominal', K1 = 0); ``thrust_limits``
    [min, max] (N, up) of the vehicle clamp u_b (anti-windup) and the command,
    and bound the robust law (``robust``: its mass range, disturbance and
    limits; its thrust limits are replaced).  ``rate_hz``, when given, checks
    the design at that rate and ``setpoints`` (m, up) against the limits
    (``core.checks.check_loop``; DesignError naming the check).  With a
    ``thrust_curve`` (core.thrust_curve) the output also gives the command
    normalised (0..1) for an autopilot.
    """

    def __init__(self, design: Design, reference_model: str = 'thesis',
                 gamma: Sequence[float] = DEFAULT_GAMMA,
                 thrust_limits: Tuple[float, float] = DEFAULT_THRUST_LIMITS,
                 robust: RobustConfig = RobustConfig(), adaptation: bool = True,
                 rate_hz: Optional[float] = None,
                 setpoints: Iterable[float] = DEFAULT_CHECK_SETPOINTS,
                 land_detector: Optional[LandDetectorParams] = None,
                 thrust_curve: Optional[ThrustCurve] = None) -> None:
        """Build and check the stack; nothing is flown yet."""
        self.design = design
        self.reference_model = reference_model
        self.thrust_limits = (float(thrust_limits[0]), float(thrust_limits[1]))
        self.robust = make_stack_robust(design, reference_model, self.thrust_limits, robust)
        check_loop(design, rate_hz, reference_model, setpoints, self.thrust_limits,
                   self.robust)
        options = ModelOptions(reference_model=reference_model, land_detector=land_detector)
        self.baseline = make_baseline(options, design, *self.thrust_limits)
        self.augmenter = MracObaAugmenter(design, gamma=gamma, enabled=adaptation,
                                          robust=self.robust)
        self.detector = make_land_detector(options, design)
        self.input_offset = reference_input_offset(reference_model, design)
        self.thrust_curve = thrust_curve
        self._last_command_ned: Optional[float] = None

    def step(self, altitude: float, vertical_speed: float, setpoint: float, dt: float,
             applied_thrust: Optional[float] = None) -> StackOutput:
        """
        One sample: state (m, m/s, up), setpoint altitude (m), dt (s) since the last sample.

        ``applied_thrust`` (N, up) is the mean total thrust applied over the
        interval that ended now (None: the previous command).  Returns the
        command for the next interval.  ValueError for non-finite inputs.
        """
        values = (altitude, vertical_speed, setpoint, dt)
        if not all(np.isfinite(float(v)) for v in values) or dt <= 0.0:
            raise ValueError(f'ControllerStack.step: state, setpoint and dt > 0 must be finite, '
                             f'got {values!r}')
        x = state_enu_to_ned(float(altitude), float(vertical_speed))
        u_b = self.baseline.step(x, altitude_to_ned_z(float(setpoint)), float(dt))
        if applied_thrust is None:
            applied_ned = self._last_command_ned
        else:
            applied_ned = float(force_up_to_ned(float(applied_thrust)))
        if self.detector is not None:
            thrust_up = -u_b if applied_ned is None else -applied_ned
            self.augmenter.set_frozen(bool(self.detector.update(thrust_up, -x[1], float(dt))))
        offset = self.input_offset
        out = self.augmenter.step(x, u_b + offset, float(dt),
                                  thrust_applied_ned=(None if applied_ned is None
                                                      else applied_ned + offset))
        lo, hi = self.thrust_limits
        command_ned = float(np.clip(u_b + out.thrust_adaptive, -hi, -lo))
        self._last_command_ned = command_ned
        command_up = float(ned_to_force_up(command_ned))
        return StackOutput(thrust=command_up,
                           thrust_normalised=(None if self.thrust_curve is None
                                              else self.thrust_curve.command(command_up)),
                           thrust_baseline=float(ned_to_force_up(u_b)),
                           thrust_adaptive=float(ned_to_force_up(out.thrust_adaptive)),
                           matched_uncertainty=float(ned_to_force_up(out.matched_uncertainty)),
                           weights=out.weights)

    def set_adaptation(self, enabled: bool) -> None:
        """Switch the adaptive term (u_a fades over the augmenter's transition time)."""
        self.augmenter.set_enabled(enabled)
