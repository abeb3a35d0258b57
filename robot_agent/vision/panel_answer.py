"""The default panel reading (`layout="auto"`): every pipeline, and an answer only when safe.

A wrong button is worse than none: the robot rides to a wrong floor, where a missed button
only makes it look again and then call the car through the controller (3.4.2, 3.4.3). So
the reader runs both pipelines it has on the frame,

- "faces": the button detector and the recogniser fine-tuned on panel photographs
  (labels on the buttons; `PanelReader.face_answers`), and
- "cabin": the paper's candidate search (Hough circles, the label's places beside or on
  each button, rapidocr's recogniser; `PanelReader.read_labels`),

and answers only when one is confident by a score calibrated on training data
(`VisionSettings.auto_*`, chosen by `benchmarks/vision_calibrate.py` on the held-out
tenth of the photographs' train/ split and on tuning seeds of both renderers), and the
other does not point at a different button. Otherwise the answer is `found: false` with
a reason. With the elevator's panel profile the reads are scored over its labels only
(closed vocabulary, `vocabulary.py`), the floor's label comes from the profile, and the
label's side tells where the button is.

Every answer is a button's centre: where the label sits beside its button (ADA, the
paper's assumption), a label read by the faces pipeline is moved to the button found next
to it, and a label with no button beside it is no answer.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.button_detector import Box as FloatBox
from robot_agent.vision.button_squares import find_button_squares, panel_buttons
from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import TextRead
from robot_agent.vision.panel import (
    ButtonCircle,
    LabelCandidate,
    Layout,
    PanelMatch,
    PanelReader,
    find_button_circles,
    label_candidates,
    label_window,
    stretch_contrast,
)
from robot_agent.vision.panel_profile import LabelSide, ProfileError, ReadingProfile
from robot_agent.vision.vocabulary import score_reads

Pipeline = Literal["faces", "cabin", "both"]
Box = tuple[int, int, int, int]  # x, y, w, h in pixels

# Frames the reader refuses with a reason instead of reading: too small to hold a panel,
# or so large that reading them would take seconds (a robot's camera gives 640x480).
MIN_SIDE_PX = 32
MAX_PIXELS = 16_000_000
# Where, in label heights, a button beside a label read by the faces pipeline may be:
# horizontally (ADA: the button's centre about 2 label heights from the label's).
BESIDE_DX = (0.8, 5.0)
BESIDE_DY = 0.8
# Two answers name the same button when the one's centre lies within this share of the
# other's button size (half the side) of its centre.
SAME_BUTTON = 1.25
# A detected button whose read is at least this confident shows its own label.
OWN_LABEL_SCORE = 0.5
# A lit display: its ground darker than this (HSV value), its digits more saturated.
DISPLAY_MAX_GROUND = 90
DISPLAY_MIN_SATURATION = 70
DISPLAY_MIN_ASPECT = 1.4  # width over height


@dataclass(frozen=True)
class PanelAnswer:
    """The button to press for one floor, or why there is none.

    `pipeline` says which pipeline(s) found it; `reason` is empty when found.
    """

    found: bool
    match: PanelMatch | None = None
    reason: str = ""
    pipeline: Pipeline | None = None


@dataclass(frozen=True)
class _Candidate:
    """One pipeline's answer: score, the button to press, the box of what was read."""

    score: float
    button: ButtonCircle
    bbox: Box
    text: str
    label_bbox: Box


@dataclass
class PanelLook:
    """One frame's reads by both pipelines; it answers any number of floors."""

    bgr: np.ndarray
    mirrored: bool
    profile: ReadingProfile | None
    faces: list[tuple[FloatBox, TextRead]]
    circles: list[ButtonCircle]
    cabin: list[tuple[LabelCandidate, TextRead]]
    stretched: np.ndarray
    side: LabelSide | None = None  # where labels sit, from the profile or the frame
    # Whether that side is known well enough to move a read label to its button: from the
    # profile, or from label-shaped circles beside blank buttons (not from ink alone: on
    # a panel with labels on the buttons, each neighbour's label is ink beside a button).
    side_sure: bool = False


def check_frame(bgr: np.ndarray) -> str | None:
    """Why a frame cannot be read (None: it can)."""
    if not isinstance(bgr, np.ndarray) or bgr.ndim != 3 or bgr.shape[2] != 3:
        shape = getattr(bgr, "shape", None)
        return f"expected a colour image (height, width, 3), got shape {shape}"
    if bgr.dtype != np.uint8:
        return f"expected 8-bit pixels, got {bgr.dtype}"
    height, width = bgr.shape[:2]
    if min(height, width) < MIN_SIDE_PX:
        return f"image is {width}x{height} pixels, too small to show a panel"
    if height * width > MAX_PIXELS:
        return (
            f"image is {width}x{height} pixels, more than the reader's limit of {MAX_PIXELS}"
            " (scale it down)"
        )
    if int(bgr.max()) - int(bgr.min()) < 8:
        return "image is blank (one colour)"
    return None


def _layout(profile: ReadingProfile | None) -> Layout:
    if profile is None or profile.label_side is None:
        return "auto"
    return profile.label_side


def _vocabulary_reads(reads: list[TextRead], profile: ReadingProfile) -> list[TextRead]:
    """Each read as the profile label it most likely shows, its posterior as the score."""
    scores = score_reads(reads, profile.labels)
    out = []
    for i, read in enumerate(reads):
        best = scores.best(i)
        label, posterior = best if best is not None else ("", 0.0)
        out.append(replace(read, text=label, score=posterior))
    return out


def look(
    reader: PanelReader,
    bgr: np.ndarray,
    profile: ReadingProfile | None = None,
    mirrored: bool = False,
) -> PanelLook:
    """Read a frame with both pipelines (`check_frame` must have passed)."""
    faces = reader.read_buttons(bgr, mirrored)
    stretched = stretch_contrast(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    circles = panel_buttons(
        find_button_circles(stretched, reader.radius_range),
        find_button_squares(stretched, reader.radius_range),
        profile.button_shape if profile else None,
    )
    if profile is not None and profile.label_side is not None:
        side: LabelSide | None = profile.label_side
        if side != "on":
            inked = labelled(reader, stretched, circles, mirrored)
            fits = label_fits(circles, inked, side, mirrored)
            circles = [b for b in circles if all(b is not f for f in fits)]
        candidates = label_candidates(stretched, circles, side, mirrored, dark_faces=True)
        sure = True
    else:
        side, candidates, sure = _sided_candidates(reader, stretched, circles, mirrored)
    candidates = _nearest_owner(candidates, circles)
    crops = [reader.crop(stretched, c, mirrored) for c in candidates]
    cabin = list(zip(candidates, reader.engine.read(crops), strict=True))
    if profile is not None:
        faces = [
            (box, read)
            for (box, _), read in zip(
                faces, _vocabulary_reads([r for _, r in faces], profile), strict=True
            )
        ]
        cabin = [
            (c, read)
            for (c, _), read in zip(
                cabin, _vocabulary_reads([r for _, r in cabin], profile), strict=True
            )
        ]
    return PanelLook(bgr, mirrored, profile, faces, circles, cabin, stretched, side, sure)


def labelled(
    reader: PanelReader, stretched: np.ndarray, buttons: list[ButtonCircle], mirrored: bool
) -> set[int]:
    """Ids of the proposals that carry a label on them: ink that reads as text."""
    on = label_candidates(stretched, buttons, "on", mirrored, dark_faces=True)
    reads = reader.engine.read([reader.crop(stretched, c, mirrored) for c in on])
    return {
        id(c.button)
        for c, read in zip(on, reads, strict=True)
        if normalise_label(read.text) and read.score >= OWN_LABEL_SCORE
    }


def label_fits(
    buttons: list[ButtonCircle], inked: set[int], place: str, mirrored: bool
) -> list[ButtonCircle]:
    """Proposals that are labels, not buttons: a circle the Hough search fits on a round
    label ("0", "6", "8"), or a square label plaque, labelled (`inked`, see `labelled`),
    whose nearest blank proposal (a button without a label on it) has it in its place
    `place` beside it: it is that button's label."""
    blank = [b for b in buttons if id(b) not in inked]
    fits = []
    for o in buttons:
        if id(o) not in inked:
            continue
        owners = [
            b
            for b in blank
            if _in_window(o.x, o.y, b, "left", mirrored)
            or _in_window(o.x, o.y, b, "right", mirrored)
        ]
        if not owners:
            continue
        nearest = min(owners, key=lambda b: np.hypot(b.x - o.x, b.y - o.y))
        if _in_window(o.x, o.y, nearest, place, mirrored):
            fits.append(o)
    return fits


def _nearest_owner(
    candidates: list[LabelCandidate], buttons: list[ButtonCircle]
) -> list[LabelCandidate]:
    """Label candidates beside a button only where that button is the nearest one to the
    label: in two columns, a label (ADA: 4 cm from its button) is also in the place beside
    the other column's button (5 cm away), and belongs to the nearer."""
    kept = []
    for c in candidates:
        if c.place == "on":
            kept.append(c)
            continue
        x, y, w, h = c.bbox
        cx, cy = x + w / 2.0, y + h / 2.0
        # Not a circle fitted on the label itself.
        others = [b for b in buttons if np.hypot(b.x - cx, b.y - cy) >= b.r]
        nearest = min(others, key=lambda b: np.hypot(b.x - cx, b.y - cy), default=c.button)
        if nearest is c.button:
            kept.append(c)
    return kept


def _sided_candidates(
    reader: PanelReader, stretched: np.ndarray, buttons: list[ButtonCircle], mirrored: bool
) -> tuple[LabelSide | None, list[LabelCandidate], bool]:
    """The label side of a panel nobody described, its label candidates there, and
    whether label-shaped circles showed the side (see `PanelLook.side_sure`).

    A label between two buttons may be the left one's or the right one's, and a label on
    a button lies in its neighbour's place beside it; but a panel's labels all sit one
    way, so the place (left, right or on) where most buttons have ink decides (ADA, the
    paper's assumption, is left). When two places tie, only labels on the buttons are
    read, or none beside them: a guess between sides could press the neighbour.
    """
    # The Hough search also fits circles on round labels ("0", "6", "8"): a circle with
    # ink on it in the place beside a blank one is that blank button's label. Where several
    # are, that is the side, and those circles are labels, not buttons.
    inked = labelled(reader, stretched, buttons, mirrored)
    fits = {place: label_fits(buttons, inked, place, mirrored) for place in ("left", "right")}
    for place, other in (("left", "right"), ("right", "left")):
        if len(fits[place]) >= 2 and len(fits[place]) > 2 * len(fits[other]):  # clear
            kept = [b for b in buttons if all(b is not f for f in fits[place])]
            return place, label_candidates(stretched, kept, place, mirrored, dark_faces=True), True  # type: ignore[return-value]
    found = {
        place: label_candidates(stretched, buttons, place, mirrored, dark_faces=True)
        for place in ("left", "right", "on")
    }
    counts = sorted(((len(c), place) for place, c in found.items()), reverse=True)
    (top, place), (second, _) = counts[0], counts[1]
    if top == 0:
        return None, [], False
    if top == second:
        return None, found["on"], False
    return place, found[place], False  # type: ignore[return-value]


def _faces_candidate(
    reader: PanelReader, seen: PanelLook, label: str
) -> tuple[_Candidate | None, str]:
    """The faces pipeline's answer for `label` at its calibrated cut, or why none."""
    settings = reader.settings
    profile = seen.profile
    cut = settings.auto_faces_vocab_min if profile else settings.auto_faces_min
    labels = list(profile.labels) if profile else [label]
    answers = reader.face_answers(seen.bgr, labels, seen.mirrored, cut, seen.faces)
    found = answers.get(label)
    if found is None:
        return None, "faces: no button read it confidently"
    score, (x, y, w, h), read = found
    box = (round(x), round(y), round(w), round(h))
    if score < cut:
        # The layout and label-probability steps answer below the cut; the default
        # reading takes only answers that clear it.
        return None, f"faces: best answer at {score:.2f}, below {cut:.2f}"
    if is_display(seen.bgr, box):
        return None, f"faces: {read.text!r} is on a lit display, not a button"
    side = profile.label_side if profile else None
    if side in ("left", "right"):
        button = _button_beside(seen, box, side)
        if button is None:
            return None, f"faces: label {read.text!r} read, but no button beside it"
        return _Candidate(score, button, button.bbox, read.text, box), ""
    if side is None:
        # Side unknown: a "button" the detector found may be a label plate beside a
        # button, on the side the frame's labels show (`_sided_candidates`); press that
        # button instead.
        button = _circle_label_owner(seen, box)
        if button is not None:
            return _Candidate(score, button, button.bbox, read.text, box), ""
    circle = ButtonCircle(x + w / 2.0, y + h / 2.0, max(w, h) / 2.0)
    return _Candidate(score, circle, box, read.text, box), ""


def is_display(bgr: np.ndarray, box: Box) -> bool:
    """Whether a box shows a lit floor display (LED or LCD digits on a dark ground): most
    of its bright pixels strongly coloured, on a dark median. Pressing it does nothing;
    reading it as the floor it shows would send the arm to the wrong place."""
    x, y, w, h = box
    if w < DISPLAY_MIN_ASPECT * h:
        return False  # a display is wider than high; a lit ring around a button is not
    # The middle of the box: a detector's box may reach past the display's dark frame.
    x, y, w, h = x + w // 5, y + h // 5, max(1, w - 2 * (w // 5)), max(1, h - 2 * (h // 5))
    crop = bgr[max(0, y) : max(0, y) + h, max(0, x) : max(0, x) + w]
    if crop.size == 0:
        return False
    hsv = cv2.cvtColor(crop, cv2.COLOR_BGR2HSV)
    value, saturation = hsv[:, :, 2], hsv[:, :, 1]
    ground = float(np.median(value))
    bright = value >= max(float(np.percentile(value, 90)), 3.0 * ground, 40.0)
    if ground > DISPLAY_MAX_GROUND or bright.sum() < 4:
        return False
    return float((saturation[bright] > DISPLAY_MIN_SATURATION).mean()) > 0.5


def _button_beside(seen: PanelLook, label_box: Box, side: str) -> ButtonCircle | None:
    """The button next to a label on the profile's side: a detector box or a Hough circle
    of about the label's size whose centre lies beside the label's, the nearest one."""
    x, y, w, h = label_box
    lx, ly = x + w / 2.0, y + h / 2.0
    size = max(h, 1)
    # A label left of its button: the button lies to the right in the scene, to the left
    # in a mirrored stream.
    direction = 1.0 if (side == "left") != seen.mirrored else -1.0
    options = [
        ButtonCircle(bx + bw / 2.0, by + bh / 2.0, max(bw, bh) / 2.0)
        for (bx, by, bw, bh), _ in seen.faces
    ]
    options += seen.circles
    best: ButtonCircle | None = None
    for button in options:
        dx = direction * (button.x - lx) / size
        dy = abs(button.y - ly) / size
        if not (BESIDE_DX[0] <= dx <= BESIDE_DX[1] and dy <= BESIDE_DY):
            continue
        if not 0.3 <= button.r / size <= 3.0:
            continue
        if best is None or abs(button.x - lx) < abs(best.x - lx):
            best = button
    return best


def _circle_label_owner(seen: PanelLook, box: Box) -> ButtonCircle | None:
    """The button whose ADA label place (left of it, 3.4.2) holds the centre of `box`, when
    `box` overlaps no button proposal (a label plate beside its button); else None."""
    x, y, w, h = box
    cx, cy = x + w / 2.0, y + h / 2.0
    # A proposal inside another's label place is a fit through its label, not a button.
    buttons = [
        c
        for c in seen.circles
        if not any(_in_label_place(c.x, c.y, o, seen) for o in seen.circles if o is not c)
    ]
    for circle in buttons:
        if np.hypot(circle.x - cx, circle.y - cy) < circle.r + 0.35 * max(w, h):
            return None  # the box is on (or over) a button: it is the button
    owners = [c for c in buttons if _in_label_place(cx, cy, c, seen) and blank_button(seen, c)]
    return min(owners, key=lambda c: abs(c.x - cx), default=None)


def blank_button(seen: PanelLook, button: ButtonCircle) -> bool:
    """Whether no detected button at `button` reads a label of its own: then a label
    beside it can be its label (ADA); a button that shows a label is its own."""
    side = 2.0 * button.r
    for (x, y, w, h), read in seen.faces:
        on_it = x <= button.x <= x + w and y <= button.y <= y + h
        # A box much wider than the button spans its label beside it too.
        its_size = max(w, h) <= 1.8 * side
        if on_it and its_size and normalise_label(read.text) and read.score >= OWN_LABEL_SCORE:
            return False
    return True


def _in_window(x: float, y: float, button: ButtonCircle, place: str, mirrored: bool) -> bool:
    """Whether (x, y) lies in `button`'s label place `place` ("left" or "right")."""
    x0, y0, x1, y1 = label_window(button, place, mirrored)  # type: ignore[arg-type]
    return x0 <= x <= x1 and y0 <= y <= y1


def _in_label_place(x: float, y: float, button: ButtonCircle, seen: PanelLook) -> bool:
    """Whether (x, y) lies where `button`'s label would be on this panel's side."""
    if seen.side not in ("left", "right") or not seen.side_sure:
        return False
    x0, y0, x1, y1 = label_window(button, seen.side, seen.mirrored)
    return x0 <= x <= x1 and y0 <= y <= y1


def _cabin_candidate(
    reader: PanelReader, seen: PanelLook, label: str, cut: float | None = None
) -> tuple[_Candidate | None, str]:
    """The cabin pipeline's answer for `label` at `cut` (default: its calibrated cut),
    or why none. None too when two buttons read the label about as well (ambiguous)."""
    settings = reader.settings
    profile = seen.profile
    if cut is None:
        cut = settings.auto_cabin_vocab_min if profile else settings.auto_cabin_min
    wanted = normalise_label(label)

    def scored(
        reads: list[tuple[LabelCandidate, TextRead]],
    ) -> list[tuple[float, LabelCandidate, TextRead]]:
        out = []
        for candidate, read in reads:
            if profile is not None:
                quality = 1.0 if normalise_label(read.text) == wanted else 0.0
            else:
                quality = reader.matcher.match_quality(label, read.text)
            if quality > 0:
                out.append((quality * read.score, candidate, read))
        return sorted(out, key=lambda m: -m[0])

    matches = scored(seen.cabin)
    if not matches and seen.cabin:
        # A second look only when the first found nothing: other crop, both polarities.
        second = reader.second_reads(seen.stretched, [c for c, _ in seen.cabin], seen.mirrored)
        if profile is not None:
            rescored = _vocabulary_reads([r for _, r in second], profile)
            second = [(c, r) for (c, _), r in zip(second, rescored, strict=True)]
        matches = scored(second)
    if not matches:
        return None, "cabin: no label read it"
    score, candidate, read = matches[0]
    if score < cut:
        return None, f"cabin: best read {read.text!r} at {score:.2f}, below {cut:.2f}"
    others = [m for m in matches[1:] if m[1].button != candidate.button]
    if others and others[0][0] >= settings.auto_ambiguity * score:
        return None, "cabin: two buttons read it"
    button = candidate.button
    if is_display(seen.bgr, button.bbox):
        return None, f"cabin: {read.text!r} is on a lit display, not a button"
    return _Candidate(score, button, button.bbox, read.text, candidate.bbox), ""


def _same_button(a: _Candidate, b: _Candidate) -> bool:
    distance = float(np.hypot(a.button.x - b.button.x, a.button.y - b.button.y))
    return distance <= SAME_BUTTON * max(a.button.r, b.button.r)


def _reads_label_of(faces: _Candidate, cabin: _Candidate) -> bool:
    """Whether the faces answer's box is the cabin answer's label (beside its button)."""
    x, y, w, h = cabin.label_bbox
    fx, fy, fw, fh = faces.label_bbox
    cx, cy = fx + fw / 2.0, fy + fh / 2.0
    return x - 0.5 * w <= cx <= x + 1.5 * w and y - 0.5 * h <= cy <= y + 1.5 * h


def _contradicted(seen: PanelLook, candidate: _Candidate, label: str, min_score: float) -> bool:
    """Whether the cabin answer's button is a detected button that reads another label."""
    wanted = normalise_label(label)
    for (x, y, w, h), read in seen.faces:
        if not (x <= candidate.button.x <= x + w and y <= candidate.button.y <= y + h):
            continue
        text = normalise_label(read.text)
        if text and text != wanted and read.score >= min_score:
            return True
    return False


def answer(
    reader: PanelReader, seen: PanelLook, label: str, depth: np.ndarray | None = None
) -> PanelAnswer:
    """The button of floor `label` in a looked-at frame, or `found: false` with a reason.

    With a profile `label` must be one of its labels (or floors); the answer is for the
    profile's spelling of it.
    """
    if not normalise_label(label):
        return PanelAnswer(False, reason=f"floor label {label!r} has no letter or digit")
    if seen.profile is not None:
        try:
            label = seen.profile.label_for(label)
        except ProfileError as error:
            return PanelAnswer(False, reason=str(error))
    settings = reader.settings
    profile = seen.profile is not None
    faces, faces_why = _faces_candidate(reader, seen, label)
    cabin, cabin_why = _cabin_candidate(reader, seen, label, cut=0.0)
    best, pipeline, why = decide(
        seen,
        label,
        (faces, faces_why),
        (cabin, cabin_why),
        settings.auto_faces_vocab_min if profile else settings.auto_faces_min,
        settings.auto_cabin_vocab_min if profile else settings.auto_cabin_min,
    )
    if best is None:
        return PanelAnswer(False, reason=why)
    candidate = LabelCandidate(best.label_bbox, False, best.button, "on")
    match = reader.result(candidate, best.text, best.score, depth, seen.mirrored)
    return PanelAnswer(True, replace(match, bbox=best.bbox), pipeline=pipeline)


def decide(
    seen: PanelLook,
    label: str,
    faces_found: tuple[_Candidate | None, str],
    cabin_found: tuple[_Candidate | None, str],
    faces_cut: float,
    cabin_cut: float,
) -> tuple[_Candidate | None, Pipeline | None, str]:
    """(the answer, its pipeline(s), why none) from both pipelines' candidates.

    The cabin answer must reach `cabin_cut` and not fall on a detected button that reads
    another label (at `faces_cut`); when both answer they must name the same button, or
    the faces pipeline must have read the label beside the cabin answer's blank button.
    """
    faces, faces_why = faces_found
    cabin, cabin_why = cabin_found
    if cabin is not None and cabin.score < cabin_cut:
        cabin, cabin_why = None, f"cabin: best read at {cabin.score:.2f}, below {cabin_cut:.2f}"
    if cabin is not None and faces is None and _contradicted(seen, cabin, label, faces_cut):
        cabin, cabin_why = None, "cabin: its button reads another label"
    if faces is not None and cabin is not None:
        if _same_button(faces, cabin):
            return max(faces, cabin, key=lambda c: c.score), "both", ""
        if _reads_label_of(faces, cabin) and blank_button(seen, cabin.button):
            return cabin, "both", ""  # the faces read the label beside the button
        return None, None, "the two pipelines point at different buttons"
    if faces is not None:
        return faces, "faces", ""
    if cabin is not None:
        return cabin, "cabin", ""
    return None, None, f"no confident read of {label!r} ({faces_why}; {cabin_why})"


def read_panel(
    reader: PanelReader,
    bgr: np.ndarray,
    label: str,
    profile: ReadingProfile | None = None,
    mirrored: bool = False,
    depth: np.ndarray | None = None,
) -> PanelAnswer:
    """Look at a frame and answer one floor; a bad frame is `found: false` with its reason."""
    problem = check_frame(bgr)
    if problem is not None:
        return PanelAnswer(False, reason=problem)
    if profile is not None:
        try:
            profile.label_for(label)
        except ProfileError as error:
            return PanelAnswer(False, reason=str(error))
    return answer(reader, look(reader, bgr, profile, mirrored), label, depth)
