"""Rotations and pose conventions: minimal aligning rotation, KUKA A-B-C, quaternions.

The rotation algebra itself is Pinocchio's (``pin.exp3``, ``pin.rpy``,
``pin.Quaternion``); this module only fixes the project's conventions on top.

KUKA A-B-C: :math:`R = R_z(A)\\,R_y(B)\\,R_x(C)`, which is Pinocchio's roll-pitch-yaw
with roll = C, pitch = B, yaw = A.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = [
    "abc_from_rotation",
    "angle_between",
    "minimal_rotation",
    "pose_from_xyzabc",
    "quaternion_wxyz",
    "rotation_about",
    "rotation_from_abc",
    "rotation_from_quaternion_wxyz",
    "xyzabc_from_pose",
]


def rotation_from_abc(a: float, b: float, c: float) -> np.ndarray:
    """Rotation matrix of KUKA angles A, B, C [rad].

    .. math:: R = R_z(A) R_y(B) R_x(C)
    """
    return pin.rpy.rpyToMatrix(float(c), float(b), float(a))


def abc_from_rotation(R: np.ndarray) -> np.ndarray:
    """KUKA angles ``[A, B, C]`` [rad] of a rotation matrix, B in [-pi/2, pi/2]."""
    c, b, a = pin.rpy.matrixToRpy(np.asarray(R, dtype=float))
    return np.array([a, b, c])


def quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (ABB order, w first, w >= 0) of a rotation."""
    q = pin.Quaternion(np.asarray(R, dtype=float))
    q.normalize()
    wxyz = np.array([q.w, q.x, q.y, q.z])
    return wxyz if wxyz[0] >= 0.0 else -wxyz


def rotation_from_quaternion_wxyz(wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion given w first."""
    w, x, y, z = (float(v) for v in wxyz)
    q = pin.Quaternion(w, x, y, z)
    q.normalize()
    return q.toRotationMatrix()


def pose_from_xyzabc(xyz: np.ndarray, abc: np.ndarray) -> pin.SE3:
    """SE3 pose from a position [m] and KUKA angles [rad]."""
    return pin.SE3(rotation_from_abc(*abc), np.asarray(xyz, dtype=float).copy())


def xyzabc_from_pose(T: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and KUKA angles [rad] of an SE3 pose."""
    return T.translation.copy(), abc_from_rotation(T.rotation)


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit direction ``a`` onto unit direction ``b``.

    Rotates about :math:`a \\times b` by :math:`\\operatorname{atan2}(|a\\times b|, a\\cdot b)`.
    For opposite vectors any axis perpendicular to ``a`` is minimal; the one
    perpendicular to ``a`` and to the coordinate axis least aligned with ``a`` is used.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a = a / np.sqrt(a @ a)
    b = b / np.sqrt(b @ b)
    axis = pin.skew(a) @ b  # a x b
    s = np.sqrt(axis @ axis)
    angle = np.arctan2(s, float(a @ b))
    if s < 1e-15:
        if angle < 1.0:
            return np.eye(3)
        e = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = pin.skew(a) @ e
        s = np.sqrt(axis @ axis)
    return pin.exp3(axis / s * angle)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad] between vectors ``(..., 3)``, accurate for tiny angles.

    .. math:: \\angle(a, b) = \\operatorname{atan2}(|a \\times b|, a \\cdot b)
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about ``axis`` (any length): :math:`\\exp(\\theta\\,\\hat u)`."""
    axis = np.asarray(axis, dtype=float)
    return pin.exp3(axis / np.linalg.norm(axis) * float(angle))
