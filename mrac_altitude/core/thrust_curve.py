"""
Thrust in newtons <-> a normalised thrust command (0..1), as PX4's THR_MDL_FAC models it.

PX4 (multicopter thrust model, parameter ``THR_MDL_FAC``) maps a normalised
command u in 0..1 to the share of the largest thrust::

    T / T_max = (1 - fac) u + fac u^2,      fac in 0..1 (0: linear, 1: quadratic)

so a command for a thrust T is the positive root::

    u = (-(1 - fac) + sqrt((1 - fac)^2 + 4 fac T / T_max)) / (2 fac)   (fac > 0)
    u = T / T_max                                                     (fac = 0)

``T_max`` is the vehicle's total thrust at full command (N).  An autopilot's
thrust setpoint in body FRD is -u (PX4 ``VehicleThrustSetpoint``); MAVROS
attitude targets and ArduPilot guided take u.  The curve drifts in flight (the
battery sags): that is an input-effectiveness error, which MRAC-OBA's u_b
weight cancels (scenario key ``thrust_effectiveness``).
"""

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class ThrustCurve:
    """Linear plus quadratic thrust curve: T = T_max ((1 - fac) u + fac u^2), u in 0..1."""

    max_thrust: float
    """T_max (N): total thrust at full command."""
    factor: float = 0.0
    """THR_MDL_FAC in 0..1."""

    def __post_init__(self) -> None:
        """Refuse a curve that is not monotonic on 0..1 (ValueError naming the field)."""
        if not (math.isfinite(self.max_thrust) and self.max_thrust > 0.0):
            raise ValueError(f'max_thrust must be finite and > 0, got {self.max_thrust!r}')
        if not (math.isfinite(self.factor) and 0.0 <= self.factor <= 1.0):
            raise ValueError(f'factor (THR_MDL_FAC) must be within 0 .. 1, got {self.factor!r}')

    def thrust(self, command, saturate: bool = True):
        """
        Return the force made (N) by a normalised command; float or array.

        The command is clipped to 0..1 unless ``saturate`` is False (a logged
        setpoint is mapped as it was commanded).
        """
        u = np.clip(command, 0.0, 1.0) if saturate else np.asarray(command, dtype=float)
        return self.max_thrust * ((1.0 - self.factor) * u + self.factor * u * u)

    def command(self, thrust_up):
        """Return the normalised command 0..1 for a thrust (N, up; clipped to 0..T_max)."""
        share = np.clip(np.asarray(thrust_up, dtype=float) / self.max_thrust, 0.0, 1.0)
        fac = self.factor
        if fac == 0.0:
            out = share
        else:
            out = np.clip((-(1.0 - fac) + np.sqrt((1.0 - fac) ** 2 + 4.0 * fac * share))
                          / (2.0 * fac), 0.0, 1.0)
        return float(out) if np.ndim(out) == 0 else out
