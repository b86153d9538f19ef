"""Rigid transforms between the request's frame and the table frame, in plain Python.

tf2 looks a transform up; this applies it. A :class:`Transform` maps a point given in
a source frame into a target frame, ``p_target = R(rotation) p_source + translation``,
the convention of ``tf2_ros.Buffer.lookup_transform(target, source, ...)``. Quaternions
are ``(x, y, z, w)``, as in ROS and on the service's wire.

    >>> quarter_turn = Transform((1.0, 0.0, 0.0), yaw_rotation(math.pi / 2))
    >>> [round(v, 9) for v in quarter_turn.point((0.1, 0.0, 0.0))]
    [1.0, 0.1, 0.0]
    >>> [round(v, 9) for v in quarter_turn.inverse().point((1.0, 0.1, 0.0))]
    [0.1, 0.0, 0.0]
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

Vec3 = Tuple[float, float, float]
Quat = Tuple[float, float, float, float]

IDENTITY_ROTATION: Quat = (0.0, 0.0, 0.0, 1.0)


def normalised(q: Sequence[float]) -> Quat:
    """``q`` scaled to unit length; a zero quaternion raises ValueError."""
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 1e-12:
        raise ValueError("a zero quaternion is not a rotation")
    return (x / norm, y / norm, z / norm, w / norm)


def multiply(a: Sequence[float], b: Sequence[float]) -> Quat:
    """The rotation ``a`` after ``b`` (Hamilton product ``a ⊗ b``)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """The vector ``v`` rotated by the unit quaternion ``q``."""
    qx, qy, qz, qw = q
    vx, vy, vz = v
    # v' = v + 2 w (u × v) + 2 u × (u × v), with u the vector part of q
    cx, cy, cz = qy * vz - qz * vy, qz * vx - qx * vz, qx * vy - qy * vx
    ccx, ccy, ccz = qy * cz - qz * cy, qz * cx - qx * cz, qx * cy - qy * cx
    return (vx + 2.0 * (qw * cx + ccx), vy + 2.0 * (qw * cy + ccy), vz + 2.0 * (qw * cz + ccz))


def yaw(q: Sequence[float]) -> float:
    """The heading (rotation about z) of ``q``, in radians."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_rotation(angle: float) -> Quat:
    """The rotation by ``angle`` radians about z."""
    return (0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0))


class Transform:
    """A rigid transform from a source frame into a target frame (immutable)."""

    __slots__ = ("rotation", "translation")

    def __init__(
        self,
        translation: Sequence[float] = (0.0, 0.0, 0.0),
        rotation: Sequence[float] = IDENTITY_ROTATION,
    ) -> None:
        tx, ty, tz = (float(v) for v in translation)
        self.translation: Vec3 = (tx, ty, tz)
        self.rotation: Quat = normalised(rotation)

    def __repr__(self) -> str:
        return f"Transform(translation={self.translation!r}, rotation={self.rotation!r})"

    @property
    def is_identity(self) -> bool:
        return self.translation == (0.0, 0.0, 0.0) and self.rotation == IDENTITY_ROTATION

    def point(self, p: Sequence[float]) -> Vec3:
        """A point of the source frame in the target frame."""
        rx, ry, rz = rotate(self.rotation, p)
        tx, ty, tz = self.translation
        return (rx + tx, ry + ty, rz + tz)

    def orientation(self, q: Sequence[float]) -> Quat:
        """An orientation given in the source frame, in the target frame."""
        if self.rotation == IDENTITY_ROTATION:
            return normalised(q)
        return normalised(multiply(self.rotation, q))

    def inverse(self) -> Transform:
        """The transform from the target frame back into the source frame."""
        x, y, z, w = self.rotation
        conjugate = (-x, -y, -z, w)
        tx, ty, tz = rotate(conjugate, self.translation)
        return Transform((-tx, -ty, -tz), conjugate)


IDENTITY = Transform()
