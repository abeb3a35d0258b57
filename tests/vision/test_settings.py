"""VisionSettings from the environment."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from robot_agent.vision.settings import VisionSettings


def test_environment_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LABFLEET_VISION_HUE_MIN", "50")
    monkeypatch.setenv("LABFLEET_VISION_FLOOR_ALIASES", '{"G": ["EG"]}')
    settings = VisionSettings()
    assert settings.hue_min == 50 and settings.floor_aliases == {"G": ["EG"]}


def test_camera_to_arm_must_be_a_homogeneous_4x4() -> None:
    with pytest.raises(ValidationError):
        VisionSettings(camera_to_arm=[[1.0, 0.0, 0.0]])
    with pytest.raises(ValidationError):
        VisionSettings(camera_to_arm=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 1]])
