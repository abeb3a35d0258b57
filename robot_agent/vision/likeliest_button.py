"""A floor no button reads outright, found as the button most likely to show its label.

The recogniser's greedy read keeps only its best characters per time step: a faint "3"
reads as nothing, a blurred "21" as "1". Its output still says how likely each button's
crop shows the floor's label (`TextRead.probability_of`, the CTC sum over alignments), and
on a panel where no button reads the floor confidently, the one button that stands out
on that probability is usually it. The rules that keep a wrong button out were measured
on the held-out photographs (docs/vision.md): the button must stand out (its probability
at least `LEAD` times every other button's), no placement by the panel's layout may name
another floor for it, and a button with a confident read of its own, or one already
answering a floor, is never taken.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

from robot_agent.vision.button_detector import Box
from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import TextRead
from robot_agent.vision.panel_layout import confident_reads, placement_votes

MIN_PROBABILITY = 0.3  # on its own
LEAD = 10.0  # times the next button's probability
# Where the layout places the floor on the button too, less is enough.
MIN_PROBABILITY_PLACED = 0.03
LEAD_PLACED = 2.0


def likeliest_button(
    buttons: Sequence[tuple[Box, TextRead]],
    label: str,
    min_score: float,
    taken: Collection[int] = (),
) -> int | None:
    """Index of the button in `buttons` most likely to show `label`, or None.

    Reads at `min_score` or more are confident; `taken` are buttons already answering
    another floor. None when a button reads `label` confidently (that is a read, not a
    search), or no button stands out by the rules above.
    """
    floor = normalise_label(label)
    confident = confident_reads(buttons, min_score)
    if not buttons or floor in confident.values():
        return None
    probability = [read.probability_of(floor) for _, read in buttons]
    best = max(range(len(buttons)), key=probability.__getitem__)
    runner_up = max(probability[:best] + probability[best + 1 :], default=0.0)
    if best in confident or best in taken:
        return None
    votes = placement_votes(buttons, min_score)[best]
    number = int(floor) if floor.isdigit() else None
    if any(placed != number for placed in votes):
        return None
    least, lead = (MIN_PROBABILITY_PLACED, LEAD_PLACED) if votes else (MIN_PROBABILITY, LEAD)
    return best if probability[best] >= max(least, lead * runner_up) else None
