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


def sensor_to_table_many(theta_ia, theta_oa, mount=None):
    """R_TS at each of many angle pairs (arrays of one shape): shape (..., 3, 3); sensor_to_table at each."""
    ia, oa = np.radians(np.asarray(theta_ia, dtype=float)), np.radians(np.asarray(theta_oa, dtype=float))
    ci, si, co, so = np.cos(ia), np.sin(ia), np.cos(oa), np.sin(oa)
    rotation = np.empty(np.broadcast(ia, oa).shape + (3, 3))
    # Rx(theta_OA) Rz(theta_IA), written out.
    rotation[..., 0, 0], rotation[..., 0, 1], rotation[..., 0, 2] = ci, -si, 0.0
    rotation[..., 1, 0], rotation[..., 1, 1], rotation[..., 1, 2] = co * si, co * ci, -so
    rotation[..., 2, 0], rotation[..., 2, 1], rotation[..., 2, 2] = so * si, so * ci, co
    return rotation if mount is None else rotation @ np.asarray(mount, dtype=float)


def specific_forces(theta_ia, theta_oa, mount=None):
    """specific_force at each of many angle pairs: shape (..., 3)."""
    return sensor_to_table_many(theta_ia, theta_oa, mount)[..., 2, :]


def angular_rates(theta_ia, theta_oa, rate_ia, rate_oa, mount=None, latitude_deg=None, heading_deg=0.0):
    """angular_rate at each of many angle pairs (constant rates): shape (..., 3)."""
    oa = np.radians(np.asarray(theta_oa, dtype=float))
    table_rate = np.stack(np.broadcast_arrays(np.full_like(oa, rate_oa), -np.sin(oa) * rate_ia,
                                              np.cos(oa) * rate_ia), axis=-1)
    if latitude_deg is not None:
        table_rate = table_rate + earth_rate_table(latitude_deg, heading_deg)
    return np.einsum("...ji,...j->...i", sensor_to_table_many(theta_ia, theta_oa, mount), table_rate)
