"""The control loop's rotation helpers agree with scipy's Rotation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from amp_dsl.transforms import (
    FLIP_X,
    Pose,
    coordinates,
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
    np.testing.assert_allclose(a.inverse().compose(a.compose(b)).p, b.p, atol=1e-12)


@pytest.mark.parametrize("abc", ANGLES + [(np.pi - 1e-7, 0.0, 0.0), (1e-10, 0.0, 0.0)])
def test_the_rotation_vector_near_zero_and_half_a_turn_matches_scipy(abc):
    r = from_abc(*abc)
    np.testing.assert_allclose(rotvec(r), Rotation.from_matrix(r).as_rotvec(), atol=1e-6)


@pytest.mark.parametrize("reference", [np.eye(3), FLIP_X], ids=["tcp-based", "tool-aligned"])
def test_the_tcp_in_a_frame_is_its_definition(reference):
    """x y z along the frame's axes; a b c the fixed-axis angles of R_frame^T R_tcp C^T (docs/reference.md section 3)."""
    for k in range(20):
        frame = Pose(RNG.uniform(-1, 1, 3), Rotation.from_rotvec(RNG.uniform(-2, 2, 3)).as_matrix())
        tcp = Pose(RNG.uniform(-1, 1, 3), Rotation.from_rotvec(RNG.uniform(-2, 2, 3)).as_matrix())
        got = coordinates(tcp.p, tcp.r, frame.p, frame.r, reference)
        np.testing.assert_allclose(got[:3], frame.r.T @ (tcp.p - frame.p), atol=1e-12)
        relative = Rotation.from_matrix(frame.r.T @ tcp.r @ reference.T)
        np.testing.assert_allclose(from_abc(*got[3:]), relative.as_matrix(), atol=1e-9)
