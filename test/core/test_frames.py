"""NED <-> ENU conversion: round trips and the meaning of each sign."""

from mrac_altitude.core import frames
import numpy as np


def test_round_trips():
    v = np.array([-2.5, 0.0, 1.0, 30.0])
    np.testing.assert_array_equal(frames.ned_z_to_altitude(frames.altitude_to_ned_z(v)), v)
    np.testing.assert_array_equal(
        frames.ned_w_to_vertical_speed(frames.vertical_speed_to_ned_w(v)), v)
    np.testing.assert_array_equal(frames.ned_to_force_up(frames.force_up_to_ned(v)), v)
    x = frames.state_enu_to_ned(1.2, -0.3)
    assert frames.state_ned_to_enu(x) == (1.2, -0.3)


def test_signs_mean_what_the_thesis_says():
    # 1 m altitude is z = -1 (thesis: z_ref = -1 m); hover thrust up is u1 = -m g.
    assert frames.altitude_to_ned_z(1.0) == -1.0
    assert frames.force_up_to_ned(1.51 * 9.81) == -1.51 * 9.81
    # A climb (positive vertical speed up) is a negative w.
    np.testing.assert_array_equal(frames.state_enu_to_ned(0.0, 2.0), [-0.0, -2.0])
