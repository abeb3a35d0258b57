"""The destination floor's button on the cabin panel, found by reading its label (3.4.2).

Pipeline: grayscale, contrast stretch, adaptive threshold in both polarities, label
candidates by character size (grouped into words), inverted to dark-on-light, flipped when
the stream is mirrored, OCR of each candidate (batched, recogniser only), label match with
aliases, then the button: the label is left of it (ADA) or on it.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.geometry import locate
from robot_agent.vision.labels import LabelMatcher
from robot_agent.vision.ocr import OcrEngine, TextRead, shared_engine
from robot_agent.vision.settings import VisionSettings, default_settings

Box = tuple[int, int, int, int]  # x, y, w, h
Layout = Literal["auto", "left", "on"]
Proposals = Literal["components", "detector", "both"]


@dataclass(frozen=True)
class LabelCandidate:
    """A region that may hold a label; `bright_text` if it is light text on a dark ground."""

    bbox: Box
    bright_text: bool
    source: Literal["components", "detector"] = "components"


@dataclass(frozen=True)
class PanelMatch:
    """The wanted floor's button: pixel box and centre (in the input frame), what was read."""

    center_px: tuple[float, float]
    bbox: Box
    text: str
    score: float
    label_bbox: Box
    xyz_camera_m: tuple[float, float, float] | None = None
    xyz_arm_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class PanelStages:
    """Intermediate images of one run, for pictures and debugging."""

    stretched: np.ndarray
    dark_mask: np.ndarray
    bright_mask: np.ndarray
    candidates: list[LabelCandidate]
    reads: list[TextRead]


def stretch_contrast(gray: np.ndarray) -> np.ndarray:
    """Map the 1st..99th intensity percentiles to 0..255 (robust to a few specular pixels)."""
    low, high = np.percentile(gray, (1, 99))
    if high - low < 1:
        return gray.copy()
    scale = 255.0 / (high - low)
    return cv2.convertScaleAbs(gray, alpha=scale, beta=-low * scale)


def _block_size(height: int) -> int:
    return max(15, (height // 12) | 1)


def text_masks(stretched: np.ndarray, c: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(dark-text mask, bright-text mask) by adaptive threshold: local, so uneven light is fine.

    A small median blur first keeps sensor noise (amplified by the stretch) out of the masks.
    """
    block = _block_size(stretched.shape[0])
    stretched = cv2.medianBlur(stretched, 3)
    dark = cv2.adaptiveThreshold(
        stretched, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, c
    )
    bright = cv2.adaptiveThreshold(
        stretched, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY, block, c
    )
    return dark, bright


def _character_boxes(mask: np.ndarray, min_h: int, max_h: int) -> list[Box]:
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    boxes: list[Box] = []
    for index in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[index])
        # Up to 3.5 h wide: thick characters of a word often touch and form one component.
        if not (min_h <= h <= max_h) or w > 3.5 * h or w < 0.08 * h:
            continue
        fill = area / float(w * h)
        if fill < 0.12 or fill > 0.9:
            continue
        if 0.85 <= w / h <= 1.18:
            # A button's ring outline has an empty middle; a "G" or "8" does not.
            middle = labels[y + h // 4 : y + h - h // 4, x + w // 4 : x + w - w // 4] == index
            if middle.mean() < 0.03:
                continue
        boxes.append((x, y, w, h))
    return boxes


def _group_words(chars: list[Box], max_chars: int = 4) -> list[Box]:
    """Join characters of similar height on one line with small gaps into word boxes."""
    chars = sorted(chars)
    used = [False] * len(chars)
    words: list[Box] = []
    for i, (x, y, w, h) in enumerate(chars):
        if used[i]:
            continue
        x0, y0, x1, y1, n = x, y, x + w, y + h, 1
        used[i] = True
        for j in range(i + 1, len(chars)):
            if used[j] or n >= max_chars:
                continue
            cx, cy, cw, ch = chars[j]
            height = max(y1 - y0, ch)
            if cx - x1 > 0.6 * height:
                continue
            if cx < x1 - 0.3 * cw or (x1 - x0) + cw > 3.5 * height:
                continue
            overlap = min(y1, cy + ch) - max(y0, cy)
            if overlap < 0.6 * min(y1 - y0, ch) or max(ch, y1 - y0) > 1.6 * min(ch, y1 - y0):
                continue
            x1, y0, y1 = max(x1, cx + cw), min(y0, cy), max(y1, cy + ch)
            used[j] = True
            n += 1
        words.append((x0, y0, x1 - x0, y1 - y0))
        if n > 1:  # the first character alone is a candidate too ("1" vs "1A" mistakes)
            words.append((x, y, w, h))
    return words


def component_candidates(
    dark: np.ndarray, bright: np.ndarray, max_candidates: int = 80
) -> list[LabelCandidate]:
    """Label candidates from both threshold polarities, selected by character size."""
    height = dark.shape[0]
    min_h, max_h = max(6, int(0.02 * height)), int(0.2 * height)
    found: list[LabelCandidate] = []
    for mask, bright_text in ((dark, False), (bright, True)):
        for box in _group_words(_character_boxes(mask, min_h, max_h)):
            found.append(LabelCandidate(box, bright_text))
    # Larger candidates first: small specks are the likeliest noise.
    found.sort(key=lambda c: -c.bbox[3])
    return found[:max_candidates]


def _crop(stretched: np.ndarray, candidate: LabelCandidate, pad_ratio: float = 0.3) -> np.ndarray:
    x, y, w, h = candidate.bbox
    pad = max(2, int(pad_ratio * h))
    height, width = stretched.shape
    crop = stretched[
        max(0, y - pad) : min(height, y + h + pad), max(0, x - pad) : min(width, x + w + pad)
    ]
    # 3.4.2: invert bright text so the recogniser always sees dark text on a light ground.
    return 255 - crop if candidate.bright_text else crop


def _button_boxes(dark: np.ndarray, bright: np.ndarray, min_side: int) -> list[Box]:
    """Square-ish blobs big enough to be buttons (ring outlines or lit faces)."""
    boxes: list[Box] = []
    for mask in (dark, bright):
        count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for x, y, w, h, _area in stats[1:count]:
            if min(w, h) >= min_side and 0.75 <= w / h <= 1.33:
                boxes.append((int(x), int(y), int(w), int(h)))
    return boxes


def _contains(outer: Box, inner: Box) -> bool:
    ox, oy, ow, oh = outer
    ix, iy, iw, ih = inner
    return ox <= ix and oy <= iy and ix + iw <= ox + ow and iy + ih <= oy + oh


def _right_of(label: Box, buttons: list[Box]) -> Box | None:
    """ADA: the nearest button right of the label on its line, within a few label heights."""
    x, y, w, h = label
    cy = y + h / 2
    right = [
        b
        for b in buttons
        if b[0] >= x + w - 0.2 * h
        and b[0] - (x + w) <= 3.5 * h
        and abs(b[1] + b[3] / 2 - cy) <= 0.6 * h
        and 1.1 * h <= b[3] <= 4.5 * h
    ]
    return min(right, key=lambda b: b[0]) if right else None


def _around(label: Box, buttons: list[Box]) -> Box | None:
    """The smallest button-sized blob that encloses the label (a label on the button)."""
    _, _, w, h = label
    around = [
        b for b in buttons if _contains(b, label) and 1.3 * h <= b[3] <= 4.5 * h and b[2] >= 1.2 * w
    ]
    return min(around, key=lambda b: b[2] * b[3]) if around else None


def locate_button(label: Box, buttons: list[Box], layout: Layout) -> Box | None:
    """The button that belongs to a label box: right of it ("left", ADA) or around it ("on").

    "auto" tries the ADA place first (a label on a button has no button that close to its
    right: the next column is further away), then a button around the label, else the
    label's own box. "left" gives None when no button is found; "on" falls back to the label.
    """
    if layout == "on":
        return _around(label, buttons) or label
    beside = _right_of(label, buttons)
    if beside is not None or layout == "left":
        return beside
    return _around(label, buttons) or label


class PanelReader:
    """Finds a floor's button on panel frames; holds one OCR engine (loaded once, lazily).

    Thread-safe: the engine serialises model runs, the rest is stateless.
    """

    def __init__(
        self,
        settings: VisionSettings | None = None,
        engine: OcrEngine | None = None,
        proposals: Proposals = "components",
    ) -> None:
        self.settings = settings or default_settings()
        self._engine = engine
        self._engine_lock = threading.Lock()
        self.proposals = proposals
        self.matcher = LabelMatcher(self.settings.floor_aliases)

    @property
    def engine(self) -> OcrEngine:
        with self._engine_lock:
            if self._engine is None:
                self._engine = shared_engine()
            return self._engine

    def candidates(
        self, bgr: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[LabelCandidate]]:
        """(stretched gray, dark mask, bright mask, label candidates) of an unmirrored frame."""
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        stretched = stretch_contrast(gray)
        dark, bright = text_masks(stretched)
        found: list[LabelCandidate] = []
        if self.proposals in ("components", "both"):
            found += component_candidates(dark, bright)
        if self.proposals in ("detector", "both"):
            for corners in self.engine.detect(bgr):
                x0, y0 = np.floor(corners.min(axis=0)).astype(int)
                x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
                found.append(
                    LabelCandidate(
                        (int(x0), int(y0), int(x1 - x0), int(y1 - y0)), False, "detector"
                    )
                )
        return stretched, dark, bright, found

    def read_candidates(
        self, stretched: np.ndarray, candidates: list[LabelCandidate]
    ) -> list[TextRead]:
        """OCR of every candidate crop, in one batched run."""
        return self.engine.read([_crop(stretched, c) for c in candidates])

    def find_floor_button(
        self,
        bgr: np.ndarray,
        label: str,
        mirrored: bool = False,
        layout: Layout = "auto",
        depth: np.ndarray | None = None,
        stages: list[PanelStages] | None = None,
    ) -> PanelMatch | None:
        """The button of floor `label` in a BGR frame, or None if no read label matches well.

        `mirrored` says the camera stream is mirrored (the Kinect's is): the frame is
        flipped back before reading, and the result is given in the input's pixels.
        `layout` says where labels sit: "left" of the button (ADA), "on" it, or "auto".
        With `depth` (metres, or uint16 mm) the match carries its camera and arm xyz.
        Pass a list as `stages` to receive the intermediate images.
        """
        if bgr.ndim != 3 or bgr.shape[2] != 3:
            raise ValueError(f"expected a BGR image (H, W, 3), got shape {bgr.shape}")
        # 3.4.2: the Kinect stream is a mirror image; flip so that text reads left to right.
        work = np.ascontiguousarray(bgr[:, ::-1]) if mirrored else bgr
        stretched, dark, bright, candidates = self.candidates(work)
        reads = self.read_candidates(stretched, candidates)
        if stages is not None:
            stages.append(PanelStages(stretched, dark, bright, candidates, reads))
        best: tuple[float, LabelCandidate, TextRead] | None = None
        for candidate, read in zip(candidates, reads, strict=True):
            quality = self.matcher.match_quality(label, read.text)
            score = quality * read.score
            if (
                quality > 0
                and read.score >= self.settings.ocr_min_score
                and (best is None or score > best[0])
            ):
                best = (score, candidate, read)
        if best is None:
            return None
        score, candidate, read = best
        min_side = max(8, int(0.03 * work.shape[0]))
        button = locate_button(candidate.bbox, _button_boxes(dark, bright, min_side), layout)
        if button is None:
            return None
        return self._result(
            button, candidate.bbox, read.text, score, mirrored, work.shape[1], depth
        )

    def _result(
        self,
        button: Box,
        label_box: Box,
        text: str,
        score: float,
        mirrored: bool,
        width: int,
        depth: np.ndarray | None,
    ) -> PanelMatch:
        x, y, w, h = button
        u, v = x + (w - 1) / 2.0, y + (h - 1) / 2.0
        if mirrored:
            x, u = width - x - w, width - 1 - u
            lx, ly, lw, lh = label_box
            label_box = (width - lx - lw, ly, lw, lh)
        xyz_cam = xyz_arm = None
        located = locate(u, v, depth, self.settings) if depth is not None else None
        if located is not None:
            cam, arm = located
            xyz_cam = (float(cam[0]), float(cam[1]), float(cam[2]))
            xyz_arm = (float(arm[0]), float(arm[1]), float(arm[2]))
        return PanelMatch(
            (float(u), float(v)),
            (int(x), int(y), int(w), int(h)),
            text,
            float(score),
            label_box,
            xyz_cam,
            xyz_arm,
        )


def find_floor_button(
    bgr: np.ndarray,
    label: str,
    mirrored: bool = False,
    layout: Layout = "auto",
    depth: np.ndarray | None = None,
    settings: VisionSettings | None = None,
) -> PanelMatch | None:
    """`PanelReader.find_floor_button` with a process-wide reader for these settings."""
    return _reader_for(settings).find_floor_button(bgr, label, mirrored, layout, depth)


_readers: dict[int, PanelReader] = {}
_readers_lock = threading.Lock()


def _reader_for(settings: VisionSettings | None) -> PanelReader:
    key = id(settings) if settings is not None else 0
    with _readers_lock:
        if key not in _readers:
            _readers[key] = PanelReader(settings)
        return _readers[key]
