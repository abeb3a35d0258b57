"""Buttons in photographs of real panels: a small detector network trained on photographs.

The paper's candidate search (`panel.py`: Hough circles, label places beside or on them)
suits the rendered cabin panels; real panels (the elevator-panels photographs) have round,
square and rounded buttons, lit rings and plain faces, and the classical proposers found
too few of them. This detector is a fully convolutional net that scores, on a grid of
stride 4, how likely each cell holds a button's centre and regresses the button's size
there (CenterNet-like). It is trained on the photographs' `train/` split (`training/`) and
runs in onnxruntime; its weights ship in `robot_agent/vision/models/`.

The label on each detected button is read by the OCR engine with a recogniser fine-tuned on
the same photographs (`PANEL_RECOGNISER`), from `button_crop`. Preprocessing lives here
and is imported by the training script, so that the two cannot disagree.
"""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np

from robot_agent.vision.onnx_session import open_session

MODEL_DIR = Path(__file__).with_name("models")
DETECTOR_FILE = "panel_button_detector.onnx"
PANEL_RECOGNISER = MODEL_DIR / "panel_label_recogniser.onnx"

DETECTOR_STRIDE = 4
DETECTOR_MULTIPLE = 16  # the detector's input sides must be multiples of this
CROP_MARGIN = 0.1  # of the box side, each side: the recogniser sees the whole face

Box = tuple[float, float, float, float]  # x, y, w, h in pixels


def detector_input(bgr: np.ndarray) -> np.ndarray:
    """The detector's input: (1, 3, H, W) float32 in [-0.5, 0.5], zero-padded to a multiple."""
    h, w = bgr.shape[:2]
    image = bgr.astype(np.float32) / 255.0 - 0.5
    image = np.pad(image, ((0, -h % DETECTOR_MULTIPLE), (0, -w % DETECTOR_MULTIPLE), (0, 0)))
    return image.transpose(2, 0, 1)[None]


def button_crop(image: np.ndarray, box: Box, margin: float = CROP_MARGIN) -> np.ndarray:
    """The part of the frame the recogniser reads for one button: its box and a margin."""
    x, y, w, h = box
    height, width = image.shape[:2]
    x0 = max(0, round(x - margin * w))
    y0 = max(0, round(y - margin * h))
    x1 = min(width, round(x + w * (1 + margin)))
    y1 = min(height, round(y + h * (1 + margin)))
    return image[y0 : max(y1, y0 + 1), x0 : max(x1, x0 + 1)]


def decode_detections(
    output: np.ndarray, min_score: float, max_buttons: int, image_shape: tuple[int, int]
) -> list[tuple[Box, float]]:
    """Peaks of the centre heatmap (3x3 local maxima) as boxes with their scores, best first.

    `output` is the detector's (5, H/4, W/4) map: centre logit, sub-cell offset x/y, and
    log width/height in pixels.
    """
    heat = 1.0 / (1.0 + np.exp(-output[0]))
    peaks = (heat == cv2.dilate(heat, np.ones((3, 3), np.uint8))) & (heat >= min_score)
    ys, xs = np.nonzero(peaks)
    order = np.argsort(-heat[ys, xs])[:max_buttons]
    height, width = image_shape
    boxes = []
    for i in order:
        gy, gx = ys[i], xs[i]
        cx = (gx + output[1, gy, gx]) * DETECTOR_STRIDE
        cy = (gy + output[2, gy, gx]) * DETECTOR_STRIDE
        w, h = np.exp(np.clip(output[3:5, gy, gx], 0.0, 7.0))
        if 0 <= cx < width and 0 <= cy < height:
            boxes.append(((cx - w / 2, cy - h / 2, float(w), float(h)), float(heat[gy, gx])))
    return boxes


class ButtonDetector:
    """The detector network, loaded once (lazily, thread-safely) from `model_dir`."""

    def __init__(self, model_dir: Path = MODEL_DIR, threads: int = 2) -> None:
        self.model_dir = model_dir
        self.threads = threads
        self._lock = threading.Lock()
        self._session = None

    def _load(self):
        if self._session is None:
            with self._lock:
                if self._session is None:
                    self._session = open_session(self.model_dir / DETECTOR_FILE, self.threads)
        return self._session

    def maps(self, bgr: np.ndarray) -> np.ndarray:
        """The raw (5, H/4, W/4) output for a BGR frame (see `decode_detections`)."""
        return self._load().run(None, {"image": detector_input(bgr)})[0][0]

    def detect(
        self, bgr: np.ndarray, min_score: float = 0.25, max_buttons: int = 120
    ) -> list[tuple[Box, float]]:
        """Button boxes (x, y, w, h) in a BGR frame with the detector's score, best first."""
        return decode_detections(self.maps(bgr), min_score, max_buttons, bgr.shape[:2])


_shared: ButtonDetector | None = None
_shared_lock = threading.Lock()


def shared_detector() -> ButtonDetector:
    """The process-wide detector (its session is loaded on first use)."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = ButtonDetector()
        return _shared
