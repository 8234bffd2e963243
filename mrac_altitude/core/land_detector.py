"""
In-air detection for the augmenter (scenario key ``land_detector``).

Like an autopilot's land detector (PX4's MulticopterLandDetector).

Landed -> in air as soon as the thrust command exceeds ``takeoff_thrust_share``
of the nominal hover thrust (m_nom g) or the vehicle moves vertically faster
than ``speed_max``.  In air -> landed once the thrust stays below
``land_thrust_share`` of hover (PX4: LNDMC_LOW_T_THR = 0.3) with the vertical
speed within ``speed_max`` (PX4 LNDMC_Z_VEL_MAX) for ``trigger_time`` (PX4
LNDMC_TRIG_TIME = 1 s).  The vehicle starts landed.

While landed the augmenter's adaptation is frozen: the weights do not change
(u_a is still formed from them, so frozen-at-zero weights give u_a = 0).
"""

from dataclasses import dataclass

import numpy as np

from .design import GRAVITY
from .frames import ned_to_force_up, ned_w_to_vertical_speed
from .options import option


@dataclass(frozen=True)
class LandDetectorParams:
    """Thresholds of the land detector."""

    land_thrust_share: float = option(0.3, '-', 'thrust below this share of hover counts '
                                      'as low (LNDMC_LOW_T_THR)', minimum=0.0,
                                      maximum=10.0)
    takeoff_thrust_share: float = option(1.0, '-', 'thrust above this share of hover '
                                         'means in air', minimum=0.0, maximum=10.0)
    speed_max: float = option(0.5, 'm/s', 'vertical speed above this means in air '
                                          '(LNDMC_Z_VEL_MAX)', minimum=0.0, maximum=100.0)
    trigger_time: float = option(1.0, 's', 'low thrust and no motion this long means '
                                 'landed (LNDMC_TRIG_TIME)', minimum=0.0,
                                 maximum=1.0e4)

    def check(self) -> str:
        """Cross-field rule; '' when fine."""
        if self.land_thrust_share > self.takeoff_thrust_share:
            return 'land_thrust_share must not exceed takeoff_thrust_share'
        return ''


def land_detector_step(landed, low_time, thrust_up, vertical_speed_up, dt: float,
                       hover_thrust_up: float, p: LandDetectorParams):
    """
    One sample of the detector; floats or arrays.  Returns (landed, low_time).

    ``low_time`` is how long (s) low thrust and no vertical motion have lasted.
    """
    moving = np.abs(vertical_speed_up) > p.speed_max
    quiet = (thrust_up < p.land_thrust_share * hover_thrust_up) & ~moving
    low_time = np.where(quiet, low_time + dt, 0.0)
    takeoff = (thrust_up > p.takeoff_thrust_share * hover_thrust_up) | moving
    landed = np.where(landed, ~takeoff, low_time >= p.trigger_time)
    return landed, low_time


class LandDetector:
    """Per-run land detector; starts landed."""

    def __init__(self, nominal_mass: float, params: LandDetectorParams = LandDetectorParams(),
                 landed: bool = True) -> None:
        """Thresholds relative to the hover thrust of the nominal mass (kg)."""
        self.params = params
        self.hover_thrust_up = float(nominal_mass) * GRAVITY
        self.landed = bool(landed)
        self.low_time = 0.0

    def update(self, thrust_up: float, vertical_speed_up: float, dt: float) -> bool:
        """Feed a sample's thrust command (N, up) and vertical speed (m/s, up); True if landed."""
        landed, low = land_detector_step(self.landed, self.low_time, float(thrust_up),
                                         float(vertical_speed_up), dt, self.hover_thrust_up,
                                         self.params)
        self.landed, self.low_time = bool(landed), float(low)
        return self.landed


def feed_land_detector(detector: LandDetector, thrust_baseline_ned: float,
                       thrust_applied_ned, vertical_speed_ned: float, dt: float) -> bool:
    """
    Feed one sample to the detector as the simulator and the augmenter node do; True if landed.

    The detector sees the thrust applied over the last interval (N, NED; None:
    this sample's u_b, as at the first sample) and the measured vertical speed
    (m/s, NED w).  dt is 0 at the first sample, which only delays a landing
    verdict by one sample; the vehicle starts landed.
    """
    thrust_ned = thrust_baseline_ned if thrust_applied_ned is None else thrust_applied_ned
    return detector.update(ned_to_force_up(thrust_ned),
                           ned_w_to_vertical_speed(vertical_speed_ned), dt)
