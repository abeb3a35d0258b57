"""Pixels and depth to xyz, camera to arm, and the calibration from point pairs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_agent.vision.geometry import (
    Intrinsics,
    calibrate_camera_to_arm,
    camera_to_arm,
    median_depth,
    pixel_to_camera,
)
from robot_agent.vision.settings import DEFAULT_CAMERA_TO_ARM

K = Intrinsics(525.0, 525.0, 319.5, 239.5)


def test_principal_point_is_on_the_optical_axis() -> None:
    assert pixel_to_camera(319.5, 239.5, 0.5, K) == pytest.approx([0.0, 0.0, 0.5])


def test_pixel_to_camera_inverts_projection() -> None:
    point = np.array([0.1, -0.05, 0.55])
    u = K.fx * point[0] / point[2] + K.cx
    v = K.fy * point[1] / point[2] + K.cy
    assert pixel_to_camera(u, v, point[2], K) == pytest.approx(point)


def test_median_depth_ignores_dropouts_and_reads_millimetres() -> None:
    depth = np.full((10, 10), 0.5, np.float32)
    depth[4:6, 4:6] = 0.0
    assert median_depth(depth, 5, 5) == pytest.approx(0.5)
    assert median_depth((depth * 1000).astype(np.uint16), 5, 5) == pytest.approx(0.5)
    assert median_depth(np.zeros((10, 10), np.float32), 5, 5) is None


def test_camera_to_arm_with_the_default_mounting() -> None:
    transform = np.array(DEFAULT_CAMERA_TO_ARM)
    # 50 cm straight ahead of the camera is 70 cm ahead of the robot centre, 50 cm to its
    # right, 1.0 m above the floor; 10 cm to the camera's right and up is 10 cm more of each.
    assert camera_to_arm(np.array([0.0, 0.0, 0.5]), transform) == pytest.approx([0.70, -0.5, 1.0])
    assert camera_to_arm(np.array([0.1, -0.1, 0.5]), transform) == pytest.approx([0.7, -0.6, 1.1])


def _rotation(a: float, b: float, c: float) -> np.ndarray:
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    return rz @ ry @ rx


angles = st.floats(-3.1, 3.1)


@settings(max_examples=30, deadline=None)
@given(angles, angles, angles, st.integers(0, 10_000))
def test_calibration_recovers_a_rigid_transform(a: float, b: float, c: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = np.eye(4)
    truth[:3, :3] = _rotation(a, b, c)
    truth[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    cam = rng.uniform(-0.3, 0.3, (8, 3)) + np.array([0.0, 0.0, 0.6])
    arm = camera_to_arm(cam, truth)
    assert calibrate_camera_to_arm(cam, arm) == pytest.approx(truth, abs=1e-8)


def test_calibration_is_least_squares_under_noise() -> None:
    rng = np.random.default_rng(1)
    truth = np.array(DEFAULT_CAMERA_TO_ARM)
    cam = rng.uniform(-0.3, 0.3, (40, 3)) + np.array([0.0, 0.0, 0.6])
    arm = camera_to_arm(cam, truth) + rng.normal(0, 0.002, (40, 3))
    estimate = calibrate_camera_to_arm(cam, arm)
    assert np.abs(camera_to_arm(cam, estimate) - camera_to_arm(cam, truth)).max() < 0.003


def test_calibration_refuses_too_few_or_collinear_points() -> None:
    with pytest.raises(ValueError):
        calibrate_camera_to_arm(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(ValueError):
        calibrate_camera_to_arm(line, line)


def test_locate_in_a_mirrored_stream_back_projects_the_unmirrored_column() -> None:
    from robot_agent.vision.geometry import locate
    from robot_agent.vision.settings import VisionSettings

    settings = VisionSettings()
    depth = np.full((480, 640), 0.5, np.float32)
    plain = locate(100.0, 240.0, depth, settings)
    mirrored = locate(639.0 - 100.0, 240.0, depth, settings, mirrored=True)
    assert plain is not None and mirrored is not None
    assert mirrored[0] == pytest.approx(plain[0])
