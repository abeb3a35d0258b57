"""The destination floor's button on the cabin panel, found by reading its label (3.4.2).

Pipeline: grayscale and contrast stretch; button proposals (round buttons by a Hough
circle search on a downscaled copy); for each button the places its label can be (left of
it, ADA, or on it); an adaptive threshold in both polarities keeps a place only when it
holds character-sized ink, and cuts a tight crop around that ink; crops of bright text are
inverted and, on a mirrored stream, flipped (the Kinect's stream is a mirror image); all
crops go through the OCR recogniser in one batch; the read labels are matched with
normalisation and aliases, and the button that owns the best read is the answer.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.button_detector import (
    PANEL_RECOGNISER,
    ButtonDetector,
    button_crop,
    shared_detector,
)
from robot_agent.vision.geometry import locate
from robot_agent.vision.labels import LabelMatcher, normalise_label
from robot_agent.vision.likeliest_button import likeliest_button
from robot_agent.vision.ocr import OcrEngine, TextRead, shared_engine
from robot_agent.vision.panel_layout import implied_floors
from robot_agent.vision.settings import VisionSettings, default_settings

Box = tuple[int, int, int, int]  # x, y, w, h
Layout = Literal["auto", "left", "right", "on", "faces"]
Place = Literal["left", "right", "on"]

# Proposals run on a copy about this many pixels high (0.75x of a 640x480 frame).
PROPOSAL_HEIGHT = 360
# Button radius as a fraction of the image height in a cabin frame at 45-60 cm.
CABIN_RADIUS_RANGE = (0.017, 0.09)
# Where an ADA label sits, in detected button radii (the Hough radius is the ring's edge):
# its centre about 2.6 r left of the button centre, at most 1 r high, clear of the ring.
LEFT_WINDOW = (-4.3, -1.2, 1.0)  # x from, x to, half height (in r)
ON_WINDOW = 0.74  # half side of the face's inner square, in r
# The second read's crop: a wider margin and local histogram equalisation.
SECOND_READ_PAD = 0.5
_CLAHE = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(2, 2))
# Photographs: a button's wider crop (margin of its side) and the score at which its read
# overrules the button's own ("17" overrules "7").
WIDE_CROP_MARGIN = 0.35
WIDE_MIN_SCORE = 0.5
# Points sampled along a circle to score its rim.
RIM_SAMPLES = 48
RIM_PERCENTILE = 25
# A circle's rim must reach this share of the strong rims (90th percentile) to be a button.
RIM_KEEP_RATIO = 0.3
# Ink and ground must differ by this much (stretched levels) for a place to hold a label.
MIN_INK_CONTRAST = 40
# A button face darker than this (stretched level, median) carries light text.
DARK_FACE = 90


@dataclass(frozen=True)
class ButtonCircle:
    """A round button proposal in input pixels: centre and radius."""

    x: float
    y: float
    r: float

    @property
    def bbox(self) -> Box:
        return (
            round(self.x - self.r),
            round(self.y - self.r),
            round(2 * self.r),
            round(2 * self.r),
        )


@dataclass(frozen=True)
class LabelCandidate:
    """A tight box of ink where `button`'s label may be; `bright_text` for light-on-dark."""

    bbox: Box
    bright_text: bool
    button: ButtonCircle
    place: Place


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
    ink_mask: np.ndarray
    buttons: list[ButtonCircle]
    candidates: list[LabelCandidate]
    reads: list[TextRead]


def stretch_contrast(gray: np.ndarray) -> np.ndarray:
    """Map the 1st..99th intensity percentiles to 0..255, clipping beyond them.

    Percentiles, not the extremes, so a few specular or black pixels do not set the range.
    """
    cumulative = cv2.calcHist([gray], [0], None, [256], [0, 256]).ravel().cumsum()
    low = int(np.searchsorted(cumulative, 0.01 * cumulative[-1]))
    high = int(np.searchsorted(cumulative, 0.99 * cumulative[-1]))
    if high - low < 1:
        return gray.copy()
    levels = (np.arange(256, dtype=np.float32) - low) * (255.0 / (high - low))
    return cv2.LUT(gray, np.clip(levels, 0, 255).astype(np.uint8))


def find_button_circles(
    stretched: np.ndarray, radius_range: tuple[float, float] = CABIN_RADIUS_RANGE
) -> list[ButtonCircle]:
    """Round buttons (rings or faces) by a Hough circle search on a downscaled copy.

    `radius_range` is the button radius as a fraction of the image height. The gradient
    ("ALT") variant scores how complete each circle is, so brushed-metal streaks and
    label strokes do not pass.
    """
    height = stretched.shape[0]
    scale = min(1.0, PROPOSAL_HEIGHT / height)
    small = (
        cv2.resize(stretched, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if scale < 1.0
        else stretched
    )
    small = cv2.GaussianBlur(small, (5, 5), 1.2)
    h = small.shape[0]
    min_r, max_r = max(4, int(radius_range[0] * h)), max(6, int(radius_range[1] * h))
    found = cv2.HoughCircles(
        small,
        cv2.HOUGH_GRADIENT_ALT,
        dp=1.5,
        minDist=2 * min_r,
        param1=100,
        param2=0.7,
        minRadius=min_r,
        maxRadius=max_r,
    )
    if found is None:
        return []
    kept = suppress_overlapping(small, [(float(x), float(y), float(r)) for x, y, r in found[0]])
    return [ButtonCircle(x / scale, y / scale, r / scale) for x, y, r in kept]


def rim_contrast(gray: np.ndarray, circles: list[tuple[float, float, float]]) -> np.ndarray:
    """How strong and complete each circle's (x, y, r) rim is, the best of 0.9-1.1 r.

    The lower quartile of the radial gradient magnitude along the circle: a button's ring
    or face edge is strong all around; a circle the Hough search fits through a label, a
    label plaque's square or a neighbouring ring has weak stretches.
    """
    if not circles:
        return np.zeros(0, np.float32)
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    angles = np.linspace(0.0, 2 * np.pi, RIM_SAMPLES, endpoint=False, dtype=np.float32)
    cos, sin = np.cos(angles), np.sin(angles)
    height, width = gray.shape
    scores = np.zeros(len(circles), np.float32)
    for i, (x, y, r) in enumerate(circles):
        for factor in (0.9, 1.0, 1.1):
            u = np.clip(np.rint(x + factor * r * cos), 0, width - 1).astype(np.intp)
            v = np.clip(np.rint(y + factor * r * sin), 0, height - 1).astype(np.intp)
            radial = np.percentile(np.abs(gx[v, u] * cos + gy[v, u] * sin), RIM_PERCENTILE)
            scores[i] = max(scores[i], float(radial))
    return scores


def suppress_overlapping(
    gray: np.ndarray, circles: list[tuple[float, float, float]]
) -> list[tuple[float, float, float]]:
    """Non-maximum suppression: of circles that overlap, keep the one with the strongest rim.

    Circles whose rim is far weaker than the panel's buttons' (below RIM_KEEP_RATIO of the
    90th percentile) are dropped too: they are fits through labels and streaks. Buttons on
    a panel never overlap, so a circle that overlaps a stronger one is a second
    fit around the same button (or a button and its label) and would put the answer off it.
    """
    scores = rim_contrast(gray, circles)
    if not circles:
        return []
    floor = RIM_KEEP_RATIO * float(np.percentile(scores, 90))
    kept: list[tuple[float, float, float]] = []
    for index in np.argsort(-scores, kind="stable"):
        if scores[index] < floor:
            break
        x, y, r = circles[index]
        if all(np.hypot(x - kx, y - ky) >= r + kr for kx, ky, kr in kept):
            kept.append(circles[index])
    return kept


def label_window(button: ButtonCircle, place: Place, mirrored: bool) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of where `button`'s label may be, in input pixels (unclipped)."""
    x, y, r = button.x, button.y, button.r
    if place == "on":
        half = ON_WINDOW * r
        return round(x - half), round(y - half), round(x + half) + 1, round(y + half) + 1
    near, far, half_h = LEFT_WINDOW[1], LEFT_WINDOW[0], LEFT_WINDOW[2]
    # A label left of its button appears right of it in a mirror image; a label right of
    # its button is the mirror case of a label left of it.
    if mirrored != (place == "right"):
        x0, x1 = x - near * r, x - far * r
    else:
        x0, x1 = x + far * r, x + near * r
    return round(x0), round(y - half_h * r), round(x1) + 1, round(y + half_h * r) + 1


def _ink_box(mask: np.ndarray, min_h: float, max_h: float) -> Box | None:
    """The box around character-sized ink components that do not touch the window edge."""
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    wh, ww = mask.shape
    chars = [
        (x, y, w, h)
        for x, y, w, h, area in stats[1:count]
        if not (x == 0 or y == 0 or x + w >= ww or y + h >= wh)
        and min_h <= h <= max_h
        and w <= 2.5 * max_h
        and area >= 0.08 * h * h
    ]
    if not chars:
        return None
    # A label's characters are about as tall as each other and side by side; braille
    # cells under it, or a star beside it, are shorter, or off the tallest one's line.
    tallest = max(chars, key=lambda c: c[3])
    middle = tallest[1] + tallest[3] / 2
    line = [c for c in chars if c[3] >= 0.6 * tallest[3] and c[1] <= middle <= c[1] + c[3]]
    x0, y0 = min(c[0] for c in line), min(c[1] for c in line)
    x1, y1 = max(c[0] + c[2] for c in line), max(c[1] + c[3] for c in line)
    # A minus sign ("-1", "-2": floors under the ground) is too flat to pass as a
    # character; take it in where it sits next to the characters, level with them (left
    # of them, or right in a mirrored stream).
    left, right = x0, x1
    for x, y, w, h, _ in stats[1:count]:
        if x == 0 or y == 0 or x + w >= ww or y + h >= wh:
            continue
        flat = h < min_h and 0.25 * min_h <= w <= 1.5 * max_h and w >= 1.5 * h
        level = y0 + 0.2 * (y1 - y0) <= y + h / 2 <= y0 + 0.8 * (y1 - y0)
        if not (flat and level):
            continue
        if x < left and left - (x + w) <= 0.6 * max_h:
            x0 = min(x0, x)
        elif x + w > right and x - right <= 0.6 * max_h:
            x1 = max(x1, x + w)
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


def ink_maps(stretched: np.ndarray, stroke_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(dark ink, bright ink) responses: black-hat and top-hat with a kernel wider than a stroke.

    Each is how much darker (brighter) a pixel is than its surroundings after thin details
    are closed (opened) away, so a light gradient or a sun patch gives no response.
    """
    size = max(3, 2 * stroke_px + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    smooth = cv2.GaussianBlur(stretched, (3, 3), 0.8)  # sensor noise is not ink
    return (
        cv2.morphologyEx(smooth, cv2.MORPH_BLACKHAT, kernel),
        cv2.morphologyEx(smooth, cv2.MORPH_TOPHAT, kernel),
    )


def _window_ink(
    inks: tuple[np.ndarray, np.ndarray],
    place: Place,
    button: ButtonCircle,
    origin: tuple[int, int],
    dark_face: bool = False,
) -> tuple[Box, bool, np.ndarray] | None:
    """(ink box in the window, bright text?, ink mask) of one label place, or None.

    Otsu's threshold on the ink response inside the window, in both polarities (dark
    engraving, or light text on a dark plaque); ink must reach MIN_INK_CONTRAST and form
    character-sized components that do not touch the window's edge.
    """
    # A label is 0.8 r (on the face) to 1 r (ADA) high; its characters at least a third.
    min_h, max_h = 0.35 * button.r, 1.4 * button.r
    best: tuple[Box, bool, np.ndarray] | None = None
    for response, bright_text in ((inks[0], False), (inks[1], True)):
        if place == "on":
            if bright_text != dark_face:
                continue  # a light face has dark engraving, a dark face light text
            disc = _disc(response.shape, button.x - origin[0], button.y - origin[1], button.r)
            response = response & disc  # only the face inside the ring
        peak = float(np.percentile(response, 99))
        if peak < MIN_INK_CONTRAST:
            continue
        otsu, _ = cv2.threshold(response, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        # Otsu splits ink from ground; a floor of 40 % of the peak keeps streaks out.
        _, mask = cv2.threshold(response, max(otsu, 0.4 * peak), 255, cv2.THRESH_BINARY)
        box = _ink_box(mask, min_h, max_h)
        if box is not None and (best is None or box[3] > best[0][3]):
            best = (box, bright_text, mask)
    return best


def label_candidates(
    stretched: np.ndarray,
    buttons: list[ButtonCircle],
    layout: Layout,
    mirrored: bool,
    ink: np.ndarray | None = None,
    dark_faces: bool = False,
) -> list[LabelCandidate]:
    """Tight ink boxes at each button's label places ("left" of it and/or "on" it; "right"
    of it only when `layout` says so). With `dark_faces`, a dark face is read for light
    text (the default reader; the single-pipeline layouts read dark engraving only).

    Pass a zero image as `ink` to receive the ink masks of the kept places (pictures).
    """
    if not buttons:
        return []
    places: tuple[Place, ...] = ("left", "on") if layout == "auto" else (layout,)
    height, width = stretched.shape
    # The kernel must be wider than a bold character (about one button radius).
    stroke = round(0.5 * float(np.median([b.r for b in buttons])))
    inks = ink_maps(stretched, stroke)
    found: list[LabelCandidate] = []
    for button in buttons:
        for place in places:
            x0, y0, x1, y1 = label_window(button, place, mirrored)
            x0, y0, x1, y1 = max(0, x0), max(0, y0), min(width, x1), min(height, y1)
            if x1 - x0 < 6 or y1 - y0 < 6:
                continue
            windows = (inks[0][y0:y1, x0:x1], inks[1][y0:y1, x0:x1])
            dark_face = (
                dark_faces
                and place == "on"
                and float(np.median(stretched[y0:y1, x0:x1])) < DARK_FACE
            )
            got = _window_ink(windows, place, button, (x0, y0), dark_face)
            if got is None:
                continue
            (bx, by, bw, bh), bright_text, mask = got
            found.append(LabelCandidate((x0 + bx, y0 + by, bw, bh), bright_text, button, place))
            if ink is not None:
                ink[y0:y1, x0:x1] |= mask
    return found


def _disc(shape: tuple[int, int], cx: float, cy: float, r: float) -> np.ndarray:
    """A 0/255 mask of the face inside the ring (radius ON_WINDOW * r)."""
    mask = np.zeros(shape, np.uint8)
    cv2.circle(mask, (round(cx), round(cy)), max(1, round(ON_WINDOW * r)), 255, -1)
    return mask


def _crop(
    stretched: np.ndarray,
    candidate: LabelCandidate,
    mirrored: bool,
    pad_ratio: float = 0.25,
    equalise: bool = False,
) -> np.ndarray:
    """The candidate's crop as dark text on light ground, reading left to right.

    `pad_ratio` is the margin around the ink box in label heights; `equalise` applies a
    local histogram equalisation (CLAHE) instead of the min-max stretch, for a second read.
    """
    x, y, w, h = candidate.bbox
    pad = max(2, round(pad_ratio * h))
    height, width = stretched.shape
    crop = stretched[
        max(0, y - pad) : min(height, y + h + pad), max(0, x - pad) : min(width, x + w + pad)
    ]
    # Local stretch: a blurred label is low in contrast even after the global stretch.
    crop = cv2.normalize(crop, None, 0, 255, cv2.NORM_MINMAX)
    if equalise:
        crop = _CLAHE.apply(crop)
    # 3.4.2: invert bright text, and flip the candidate when the stream is mirrored.
    if candidate.bright_text:
        crop = 255 - crop
    return np.ascontiguousarray(crop[:, ::-1]) if mirrored else crop


def second_read_candidates(candidates: list[LabelCandidate]) -> list[LabelCandidate]:
    """Each candidate in the other polarity: the ink test can pick the wrong one in noise."""
    return [replace(c, bright_text=not c.bright_text) for c in candidates]


class PanelReader:
    """Finds a floor's button on panel frames; holds one OCR engine (loaded once, lazily).

    Thread-safe: the engine serialises model runs, the rest is stateless.
    """

    def __init__(
        self,
        settings: VisionSettings | None = None,
        engine: OcrEngine | None = None,
        radius_range: tuple[float, float] = CABIN_RADIUS_RANGE,
    ) -> None:
        self.settings = settings or default_settings()
        self._engine = engine
        self._engine_lock = threading.Lock()
        self.radius_range = radius_range
        self.matcher = LabelMatcher(self.settings.floor_aliases)

    @property
    def detector(self) -> ButtonDetector:
        """The button detector for photographs (layout "faces")."""
        return shared_detector()

    @property
    def photo_engine(self) -> OcrEngine:
        """The OCR engine with the recogniser fine-tuned on panel photographs."""
        return shared_engine(PANEL_RECOGNISER)

    @property
    def engine(self) -> OcrEngine:
        with self._engine_lock:
            if self._engine is None:
                self._engine = shared_engine()
            return self._engine

    def read_labels(
        self,
        bgr: np.ndarray,
        mirrored: bool = False,
        layout: Layout = "auto",
        stages: list[PanelStages] | None = None,
    ) -> list[tuple[LabelCandidate, TextRead]]:
        """Every button proposal's label candidates with what the recogniser read in them."""
        return self._read_labels(bgr, mirrored, layout, stages)[1]

    def _read_labels(
        self,
        bgr: np.ndarray,
        mirrored: bool,
        layout: Layout,
        stages: list[PanelStages] | None,
    ) -> tuple[np.ndarray, list[tuple[LabelCandidate, TextRead]]]:
        """(stretched frame, [(candidate, read)]): `read_labels` keeping the stretched frame."""
        if bgr.ndim != 3 or bgr.shape[2] != 3:
            raise ValueError(f"expected a BGR image (H, W, 3), got shape {bgr.shape}")
        stretched = stretch_contrast(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
        buttons = find_button_circles(stretched, self.radius_range)
        ink = np.zeros_like(stretched) if stages is not None else None
        candidates = label_candidates(stretched, buttons, layout, mirrored, ink)
        reads = self.engine.read([_crop(stretched, c, mirrored) for c in candidates])
        if stages is not None and ink is not None:
            stages.append(PanelStages(stretched, ink, buttons, candidates, reads))
        return stretched, list(zip(candidates, reads, strict=True))

    def crop(self, stretched: np.ndarray, candidate: LabelCandidate, mirrored: bool) -> np.ndarray:
        """The crop the recogniser reads for a label candidate (dark text, left to right)."""
        return _crop(stretched, candidate, mirrored)

    def second_reads(
        self, stretched: np.ndarray, candidates: list[LabelCandidate], mirrored: bool
    ) -> list[tuple[LabelCandidate, TextRead]]:
        """Re-read every candidate in both polarities with a wider, equalised crop."""
        variants = candidates + second_read_candidates(candidates)
        crops = [_crop(stretched, c, mirrored, SECOND_READ_PAD, equalise=True) for c in variants]
        return list(zip(variants, self.engine.read(crops), strict=True))

    def _matches(
        self, label: str, reads: list[tuple[LabelCandidate, TextRead]]
    ) -> list[tuple[float, LabelCandidate, TextRead]]:
        """(score, candidate, read) of every read that names `label` well enough."""
        matches = []
        for candidate, read in reads:
            quality = self.matcher.match_quality(label, read.text)
            if quality > 0 and read.score >= self.settings.ocr_min_score:
                matches.append((quality * read.score, candidate, read))
        return matches

    def read_buttons(self, bgr: np.ndarray, mirrored: bool = False) -> list[tuple[Box, TextRead]]:
        """Every button the detector finds in a photograph, with the label read on it.

        On a mirrored stream the frame is flipped first (text reads unmirrored); boxes
        are returned in the input's pixels.
        """
        if bgr.ndim != 3 or bgr.shape[2] != 3:
            raise ValueError(f"expected a BGR image (H, W, 3), got shape {bgr.shape}")
        image = np.ascontiguousarray(bgr[:, ::-1]) if mirrored else bgr
        boxes = [box for box, _ in self.detector.detect(image)]
        reads = self.photo_engine.read([button_crop(image, box) for box in boxes])
        width = bgr.shape[1]
        found = []
        for (x, y, w, h), read in zip(boxes, reads, strict=True):
            if mirrored:
                x = width - x - w
            found.append(((round(x), round(y), round(w), round(h)), read))
        return found

    def face_answers(
        self,
        bgr: np.ndarray,
        labels: list[str],
        mirrored: bool = False,
        min_score: float | None = None,
        buttons: list[tuple[Box, TextRead]] | None = None,
    ) -> dict[str, tuple[float, Box, TextRead] | None]:
        """Layout "faces": each floor's (score, button box, read) in a photograph, or None.

        One look serves several floors: the detected buttons are read once (or passed in
        as `read_buttons` gave them), and each floor's answer is the button whose read
        names it best (an alias at 0.9 of the score) at `min_score` (default
        `photo_min_score`), unless the floor is one character and a wider crop of that
        button reads a longer label that holds it ("7" read inside "17"). A floor number no
        button reads may be placed by the panel's layout (`implied_floors`, setting
        `photo_layout`), at score `min_score`; one still unanswered goes to the button
        most likely to show its label (`likeliest_button`, setting
        `photo_label_probability`), at that probability as its score.
        """
        min_score = self.settings.photo_min_score if min_score is None else min_score
        buttons = self.read_buttons(bgr, mirrored) if buttons is None else buttons
        answers: dict[str, tuple[float, Box, TextRead] | None] = {}
        for label in labels:
            best: tuple[float, Box, TextRead] | None = None
            for box, read in buttons:
                score = self.matcher.match_quality(label, read.text) * read.score
                if score >= min_score and (best is None or score > best[0]):
                    best = (score, box, read)
            answers[label] = best
        unanswered = [label for label, answer in answers.items() if answer is None]
        if unanswered and self.settings.photo_layout:
            # Floors the recogniser did not read, placed by the panel's layout; such an
            # answer carries the cut as its score (it is no read of its own).
            placed = {floor: k for k, floor in implied_floors(buttons, min_score).items()}
            for label in unanswered:
                floor = normalise_label(label)
                if floor in placed:
                    answers[label] = (
                        min_score,
                        buttons[placed[floor]][0],
                        TextRead(floor, min_score),
                    )
        if self.settings.photo_label_probability:
            self._answer_by_label_probability(buttons, answers, min_score)
        self._drop_parts_of_longer_labels(bgr, mirrored, answers)
        return answers

    def _answer_by_label_probability(
        self,
        buttons: list[tuple[Box, TextRead]],
        answers: dict[str, tuple[float, Box, TextRead] | None],
        min_score: float,
    ) -> None:
        """Give each unanswered floor the button most likely to show its label, if one
        stands out (`likeliest_button`); each button answers one floor at most."""
        boxes = [box for box, _ in buttons]
        taken = {boxes.index(a[1]) for a in answers.values() if a is not None}
        for label, answer in answers.items():
            if answer is not None:
                continue
            k = likeliest_button(buttons, label, min_score, taken)
            if k is not None:
                floor = normalise_label(label)
                probability = buttons[k][1].probability_of(floor)
                answers[label] = (probability, boxes[k], TextRead(floor, probability))
                taken.add(k)

    def _drop_parts_of_longer_labels(
        self,
        bgr: np.ndarray,
        mirrored: bool,
        answers: dict[str, tuple[float, Box, TextRead] | None],
    ) -> None:
        """Clear answers of one-character floors whose button, read with a wider margin,
        holds a longer label ("7" inside "17").

        Longer floors are not checked: on the held-out photographs the check cleared one
        answer of a two-character floor, and that one was right.
        """
        found = [
            (label, a)
            for label, a in answers.items()
            if a is not None and len(normalise_label(label)) == 1
        ]
        crops = [button_crop(bgr, a[1], WIDE_CROP_MARGIN) for _, a in found]
        if mirrored:
            crops = [np.ascontiguousarray(c[:, ::-1]) for c in crops]
        for (label, _), wide in zip(found, self.photo_engine.read(crops), strict=True):
            wanted, text = normalise_label(label), normalise_label(wide.text)
            if wide.score >= WIDE_MIN_SCORE and len(text) > len(wanted) and wanted in text:
                answers[label] = None

    def _find_on_faces(
        self, bgr: np.ndarray, label: str, mirrored: bool, depth: np.ndarray | None
    ) -> PanelMatch | None:
        """Layout "faces" for one floor (see `face_answers`)."""
        found = self.face_answers(bgr, [label], mirrored)[label]
        if found is None:
            return None
        score, (x, y, w, h), read = found
        button = ButtonCircle(x + w / 2.0, y + h / 2.0, max(w, h) / 2.0)
        candidate = LabelCandidate((x, y, w, h), False, button, "on")
        match = self.result(candidate, read.text, score, depth, mirrored)
        return replace(match, bbox=(x, y, w, h))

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

        `mirrored` says the camera stream is mirrored (the Kinect's is): label candidates are
        looked for on the mirrored side and flipped before OCR; results are in the input's
        pixels. `layout` says where labels sit: "left" of the button (ADA), "on" it, or
        "auto" (both); "faces" is for photographs of real panels (any button shape, labels
        on the faces: `button_detector.py` finds them, a recogniser fine-tuned on panel
        photographs reads them). With `depth`
        (metres, or uint16 mm) the match carries its camera and arm xyz. Pass a list as
        `stages` to receive the intermediate images. When no read matches, every candidate
        is read once more (wider, equalised crop, both polarities).
        """
        if layout == "faces":
            return self._find_on_faces(bgr, label, mirrored, depth)
        stretched, reads = self._read_labels(bgr, mirrored, layout, stages)
        matches = self._matches(label, reads)
        if not matches:
            # A second look only when the first found nothing: other crop, both polarities.
            candidates = [c for c, _ in reads]
            matches = self._matches(label, self.second_reads(stretched, candidates, mirrored))
        if not matches:
            return None
        score, candidate, read = max(matches, key=lambda m: m[0])
        return self.result(candidate, read.text, score, depth, mirrored)

    def result(
        self,
        candidate: LabelCandidate,
        text: str,
        score: float,
        depth: np.ndarray | None,
        mirrored: bool,
    ) -> PanelMatch:
        button = candidate.button
        xyz_cam = xyz_arm = None
        located = (
            locate(button.x, button.y, depth, self.settings, mirrored)
            if depth is not None
            else None
        )
        if located is not None:
            cam, arm = located
            xyz_cam = (float(cam[0]), float(cam[1]), float(cam[2]))
            xyz_arm = (float(arm[0]), float(arm[1]), float(arm[2]))
        return PanelMatch(
            (button.x, button.y),
            button.bbox,
            text,
            float(score),
            candidate.bbox,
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
    return reader_for(settings).find_floor_button(bgr, label, mirrored, layout, depth)


_readers: dict[int, PanelReader] = {}
_readers_lock = threading.Lock()


def reader_for(settings: VisionSettings | None) -> PanelReader:
    """The process-wide reader for these settings (None: the environment's), made once."""
    key = id(settings) if settings is not None else 0
    with _readers_lock:
        if key not in _readers:
            _readers[key] = PanelReader(settings)
        return _readers[key]
