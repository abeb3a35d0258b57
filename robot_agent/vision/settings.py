"""Vision settings: one `VisionSettings` class, read from `LABFLEET_VISION_*` variables."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

# A Kinect-like RGB camera at 640x480 (paper 3.4.1 (a)); fx = fy, principal point at the centre.
KINECT_FX = 525.0
KINECT_FY = 525.0
KINECT_CX = 319.5
KINECT_CY = 239.5

# Camera frame: x right, y down, z forward (optical). Arm frame: x forward, y left, z up,
# origin at the robot centre on the floor (the frame of `ARM PRESS`). 3.4.1 (h). The arm
# camera in its look pose: level, looking ahead, 20 cm ahead of the robot centre, 50 cm to
# its right and 1.0 m above the floor, so that from the elevator entry point it sees the
# hall button (0.65 m right of the door, 1.1 m high) and from the cabin node the panel,
# both within the arm's reach. The simulator mounts its camera exactly here.
DEFAULT_CAMERA_TO_ARM: list[list[float]] = [
    [0.0, 0.0, 1.0, 0.20],
    [-1.0, 0.0, 0.0, -0.50],
    [0.0, -1.0, 0.0, 1.00],
    [0.0, 0.0, 0.0, 1.0],
]


class VisionSettings(BaseSettings):
    """Thresholds, camera model and label aliases of the elevator vision (env `LABFLEET_VISION_`).

    Hue is in OpenCV's HLS scale (0..180), lightness and saturation in 0..255.
    """

    model_config = SettingsConfigDict(env_prefix="LABFLEET_VISION_", extra="ignore")

    # 3.4.1 (c): the landmark colour band in HLS (a saturated green frame by default).
    hue_min: int = Field(40, ge=0, le=180)
    hue_max: int = Field(85, ge=0, le=180)
    saturation_min: int = Field(90, ge=0, le=255)
    lightness_min: int = Field(25, ge=0, le=255)
    lightness_max: int = Field(235, ge=0, le=255)
    # The RGB baseline: the green channel must lead red and blue by this margin and be bright.
    rgb_green_min: int = Field(120, ge=0, le=255)
    rgb_margin: int = Field(60, ge=0, le=255)
    # 3.4.1 (e)-(f): candidate size (pixels of the bounding box side) and squareness.
    landmark_side_min_px: int = Field(40, ge=1)
    landmark_side_max_px: int = Field(400, ge=1)
    landmark_aspect_tolerance: float = Field(0.2, gt=0.0, lt=1.0)
    landmark_fill_min: float = Field(0.25, gt=0.0, le=1.0)
    landmark_fill_max: float = Field(0.8, gt=0.0, le=1.0)
    # Camera intrinsics for 640x480 frames.
    fx: float = KINECT_FX
    fy: float = KINECT_FY
    cx: float = KINECT_CX
    cy: float = KINECT_CY
    depth_window_px: int = Field(5, ge=1, description="side of the median-depth window")
    depth_min_m: float = 0.3
    depth_max_m: float = 4.0
    camera_to_arm: list[list[float]] = Field(default_factory=lambda: DEFAULT_CAMERA_TO_ARM)
    # 3.4.2: panel buttons and their labels. Aliases map a canonical floor label to the
    # other ways a building writes it (per building; the ground floor by default).
    floor_aliases: dict[str, list[str]] = Field(
        default_factory=lambda: {"G": ["0", "E", "EG", "GF"]}
    )
    ocr_min_score: float = Field(0.6, ge=0.0, le=1.0, description="reject weaker label reads")
    # Photographs (layout "faces"): the minimum score of a label read on a detected button.
    # Chosen on the held-out tenth of elevator-panels train/ (see training/README.md) as the
    # lowest cut (in steps of 0.05) with at most 1.4 % wrong buttons there (0.7: 1.5 %;
    # 0.75: 1.3 %, 1.0 % fewer hits): a missed button falls back to calling the car by AEC,
    # a wrong one rides to a wrong floor.
    photo_min_score: float = Field(0.75, ge=0.0, le=1.0)
    # Photographs: place floor numbers nobody read between confident reads by the panel's
    # layout (panel_layout.py; 1.5 % more hits on valid/, no more wrong buttons). Off for
    # a building whose panels skip or reorder numbers oddly.
    photo_layout: bool = True
    # Photographs: a floor still unanswered goes to the one button whose crop most likely
    # shows its label (likeliest_button.py), where that button stands out.
    photo_label_probability: bool = True
    # The default reading (`panel_answer.py`, layout "auto"): the score each pipeline's
    # answer needs, without and with the elevator's panel profile (a posterior over its
    # labels), and how close a second button's read of the same label may come to the
    # best (cabin pipeline) before the panel counts as ambiguous. Chosen by
    # benchmarks/vision_calibrate.py on the held-out tenth of the photographs' train/
    # split and on tuning seeds of the rendered panels: the cuts with the most hits and
    # at most 0.8 % wrong buttons on each kind of frame (docs/vision.md).
    # No profile (held-out photographs 60.1 % hit / 0.75 % wrong, rendered tuning panels
    # 95.7 % / 0.00 % and 92.1 % / 0.00 %):
    auto_faces_min: float = Field(0.95, ge=0.0, le=1.0)
    auto_cabin_min: float = Field(0.7, ge=0.0, le=1.0)
    # With a profile (held-out photographs 63.9 % / 0.97 %, rendered tuning panels
    # 98.3 % / 0.00 % and 95.5 % / 0.00 %): within 1.0 % wrong, since no cut keeps the
    # cabin pipeline within 0.8 % on the photographs (it would lose a quarter of the
    # rendered panels' hits).
    auto_faces_vocab_min: float = Field(0.95, ge=0.0, le=1.0)
    auto_cabin_vocab_min: float = Field(0.95, ge=0.0, le=1.0)
    auto_ambiguity: float = Field(0.8, gt=0.0, le=1.0)
    max_image_pixels: int = Field(40_000_000, ge=1, description="refuse larger images")
    max_file_bytes: int = Field(50_000_000, ge=1)

    @field_validator("camera_to_arm")
    @classmethod
    def _is_rigid_4x4(cls, value: list[list[float]]) -> list[list[float]]:
        matrix = np.asarray(value, dtype=float)
        if matrix.shape != (4, 4):
            raise ValueError("camera_to_arm must be a 4x4 matrix")
        if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError("camera_to_arm's last row must be [0, 0, 0, 1]")
        return value

    def camera_to_arm_matrix(self) -> np.ndarray:
        """The 4x4 homogeneous camera->arm transform as a float array."""
        return np.asarray(self.camera_to_arm, dtype=float)


@lru_cache(maxsize=1)
def default_settings() -> VisionSettings:
    """The settings read once from the environment (shared by callers that pass none)."""
    return VisionSettings()
