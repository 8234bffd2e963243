"""
State filter (scenario key ``state_filter``), NED.

Altitude and vertical speed estimated from noisy altitude and acceleration
measurements.

As in the thesis's FlyART simulator (section 4.2), a filter sits between the
sensors and the controllers.  Model per sample (dt), with the accelerometer's
mean acceleration a[k] over the last interval (an IMU's delta velocity / dt)::

    x = [z, w],  x[k] = F x[k-1] + G a[k],  F = [[1, dt], [0, 1]],  G = [dt^2/2, dt]
    altitude measurement z_m[k] = z[k] + noise,   H = [1, 0]

A steady-state Kalman filter: process noise Q = G G^T sigma_a^2 (the
accelerometer noise), measurement noise R = sigma_z^2; the prior covariance
solves the discrete algebraic Riccati equation (scipy.linalg.solve_discrete_are)
and K = P H^T / (H P H^T + R).  Each sample predicts with a[k] and corrects with
z_m[k].  The first sample starts the estimate at [z_m, 0].

``filter_step`` takes floats or numpy arrays alike (the batch simulator).
"""

from dataclasses import dataclass
from typing import Tuple

import numpy as np
from scipy.linalg import solve_discrete_are

from .options import option


@dataclass(frozen=True)
class StateFilterParams:
    """Parameters of the state filter and its accelerometer (scenario key ``state_filter``)."""

    altitude_std: float = option(0.005, 'm', 'altitude noise the filter assumes (R)',
                                 minimum=1.0e-6, maximum=100.0)
    acceleration_std: float = option(0.1, 'm/s^2', 'accelerometer noise: simulated and '
                                     'assumed (Q)', minimum=1.0e-6, maximum=1000.0)
    acceleration_noise: float = option(1.0, '-', 'share of acceleration_std actually '
                                       'simulated (0: a perfect accelerometer)', minimum=0.0,
                                       maximum=10.0)
    seed: int = option(0, '-', 'seed of the accelerometer noise', minimum=0,
                       maximum=2 ** 31 - 1, integer=True)


def kalman_gain(params: StateFilterParams, dt: float) -> np.ndarray:
    """Steady-state Kalman gain K = [k_z, k_w] for the sample time dt (s)."""
    return kalman_design(params, dt)[0]


def kalman_design(params: StateFilterParams, dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Steady-state gain K = [k_z, k_w] and the posterior covariance (2x2, m and m/s) for dt (s).

    The posterior covariance (I - K H) P is that of the estimate after a
    correction: what the estimator node publishes on its Odometry.
    """
    if not np.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'sample time must be positive and finite, got {dt!r}')
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([[0.5 * dt * dt], [dt]])
    H = np.array([[1.0, 0.0]])
    Q = G @ G.T * params.acceleration_std ** 2
    R = np.array([[params.altitude_std ** 2]])
    P = solve_discrete_are(F.T, H.T, Q, R)
    K = P @ H.T / float((H @ P @ H.T + R)[0, 0])
    return K.ravel(), (np.eye(2) - K @ H) @ P


def filter_step(z_est, w_est, z_measured, accel_measured, dt: float, gain: np.ndarray,
                first) -> Tuple:
    """Predict with the measured acceleration, correct with the altitude; returns (z, w) NED."""
    z_pred = z_est + dt * w_est + 0.5 * dt * dt * accel_measured
    w_pred = w_est + dt * accel_measured
    innovation = z_measured - z_pred
    z_new = np.where(first, z_measured, z_pred + gain[0] * innovation)
    w_new = np.where(first, 0.0, w_pred + gain[1] * innovation)
    return z_new, w_new


def accelerometer_noise(params: StateFilterParams, num_samples: int) -> np.ndarray:
    """Return the accelerometer noise (m/s^2) of a run, one value per sample, from its seed."""
    rng = np.random.default_rng(params.seed)
    return params.acceleration_noise * params.acceleration_std * rng.standard_normal(
        num_samples)


class StateFilter:
    """Per-run steady-state Kalman filter of [z, w] (NED)."""

    def __init__(self, params: StateFilterParams, dt: float) -> None:
        """Design the gain for a fixed sample time dt (s)."""
        self.params = params
        self.dt = float(dt)
        self.gain, self.covariance = kalman_design(params, self.dt)
        self.x = np.zeros(2)
        self.started = False

    def step(self, z_measured: float, accel_measured: float) -> np.ndarray:
        """Return the estimate [z, w] (NED) after one measured altitude and acceleration."""
        z, w = filter_step(self.x[0], self.x[1], float(z_measured), float(accel_measured),
                           self.dt, self.gain, not self.started)
        self.x = np.array([float(z), float(w)])
        self.started = True
        return self.x.copy()
