"""Label candidates by character size, for photographs whose buttons are not clean circles.

The paper's candidate search (3.4.2): adaptive threshold in both polarities, connected
components of character size (ring outlines rejected), grouped into words. The cabin
reader proposes buttons first (`panel.py`); this whole-frame search is the fallback that
`PanelReader.read_text_candidates` runs on photographs.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

Box = tuple[int, int, int, int]  # x, y, w, h


@dataclass(frozen=True)
class TextCandidate:
    """A region that may hold a label; `bright_text` if it is light text on a dark ground."""

    bbox: Box
    bright_text: bool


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
) -> list[TextCandidate]:
    """Label candidates from both threshold polarities, selected by character size."""
    height = dark.shape[0]
    min_h, max_h = max(6, int(0.02 * height)), int(0.2 * height)
    found: list[TextCandidate] = []
    for mask, bright_text in ((dark, False), (bright, True)):
        for box in _group_words(_character_boxes(mask, min_h, max_h)):
            found.append(TextCandidate(box, bright_text))
    # Larger candidates first: small specks are the likeliest noise.
    found.sort(key=lambda c: -c.bbox[3])
    return found[:max_candidates]


def text_crop(
    stretched: np.ndarray, candidate: TextCandidate, pad_ratio: float = 0.3
) -> np.ndarray:
    x, y, w, h = candidate.bbox
    pad = max(2, int(pad_ratio * h))
    height, width = stretched.shape
    crop = stretched[
        max(0, y - pad) : min(height, y + h + pad), max(0, x - pad) : min(width, x + w + pad)
    ]
    # 3.4.2: invert bright text so the recogniser always sees dark text on a light ground.
    return 255 - crop if candidate.bright_text else crop
