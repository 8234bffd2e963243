"""
The estimator node's runtime: the scenario's state filter over ROS, without ROS.

``EstimatorRuntime`` takes what the sensors publish (ENU, stamps in ns) and
returns the estimates to publish on ``state``.  The filter is the package's
one state filter (core.state_filter.StateFilter: a steady-state Kalman filter
of [z, w] with the accelerometer as input), here fed by messages instead of by
the simulator's core.models.SensorChain; the plant node publishes exactly
what SensorChain.sense gives it, so a lockstep flight filters the same
numbers as ``simulate``.

Inputs, per sample:

* the IMU's vertical specific force f_up (m/s^2, ENU body-level frame: +g at
  rest, 0 in free fall; REP-145), turned into the NED acceleration
  w' = -(f_up - g) by core.frames;
* the altitude (m, up) of the motion capture.

Pairing: one filter step per altitude sample, with the newest IMU sample
stamped at or before it.  An altitude sample waits until an IMU sample stamped
at or after it has come (the plant stamps both with the sample time, so in
lockstep the pair is always the same sample's); that IMU sample must be at
most ``imu_max_age`` older than the altitude, else the altitude is rejected.

Rejected (counted and logged, never filtered): non-finite or implausible
values, zero or negative stamps, stamps older than the newest of their input
(out of order).  An altitude sample with the stamp of the last one filtered
(the lockstep plant republishing a sample nobody answered yet) gives the last
estimate again, unfiltered.  A gap of more than ``max_gap`` between altitude
samples restarts the filter at the next measurement (the gain is designed for
the fixed sample period 1 / ``rate_hz``).
"""

from collections import deque
from typing import Deque, List, NamedTuple, Optional, Tuple

import numpy as np

from .tally import NullLog, Tally
from ..frames import (altitude_to_ned_z, ned_w_to_vertical_speed, ned_z_to_altitude,
                      specific_force_up_to_acceleration_ned)
from ..intake import ALTITUDE_LIMIT, check_stamp, check_value
from ..state_filter import StateFilter, StateFilterParams
from ..units import NS_PER_S, seconds_to_ns

SPECIFIC_FORCE_LIMIT = 1.0e3
"""Plausibility bound of an IMU's vertical specific force (m/s^2, +-; about 100 g)."""
IMU_BUFFER = 64
"""IMU samples kept for pairing (a 1 kHz IMU beside a 100 Hz motion capture needs 10)."""
PENDING_ALTITUDES = 8
"""Altitude samples kept waiting for their IMU sample; an older one beyond is dropped."""


class EstimatorConfig(NamedTuple):
    """Settings of the estimator (the node's parameters, or a scenario's ``state_filter``)."""

    altitude_std: float
    """Altitude noise the filter assumes (m): R."""
    acceleration_std: float
    """Accelerometer noise the filter assumes (m/s^2): Q."""
    rate_hz: float
    """Sample rate (Hz) the gain is designed for."""
    imu_max_age: float = 0.05
    """Oldest IMU sample (s before the altitude sample) a filter step uses."""
    max_gap: float = 0.1
    """A longer gap (s) between altitude samples restarts the filter."""


class Estimate(NamedTuple):
    """One estimate to publish on ``state`` (ENU), stamped with its altitude sample's time."""

    t_ns: int
    altitude: float
    vertical_speed: float
    variances: Tuple[float, float]
    """Steady-state posterior variances (m^2, m^2/s^2) of altitude and vertical speed."""
    repeat: bool
    """The last estimate again, for a republished altitude sample."""


class EstimatorRuntime:
    """Pair IMU and altitude samples, step the state filter, return the estimates."""

    def __init__(self, config: EstimatorConfig, tally: Optional[Tally] = None,
                 log=None) -> None:
        """Design the filter for ``config``; counters into ``tally``, rejections to ``log``."""
        self.tally = Tally() if tally is None else tally
        self.log = NullLog() if log is None else log
        self.config = config
        self.period_ns = int(round(NS_PER_S / config.rate_hz))
        self.filter = StateFilter(self._params(config), self.period_ns / NS_PER_S)
        self.imu: Deque[Tuple[int, float]] = deque(maxlen=IMU_BUFFER)
        self.pending: Deque[Tuple[int, float]] = deque()
        self.last: Optional[Estimate] = None

    @staticmethod
    def _params(config: EstimatorConfig) -> StateFilterParams:
        return StateFilterParams(altitude_std=config.altitude_std,
                                 acceleration_std=config.acceleration_std)

    def set_noise(self, altitude_std: float, acceleration_std: float) -> None:
        """Redesign the gain for new noise levels (a live parameter change); keeps the state."""
        self.config = self.config._replace(altitude_std=altitude_std,
                                           acceleration_std=acceleration_std)
        state = (self.filter.x.copy(), self.filter.started)
        self.filter = StateFilter(self._params(self.config), self.filter.dt)
        self.filter.x, self.filter.started = state

    @property
    def variances(self) -> Tuple[float, float]:
        """Return the posterior variance of altitude (m^2) and speed (m^2/s^2) of an estimate."""
        cov = self.filter.covariance
        return float(cov[0, 0]), float(cov[1, 1])

    # --- inputs -------------------------------------------------------------------
    def offer_imu(self, t_ns: int, specific_force_up: float) -> List[Estimate]:
        """Take one IMU sample (vertical specific force, m/s^2 up); return estimates now due."""
        reason = (check_stamp(t_ns, 0, 0)
                  or check_value('specific force', specific_force_up, SPECIFIC_FORCE_LIMIT))
        if reason is None and self.imu and t_ns <= self.imu[-1][0]:
            if t_ns == self.imu[-1][0]:
                return []               # the same sample again (a republished sample)
            reason = (f'stamp {t_ns / NS_PER_S:.9f} s before the newest IMU sample '
                      f'{self.imu[-1][0] / NS_PER_S:.9f} s (out of order)')
        if reason is not None:
            self.tally.reject(self.log, 'imu', reason)
            return []
        accel = float(specific_force_up_to_acceleration_ned(float(specific_force_up)))
        self.imu.append((int(t_ns), accel))
        return self._run()

    def offer_altitude(self, t_ns: int, altitude: float) -> List[Estimate]:
        """Take one altitude sample (m, up); return the estimates now due."""
        newest = self.pending[-1][0] if self.pending else (
            self.last.t_ns if self.last is not None else 0)
        reason = check_stamp(t_ns, 0, 0) or check_value('altitude', altitude, ALTITUDE_LIMIT)
        if reason is None and self.last is not None and t_ns == self.last.t_ns \
                and not self.pending:
            self.tally.count('repeats')
            return [self.last._replace(repeat=True)]
        if reason is None and t_ns <= newest:
            reason = (f'stamp {t_ns / NS_PER_S:.9f} s not after the newest altitude sample '
                      f'{newest / NS_PER_S:.9f} s (out of order)')
        if reason is not None:
            self.tally.reject(self.log, 'altitude', reason)
            return []
        if len(self.pending) >= PENDING_ALTITUDES:
            dropped = self.pending.popleft()
            self.tally.reject(self.log, 'altitude', f'sample {dropped[0] / NS_PER_S:.9f} s '
                              'dropped: no IMU sample at or after it came')
        self.pending.append((int(t_ns), float(altitude_to_ned_z(float(altitude)))))
        return self._run()

    # --- the filter -------------------------------------------------------------------
    def _imu_for(self, t_ns: int) -> Optional[float]:
        """Return the newest IMU acceleration (NED) stamped at or before t_ns, if recent."""
        oldest = t_ns - seconds_to_ns(self.config.imu_max_age)
        for stamp, accel in reversed(self.imu):
            if stamp <= t_ns:
                return accel if stamp >= oldest else None
        return None

    def _run(self) -> List[Estimate]:
        """Filter every pending altitude sample whose IMU sample is in."""
        out = []
        while self.pending and self.imu and self.imu[-1][0] >= self.pending[0][0]:
            t_ns, z_measured = self.pending.popleft()
            accel = self._imu_for(t_ns)
            if accel is None:
                self.tally.reject(self.log, 'altitude', f'no IMU sample within imu_max_age '
                                  f'{self.config.imu_max_age:g} s before '
                                  f'{t_ns / NS_PER_S:.9f} s')
                continue
            out.append(self._step(t_ns, z_measured, accel))
        return out

    def _step(self, t_ns: int, z_measured: float, accel_ned: float) -> Estimate:
        """One filter step at t_ns (measured z and acceleration NED)."""
        if self.last is not None:
            gap_ns = t_ns - self.last.t_ns
            if gap_ns > seconds_to_ns(self.config.max_gap):
                self.tally.count('restarts')
                self.log.warn(f'{gap_ns / NS_PER_S:.3f} s without an altitude sample: the '
                              'filter restarts at the next measurement')
                self.filter.started = False
            elif abs(gap_ns - self.period_ns) > 0.1 * self.period_ns:
                self.tally.count('off_period_samples')
        x = self.filter.step(z_measured, accel_ned)
        if not np.all(np.isfinite(x)):
            # Not reachable with finite inputs and a stable gain; never publish a NaN.
            self.tally.error('estimate', True, 'non-finite estimate: filter restarted')
            self.filter.started = False
            x = self.filter.step(z_measured, 0.0)
        self.tally.count('estimates')
        self.last = Estimate(t_ns, float(ned_z_to_altitude(x[0])),
                             float(ned_w_to_vertical_speed(x[1])), self.variances, False)
        return self.last


def config_from_scenario(config: EstimatorConfig, scenario) -> EstimatorConfig:
    """Return ``config`` with a scenario's rate and ``state_filter`` noise taking precedence."""
    params = scenario.models.state_filter
    if params is None:
        return config._replace(rate_hz=scenario.rate_hz)
    return config._replace(altitude_std=params.altitude_std,
                           acceleration_std=params.acceleration_std,
                           rate_hz=scenario.rate_hz)
