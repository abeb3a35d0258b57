"""Pixels and depth to 3D points, camera frame to arm frame, and the calibration between them.

Paper 3.4.1 (g)-(h): map the button's pixel and depth to X, Y, Z, then into the arm's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_agent.vision.settings import VisionSettings


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera: focal lengths and principal point in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_settings(cls, settings: VisionSettings) -> Intrinsics:
        return cls(settings.fx, settings.fy, settings.cx, settings.cy)

    def scaled_to(self, width: int, height: int, base: tuple[int, int] = (640, 480)) -> Intrinsics:
        """The same camera at another resolution (intrinsics are given for 640x480)."""
        sx, sy = width / base[0], height / base[1]
        return Intrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5
        )


def pixel_to_camera(u: float, v: float, depth_m: float, intrinsics: Intrinsics) -> np.ndarray:
    """The camera-frame point (x right, y down, z forward, metres) seen at pixel (u, v).

    `depth_m` is the z distance along the optical axis, as depth cameras report it.
    """
    x = (u - intrinsics.cx) * depth_m / intrinsics.fx
    y = (v - intrinsics.cy) * depth_m / intrinsics.fy
    return np.array([x, y, depth_m], dtype=float)


def median_depth(
    depth: np.ndarray,
    u: float,
    v: float,
    window_px: int = 5,
    valid_range_m: tuple[float, float] = (0.3, 4.0),
) -> float | None:
    """The median of the valid depths in a window around (u, v), or None if there are none.

    Depth cameras drop pixels (0 or NaN) and speckle at edges, so one pixel is not trusted.
    Accepts metres (float) or millimetres (uint16, as Kinect drivers deliver).
    """
    if depth.ndim != 2:
        raise ValueError(f"depth must be a 2D array, got shape {depth.shape}")
    scale = 0.001 if np.issubdtype(depth.dtype, np.integer) else 1.0
    half = max(window_px // 2, 0)
    ui, vi = round(u), round(v)
    height, width = depth.shape
    patch = depth[
        max(vi - half, 0) : min(vi + half + 1, height),
        max(ui - half, 0) : min(ui + half + 1, width),
    ]
    values = patch.astype(float).ravel() * scale
    low, high = valid_range_m
    values = values[np.isfinite(values) & (values >= low) & (values <= high)]
    if values.size == 0:
        return None
    return float(np.median(values))


def camera_to_arm(xyz: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Apply the 4x4 camera->arm transform to one point (3,) or many points (N, 3)."""
    points = np.asarray(xyz, dtype=float)
    single = points.ndim == 1
    points = np.atleast_2d(points)
    moved = points @ transform[:3, :3].T + transform[:3, 3]
    return moved[0] if single else moved


def calibrate_camera_to_arm(camera_pts: np.ndarray, arm_pts: np.ndarray) -> np.ndarray:
    """The rigid 4x4 transform T minimising sum |T·camera - arm|² over point pairs (Kabsch).

    Needs at least three non-collinear pairs, e.g. the arm's tool tip touched to markers
    the camera sees (3.4.1 (h)). Raises ValueError for fewer or degenerate pairs.
    """
    cam = np.asarray(camera_pts, dtype=float)
    arm = np.asarray(arm_pts, dtype=float)
    if cam.shape != arm.shape or cam.ndim != 2 or cam.shape[1] != 3:
        raise ValueError("camera_pts and arm_pts must both be (N, 3)")
    if cam.shape[0] < 3:
        raise ValueError("calibration needs at least 3 point pairs")
    cam_mean, arm_mean = cam.mean(axis=0), arm.mean(axis=0)
    cam_c, arm_c = cam - cam_mean, arm - arm_mean
    if np.linalg.matrix_rank(cam_c, tol=1e-9) < 2:
        raise ValueError("calibration points are collinear")
    u, _, vt = np.linalg.svd(cam_c.T @ arm_c)
    # Guard against a reflection: the result must be a proper rotation (det = +1).
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = arm_mean - rotation @ cam_mean
    return transform


def locate(
    u: float,
    v: float,
    depth: np.ndarray | None,
    settings: VisionSettings,
    mirrored: bool = False,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(camera xyz, arm xyz) of pixel (u, v) from a depth frame, or None without valid depth.

    With `mirrored`, (u, v) and the depth frame are of a mirrored stream (3.4.2): depth is
    read where given, and the point is back-projected from the unmirrored column.
    """
    if depth is None:
        return None
    z = median_depth(
        depth, u, v, settings.depth_window_px, (settings.depth_min_m, settings.depth_max_m)
    )
    if z is None:
        return None
    intrinsics = Intrinsics.from_settings(settings).scaled_to(depth.shape[1], depth.shape[0])
    if mirrored:
        u = depth.shape[1] - 1 - u
    cam = pixel_to_camera(u, v, z, intrinsics)
    return cam, camera_to_arm(cam, settings.camera_to_arm_matrix())
