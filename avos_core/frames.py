"""Conversions between avos's world frame (ENU, yaw CCW from +x, degrees) and AirSim's NED."""
from __future__ import annotations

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
