"""Conversions between avos's world frame (ENU, yaw CCW from +x, degrees) and AirSim's NED."""
from __future__ import annotations

import math

from avos_core.types import Pose, normalize_yaw


def ned_to_enu(x: float, y: float, z: float) -> tuple[float, float, float]:
    """AirSim NED (x north, y east, z down) to ENU (x east, y north, z up)."""
    return (float(y), float(x), -float(z))


def enu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    return (float(y), float(x), -float(z))


def ned_yaw_to_enu(yaw_deg: float) -> float:
    """NED yaw (clockwise from north) to ENU yaw (counter-clockwise from east), degrees."""
    return normalize_yaw(90.0 - yaw_deg)


def enu_yaw_to_ned(yaw_deg: float) -> float:
    return normalize_yaw(90.0 - yaw_deg)


def pose_from_ned(x: float, y: float, z: float, yaw_deg: float, pitch_deg: float = 0.0) -> Pose:
    e = ned_to_enu(x, y, z)
    return Pose(e[0], e[1], e[2], ned_yaw_to_enu(yaw_deg), pitch_deg)


def pose_to_ned(pose: Pose) -> tuple[float, float, float, float, float]:
    """(x, y, z, yaw_deg, pitch_deg) in NED."""
    n = enu_to_ned(pose.x, pose.y, pose.z)
    return (*n, enu_yaw_to_ned(pose.yaw), pose.pitch)


# --- orientations and the UE5 axis flip (used by the AirSim adapter) -------------------------

def ned_quaternion(yaw_deg: float, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the NED body rotation yaw (about down), then pitch (about right), then roll.

    Positive pitch raises the nose, as in avos; NED yaw is clockwise from north seen from above.
    """
    h = [math.radians(a) / 2.0 for a in (yaw_deg, pitch_deg, roll_deg)]
    cy, sy, cp, sp, cr, sr = math.cos(h[0]), math.sin(h[0]), math.cos(h[1]), math.sin(h[1]), math.cos(h[2]), math.sin(h[2])
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def ned_yaw_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """NED yaw and pitch (degrees) of the body x axis (forward) of a (w, x, y, z) rotation."""
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    fx, fy, fz = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)
    return normalize_yaw(math.degrees(math.atan2(fy, fx))), math.degrees(math.asin(max(-1.0, min(1.0, -fz))))


def flip_yz(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Negate y and z: the inversion some UE5 AirSim builds apply (a 180 degree turn about x, its own inverse)."""
    return (float(x), -float(y), -float(z))


def flip_yz_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """A rotation expressed in the y/z-flipped frame (conjugation by the flip); its own inverse."""
    return (float(w), float(x), -float(y), -float(z))
