"""The batched kinematics (many angle pairs at once) are the scalar convention at each pair (docs/kinematics.md)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autocal_core import kinematics

angles = st.floats(-720.0, 720.0, allow_nan=False)
rates = st.floats(-40.0, 40.0, allow_nan=False)
latitudes = st.one_of(st.none(), st.floats(-90.0, 90.0, allow_nan=False))


def _mount(seed):
    """A rotation matrix (or None): the mount of a module on the table."""
    if seed is None:
        return None
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(angles, angles), min_size=1, max_size=8), rates, rates, latitudes,
       st.floats(0.0, 360.0), st.one_of(st.none(), st.integers(0, 2**32 - 1)))
def test_batched_kinematics_equal_the_scalar_ones_at_each_pose(poses, rate_ia, rate_oa, latitude, heading, seed):
    mount = _mount(seed)
    ia, oa = np.array([p[0] for p in poses]), np.array([p[1] for p in poses])
    many_r = kinematics.sensor_to_table_many(ia, oa, mount)
    many_f = kinematics.specific_forces(ia, oa, mount)
    many_w = kinematics.angular_rates(ia, oa, rate_ia, rate_oa, mount, latitude, heading)
    for k, (a, b) in enumerate(poses):
        np.testing.assert_allclose(many_r[k], kinematics.sensor_to_table(a, b, mount), atol=1e-12)
        np.testing.assert_allclose(many_f[k], kinematics.specific_force(a, b, mount), atol=1e-12)
        np.testing.assert_allclose(many_w[k], kinematics.angular_rate(a, b, rate_ia, rate_oa, mount, latitude,
                                                                      heading), atol=1e-12)


def test_a_known_pose_reads_as_the_convention_says():
    # (0, 180): the sensor upside down reads -1 g on z; at (90, 90) +x is up; a 10 deg/s inner-axis turn at
    # (0, 0) is +10 deg/s on the gyro's z (docs/kinematics.md).
    forces = kinematics.specific_forces([0.0, 90.0], [180.0, 90.0])
    np.testing.assert_allclose(forces, [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(kinematics.angular_rates([0.0], [0.0], 10.0, 0.0)[0], [0.0, 0.0, 10.0], atol=1e-12)
