"""Where the simulated arm camera is, and where the wall it looks at is, as 4x4 poses.

The camera is mounted where the agent's default calibration says it is:
`robot_agent.vision.settings.DEFAULT_CAMERA_TO_ARM` is the camera's pose in the arm frame
(origin at the robot centre on the floor, x forward, y left, z up; the frame of
`ARM PRESS`). A frame is rendered from the camera's true pose (the robot's true pose times
that mount), so a button detected in it and mapped to the arm frame with the same
transform lands where the simulator checks the press, whatever the robot's pose error.

Frames used here: world (building frame, z up from the floor), arm (the robot's), camera
(x right, y down, z forward, optical) and wall (origin at a point on a wall, x right and
y down as seen by a viewer facing the wall, z into the wall; what `sim.panel_render` takes).
"""

from __future__ import annotations

import math

import numpy as np

from robot_agent.vision.settings import DEFAULT_CAMERA_TO_ARM

CAMERA_TO_ARM = np.asarray(DEFAULT_CAMERA_TO_ARM, dtype=float)
# The camera must look at a wall at least this squarely (cosine between the optical axis
# and the wall's normal) and see its origin this far ahead to get an image of it.
MIN_FACING_COS = math.cos(math.radians(75.0))
MIN_AHEAD_M = 0.1


def arm_to_world(x: float, y: float, theta_deg: float) -> np.ndarray:
    """The arm frame of a robot at (x, y, theta) as a pose in the world frame."""
    a = math.radians(theta_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def wall_to_world(x: float, y: float, z: float, facing_deg: float) -> np.ndarray:
    """A wall frame at world point (x, y, z) on a wall that a viewer facing `facing_deg` sees.

    x points to the viewer's right, y down, z along the facing direction (into the wall).
    """
    a = math.radians(facing_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array(
        [[s, 0.0, c, x], [-c, 0.0, s, y], [0.0, -1.0, 0.0, z], [0.0, 0.0, 0.0, 1.0]],
    )


def camera_from_wall(
    robot_x: float,
    robot_y: float,
    robot_theta: float,
    wall: np.ndarray,
    camera_to_arm: np.ndarray = CAMERA_TO_ARM,
) -> np.ndarray:
    """The wall frame (4x4 world pose) in the camera frame of a robot at its true pose."""
    camera_to_world = arm_to_world(robot_x, robot_y, robot_theta) @ camera_to_arm
    return np.linalg.inv(camera_to_world) @ wall


def sees(camera_from_wall_pose: np.ndarray) -> bool:
    """Whether the camera faces the wall (its origin ahead, the wall not seen edge-on)."""
    ahead = camera_from_wall_pose[2, 3] > MIN_AHEAD_M
    # The wall's z axis points away from the viewer; the optical axis is the camera's z.
    return bool(ahead and camera_from_wall_pose[2, 2] > MIN_FACING_COS)
