"""The control loop's rotation helpers agree with scipy's Rotation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from amp_dsl.transforms import (
    Pose,
    from_abc,
    matrix_to_quat,
    quat_to_matrix,
    rotvec,
    to_abc,
)

RNG = np.random.default_rng(7)
ANGLES = [tuple(RNG.uniform(-3.1, 3.1, 3)) for _ in range(50)] + [(0.0, 0.0, 0.0), (np.pi, 0.0, 0.0)]


@pytest.mark.parametrize("abc", ANGLES)
def test_fixed_axis_angles_match_scipy(abc):
    r = from_abc(*abc)
    np.testing.assert_allclose(r, Rotation.from_euler("xyz", abc).as_matrix(), atol=1e-12)
    back = from_abc(*to_abc(r))
    np.testing.assert_allclose(back, r, atol=1e-9)


@pytest.mark.parametrize("abc", ANGLES)
def test_rotation_vector_and_quaternion_match_scipy(abc):
    r = from_abc(*abc)
    expected = Rotation.from_matrix(r)
    np.testing.assert_allclose(Rotation.from_rotvec(rotvec(r)).as_matrix(), r, atol=1e-7)
    assert np.linalg.norm(rotvec(r)) == pytest.approx(expected.magnitude(), abs=1e-7)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(r)), r, atol=1e-12)


def test_pose_compose_and_inverse():
    a = Pose([0.1, -0.2, 0.3], from_abc(0.1, 0.2, 0.3))
    b = Pose([0.0, 0.05, -0.01], from_abc(-0.4, 0.0, 1.0))
    identity = a.compose(a.inverse())
    np.testing.assert_allclose(identity.p, 0, atol=1e-12)
    np.testing.assert_allclose(identity.r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(a.point_in(a.compose(b).p), b.p, atol=1e-12)


@pytest.mark.parametrize("abc", ANGLES + [(np.pi - 1e-7, 0.0, 0.0), (1e-10, 0.0, 0.0)])
def test_the_compiled_rotation_vector_equals_the_python_one(abc):
    from amp_dsl.runtime.kernels import rotvec as compiled_rotvec

    r = from_abc(*abc)
    out = np.empty(3)
    compiled_rotvec(r, out)
    np.testing.assert_allclose(out, rotvec(r), atol=1e-9)
    np.testing.assert_allclose(out, Rotation.from_matrix(r).as_rotvec(), atol=1e-6)
