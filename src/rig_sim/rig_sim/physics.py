"""The true inputs of the sensor unit on the table, vectorised over blocks of samples (docs/kinematics.md).

Same convention as autocal_core.kinematics (R_TS = Rx(theta_OA) Rz(theta_IA) R_mount), written
for arrays of angles so a block of internal samples costs a few numpy calls; the tests check
it against autocal_core.kinematics sample by sample.
"""

import numpy as np

from autocal_core.kinematics import earth_rate_table

G0 = 9.80665  # m/s^2 per g


class TablePhysics:
    """Specific force (g) and angular rate (deg/s) in unit axes for the table's motion."""

    def __init__(self, latitude_deg=49.2, heading_deg=0.0, mount=None):
        self.mount = np.eye(3) if mount is None else np.asarray(mount, dtype=float)
        self.earth_rate = (np.zeros(3) if latitude_deg is None
                           else earth_rate_table(latitude_deg, heading_deg))

    def rotations(self, theta_ia, theta_oa):
        """R_TS for arrays of angles (deg): shape (n, 3, 3)."""
        ci, si = np.cos(np.radians(theta_ia)), np.sin(np.radians(theta_ia))
        co, so = np.cos(np.radians(theta_oa)), np.sin(np.radians(theta_oa))
        zero, one = np.zeros_like(ci), np.ones_like(ci)
        rxz = np.stack([
            np.stack([ci, -si, zero], -1),
            np.stack([co * si, co * ci, -so], -1),
            np.stack([so * si, so * ci, co], -1)], -2)
        return rxz @ self.mount

    def inputs(self, theta_ia, theta_oa, rate_ia, rate_oa, accel_ia, accel_oa):
        """(specific force at the origin (n,3) g, rate (n,3) deg/s, angular acceleration (n,3) deg/s^2,
        rate without Earth (n,3) deg/s), all in unit axes."""
        rotation = self.rotations(theta_ia, theta_oa)
        co, so = np.cos(np.radians(theta_oa)), np.sin(np.radians(theta_oa))
        ia_axis = np.stack([np.zeros_like(co), -so, co], -1)  # Rx(theta_OA) (0, 0, 1)
        ex = np.array([1.0, 0.0, 0.0])
        table_rate = rate_oa[:, None] * ex + rate_ia[:, None] * ia_axis
        # d/dt of table_rate: the inner axis direction turns with the outer axis.
        d_ia_axis = np.radians(rate_oa)[:, None] * np.stack([np.zeros_like(co), -co, -so], -1)
        table_accel = accel_oa[:, None] * ex + accel_ia[:, None] * ia_axis + rate_ia[:, None] * d_ia_axis
        to_sensor = np.swapaxes(rotation, -1, -2)
        force = rotation[:, 2, :]  # R^T (0, 0, 1)
        motion_rate = np.einsum("nij,nj->ni", to_sensor, table_rate)
        rate = motion_rate + to_sensor @ self.earth_rate
        # Components in the turning sensor frame: d(R^T w)/dt = R^T dw/dt (the cross term is w x w).
        angular_accel = np.einsum("nij,nj->ni", to_sensor, table_accel)
        return force, rate, angular_accel, motion_rate

    @staticmethod
    def lever_arm_force(rate_deg_s, angular_accel_deg_s2, lever_arm_m):
        """Extra specific force (g) of a point at lever_arm_m from the rotation centre: w x (w x r) + dw/dt x r."""
        w = np.radians(rate_deg_s)
        dw = np.radians(angular_accel_deg_s2)
        r = np.broadcast_to(np.asarray(lever_arm_m, dtype=float), w.shape)
        return (np.cross(w, np.cross(w, r)) + np.cross(dw, r)) / G0
