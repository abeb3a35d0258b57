"""What the elevator handler asks of the vision: where to press, in the arm's frame."""

from __future__ import annotations

import numpy as np

from robot_agent.vision.entry import detect_entry_button
from robot_agent.vision.geometry import locate
from robot_agent.vision.panel import reader_for
from robot_agent.vision.panel_answer import read_panel
from robot_agent.vision.panel_profile import ReadingProfile
from robot_agent.vision.settings import VisionSettings, default_settings


def entry_button_xyz(
    bgr: np.ndarray, depth: np.ndarray | None, settings: VisionSettings | None = None
) -> np.ndarray | None:
    """Arm-frame position (metres) of the entry button in this frame, or None (3.4.1)."""
    settings = settings or default_settings()
    detection = detect_entry_button(bgr, "hsl", settings)
    if detection is None:
        return None
    found = locate(*detection.center_px, depth, settings)
    return None if found is None else found[1]


def floor_button_xyz(
    bgr: np.ndarray,
    depth: np.ndarray | None,
    label: str,
    mirrored: bool = True,
    settings: VisionSettings | None = None,
    profile: ReadingProfile | None = None,
) -> np.ndarray | None:
    """Arm-frame position of the `label` floor button on the cabin panel, or None (3.4.2).

    The default reading (`panel_answer.read_panel`): an answer only when it is confident,
    with the elevator's panel `profile` where there is one. The arm camera streams mirror
    images, as the Kinect of the paper does.
    """
    answer = read_panel(reader_for(settings), bgr, label, profile, mirrored, depth)
    if answer.match is None or answer.match.xyz_arm_m is None:
        return None
    return np.asarray(answer.match.xyz_arm_m, dtype=float)
