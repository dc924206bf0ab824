"""Rigid transforms for the control loop: small numpy helpers that allocate little.

Rotations are 3x3 matrices. Fixed-axis angles (a, b, c) are rotations about
x, then y, then z of the reference frame: R = Rz(c) Ry(b) Rx(a)
(LANGUAGE.md section 3). scipy's Rotation is used where speed does not matter
(tests check these helpers against it).
"""

from __future__ import annotations

import math

import numpy as np

FLIP_X = np.diag([1.0, -1.0, -1.0])  # 180 deg about x: a z-up frame turned so its z points down


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(c_: float) -> np.ndarray:
    c, s = math.cos(c_), math.sin(c_)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def from_abc(a: float, b: float, c: float) -> np.ndarray:
    """Fixed-axis x-y-z angles (rad) to a rotation matrix."""
    return rot_z(c) @ rot_y(b) @ rot_x(a)


def to_abc(r: np.ndarray) -> tuple[float, float, float]:
    """Rotation matrix to fixed-axis x-y-z angles (rad), each in (-pi, pi]."""
    sy = -r[2, 0]
    if sy > 1.0:
        sy = 1.0
    elif sy < -1.0:
        sy = -1.0
    b = math.asin(sy)
    if abs(sy) < 0.999999:
        a = math.atan2(r[2, 1], r[2, 2])
        c = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put the whole rotation about z into c
        a = 0.0
        c = math.atan2(-r[0, 1], r[1, 1])
    return _wrap(a), _wrap(b), _wrap(c)


def _wrap(angle: float) -> float:
    """Into (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def rotvec(r: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, rad) of a rotation matrix."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r.tolist()
    cos = min(1.0, max(-1.0, (r00 + r11 + r22 - 1.0) * 0.5))
    angle = math.acos(cos)
    if angle < 1e-9:
        return np.array((0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)))
    if math.pi - angle >= 1e-6:
        k = angle / (2.0 * math.sin(angle))
        return np.array((k * (r21 - r12), k * (r02 - r20), k * (r10 - r01)))
    # near 180 deg: the axis from the symmetric part
    axis = np.sqrt(np.maximum((np.diag(r) + 1.0) * 0.5, 0.0))
    k = int(np.argmax(axis))
    for i in range(3):
        if i != k and r[k, i] + r[i, k] < 0:
            axis[i] = -axis[i]
    return axis / np.linalg.norm(axis) * angle


def quat_to_matrix(q) -> np.ndarray:
    """PyBullet quaternion (x, y, z, w) to a rotation matrix."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix to a PyBullet quaternion (x, y, z, w)."""
    t = r[0, 0] + r[1, 1] + r[2, 2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
    return (x, y, z, w)


class Pose:
    """A frame in world coordinates: origin `p` (m) and rotation `r` (columns are the frame's axes)."""

    __slots__ = ("p", "r")

    def __init__(self, p, r):
        self.p = np.asarray(p, dtype=float)
        self.r = np.asarray(r, dtype=float)

    @classmethod
    def identity(cls) -> "Pose":
        return cls(np.zeros(3), np.eye(3))

    def compose(self, other: "Pose") -> "Pose":
        """self * other: `other` expressed in this frame, returned in world coordinates."""
        return Pose(self.p + self.r @ other.p, self.r @ other.r)

    def inverse(self) -> "Pose":
        rt = self.r.T
        return Pose(-rt @ self.p, rt)

    def point_in(self, point: np.ndarray) -> np.ndarray:
        """World point expressed in this frame."""
        return self.r.T @ (point - self.p)

    def coordinates(self) -> tuple[float, float, float, float, float, float]:
        """x y z (m) and fixed-axis a b c (rad) of this pose in world coordinates."""
        a, b, c = to_abc(self.r)
        return (float(self.p[0]), float(self.p[1]), float(self.p[2]), a, b, c)

    def __repr__(self) -> str:
        x, y, z, a, b, c = self.coordinates()
        return f"Pose({x:.4f}, {y:.4f}, {z:.4f} m; {a:.3f}, {b:.3f}, {c:.3f} rad)"
