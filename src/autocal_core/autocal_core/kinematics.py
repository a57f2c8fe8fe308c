"""The rig's kinematic convention (docs/kinematics.md), written once for every package.

Table frame T: z up, x along the outer axis. R_TS = Rx(theta_OA) Rz(theta_IA) R_mount.
Angles in degrees, rates in deg/s, specific force in g.
"""

import numpy as np

EARTH_RATE_DEG_S = 15.041 / 3600.0  # Omega, deg/s (7.2921e-5 rad/s)


def rot_x(angle_deg):
    """Right-handed rotation about x by an angle in degrees."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle_deg):
    """Right-handed rotation about z by an angle in degrees."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sensor_to_table(theta_ia, theta_oa, mount=None):
    """R_TS: a vector in sensor coordinates, expressed in table coordinates."""
    rotation = rot_x(theta_oa) @ rot_z(theta_ia)
    return rotation if mount is None else rotation @ np.asarray(mount, dtype=float)


def earth_rate_table(latitude_deg, heading_deg):
    """Earth rate in T (deg/s); heading is the azimuth of T_x, clockwise from north."""
    phi, psi = np.radians(latitude_deg), np.radians(heading_deg)
    return EARTH_RATE_DEG_S * np.array(
        [np.cos(phi) * np.cos(psi), np.cos(phi) * np.sin(psi), np.sin(phi)])


def specific_force(theta_ia, theta_oa, mount=None):
    """What an ideal accelerometer at rest reads, in g, in sensor axes: R_TS^T (0, 0, 1)."""
    return sensor_to_table(theta_ia, theta_oa, mount).T @ np.array([0.0, 0.0, 1.0])


def angular_rate(theta_ia, theta_oa, rate_ia, rate_oa, mount=None, latitude_deg=None, heading_deg=0.0):
    """What an ideal gyro triad reads, in deg/s, in sensor axes.

    w_S = R_TS^T (w_OA T_x + Rx(theta_OA) (0, 0, w_IA)) + R_TS^T w_E; Earth rate only
    when a latitude is given.
    """
    table_rate = rate_oa * np.array([1.0, 0.0, 0.0]) + rot_x(theta_oa) @ np.array([0.0, 0.0, rate_ia])
    if latitude_deg is not None:
        table_rate = table_rate + earth_rate_table(latitude_deg, heading_deg)
    return sensor_to_table(theta_ia, theta_oa, mount).T @ table_rate
