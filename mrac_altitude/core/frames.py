"""
The one place where the core's NED convention meets REP-103 ENU.

The core keeps the thesis's NED equations: z is positive *down*, the vertical
speed w = z' is positive down, and the vertical control force u1 is the NED
z-component of the thrust, so hover is u1 = -m g.  Everything outside the
core (topics, files, parameters, scenario YAML, CSV columns, plots) uses
REP-103 ENU: altitude and vertical speed positive *up*, thrust and external
forces positive *up*.

On the vertical axis NED and ENU differ only in sign, so each conversion is a
negation; having the functions named keeps every crossing of the boundary
visible and greppable.
"""

from typing import Union

import numpy as np

from .design import GRAVITY, WEIGHT_COLUMNS

ArrayLike = Union[float, np.ndarray]


def altitude_to_ned_z(altitude: ArrayLike) -> ArrayLike:
    """ENU altitude (m, up) -> NED z (m, down)."""
    return -altitude


def ned_z_to_altitude(z: ArrayLike) -> ArrayLike:
    """NED z (m, down) -> ENU altitude (m, up)."""
    return -z


def vertical_speed_to_ned_w(vertical_speed: ArrayLike) -> ArrayLike:
    """ENU vertical speed (m/s, up) -> NED w (m/s, down)."""
    return -vertical_speed


def ned_w_to_vertical_speed(w: ArrayLike) -> ArrayLike:
    """NED w (m/s, down) -> ENU vertical speed (m/s, up)."""
    return -w


def force_up_to_ned(force_up: ArrayLike) -> ArrayLike:
    """ENU vertical force (N, up), e.g. thrust or disturbance -> NED (N, down)."""
    return -force_up


def ned_to_force_up(force_ned: ArrayLike) -> ArrayLike:
    """NED vertical force (N, down) -> ENU vertical force (N, up)."""
    return -force_ned


def acceleration_ned_to_specific_force_up(accel_ned: ArrayLike) -> ArrayLike:
    """
    NED vertical acceleration w' (m/s^2, down) -> an IMU's vertical specific force (m/s^2, up).

    The accelerometer of sensor_msgs/Imu (REP-145) measures the specific force
    f = a - g_vec in a body-level ENU frame: at rest it reads +GRAVITY up, in
    free fall 0.  So f_up = a_up + GRAVITY.
    """
    return -accel_ned + GRAVITY


def specific_force_up_to_acceleration_ned(force_up: ArrayLike) -> ArrayLike:
    """Convert an IMU's vertical specific force (m/s^2, up) to NED w' (m/s^2, down): -(f - g)."""
    return -(force_up - GRAVITY)


def state_enu_to_ned(altitude: float, vertical_speed: float) -> np.ndarray:
    """ENU (altitude, vertical speed) -> NED state x = [z, w]."""
    return np.array([altitude_to_ned_z(altitude),
                     vertical_speed_to_ned_w(vertical_speed)], dtype=float)


def state_ned_to_enu(x: np.ndarray) -> tuple:
    """NED state x = [z, w] -> ENU (altitude m, vertical speed m/s)."""
    return float(ned_z_to_altitude(x[0])), float(ned_w_to_vertical_speed(x[1]))


def simulation_to_enu(result) -> dict:
    """Per-sample ENU columns (the simulator CSV's, see io.csvlog) from a SimulationResult."""
    cols = {
        't': result.t,
        'altitude': ned_z_to_altitude(result.x[:, 0]),
        'vertical_speed': ned_w_to_vertical_speed(result.x[:, 1]),
        'ref_altitude': ned_z_to_altitude(result.x_ref[:, 0]),
        'ref_vertical_speed': ned_w_to_vertical_speed(result.x_ref[:, 1]),
        'thrust_baseline': ned_to_force_up(result.thrust_baseline),
        'thrust_adaptive': ned_to_force_up(result.thrust_adaptive),
        'mass': result.mass,
        'disturbance': ned_to_force_up(result.disturbance),
        'setpoint': ned_z_to_altitude(result.setpoint_z),
        'thrust_total': ned_to_force_up(result.thrust_applied),
        'adaptation_enabled': result.adaptation_enabled.astype(float),
        'disturbance_estimate': ned_to_force_up(result.matched_uncertainty),
        'true_matched_uncertainty': ned_to_force_up(result.true_matched_uncertainty),
    }
    for i, name in enumerate(WEIGHT_COLUMNS):
        cols[name] = result.weights[:, i]
    return cols
