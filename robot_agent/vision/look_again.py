"""Look again instead of guessing: re-capture the panel from a little closer or aside.

When no floor answer is confident (a label too small to read from where the robot stands,
a passenger's shoulder in front of the camera, a highlight on the label), a second frame
from a small move closer to the panel or sideways usually is: more pixels per label, a
different angle on the glare. Only after these looks does the elevator handler go on to
the paper's retries and then to the automated elevator controller (3.4.2, 3.4.3).

`read_panel_with_retries(capture, label, profile)` runs the looks; the caller's `capture`
moves the robot to each look and returns a frame, so the policy here is independent of
the robot's motion API. `press_floor_button(rmc, nav, elevator, floor)` is that loop for
the agent's elevator handler: the RMC's camera and arm, the navigator's moves.
"""

from __future__ import annotations

import asyncio
import io
import logging
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from maps.model import Elevator
from robot_agent.vision.geometry import median_depth
from robot_agent.vision.panel import PanelReader, reader_for
from robot_agent.vision.panel_answer import PanelAnswer, read_panel
from robot_agent.vision.panel_profile import ProfileError, ReadingProfile, elevator_profile

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Look:
    """Where to look from, relative to where the robot stood for the first frame: metres
    towards the panel and to the robot's left (negative: right)."""

    forward_m: float = 0.0
    left_m: float = 0.0


# The first frame, then 10 cm closer (the camera is ~60 cm from the cabin's panel: a sixth
# more pixels per label), then 6 cm aside each way (another angle on a highlight or past
# an occluder), each from the closer spot.
LOOKS: tuple[Look, ...] = (Look(), Look(0.10), Look(0.10, 0.06), Look(0.10, -0.06))


@dataclass(frozen=True)
class Frame:
    """A colour frame (BGR), its depth (metres or mm, or None) and whether it is mirrored."""

    bgr: np.ndarray
    depth: np.ndarray | None = None
    mirrored: bool = True


@dataclass
class LookResult:
    """The answer that was found (or the last one), and every look's answer in order."""

    answer: PanelAnswer
    looks: list[tuple[Look, PanelAnswer]] = field(default_factory=list)


Capture = Callable[[Look], Awaitable[Frame | None]]


async def read_panel_with_retries(
    capture: Capture,
    label: str,
    profile: ReadingProfile | None = None,
    reader: PanelReader | None = None,
    looks: Sequence[Look] = LOOKS,
) -> LookResult:
    """Read `label`'s button from each look in turn until one answer is confident.

    `capture(look)` moves to the look and returns its frame (None: no frame there). The
    reading runs in a worker thread (a frame takes ~0.1 s of CPU). A floor that is not on
    the profile's panel is answered at once, without a look: another frame cannot help.
    """
    if profile is not None:
        try:
            profile.label_for(label)
        except ProfileError as error:
            return LookResult(PanelAnswer(False, reason=str(error)))
    reader = reader or reader_for(None)
    result = LookResult(PanelAnswer(False, reason="no look taken"))
    for look in looks:
        frame = await capture(look)
        if frame is None:
            answer = PanelAnswer(False, reason="no frame")
        else:
            answer = await asyncio.to_thread(
                read_panel, reader, frame.bgr, label, profile, frame.mirrored, frame.depth
            )
        result.looks.append((look, answer))
        result.answer = answer
        if answer.found:
            break
        log.info("panel, look %s: %s", look, answer.reason)
    return result


class _Camera(Protocol):
    async def camera(self, name: str) -> tuple[bytes, bytes]: ...

    async def arm_press(self, x: float, y: float, z: float) -> object: ...


class _Mover(Protocol):
    async def move(self, metres: float) -> None: ...

    async def rotate(self, degrees: float) -> None: ...


def decode_frame(png: bytes, depth_npy: bytes, mirrored: bool = True) -> Frame | None:
    """A camera reply (PNG, .npy depth) as a frame; None if the PNG does not decode."""
    import cv2

    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        return None
    try:
        depth = np.load(io.BytesIO(depth_npy), allow_pickle=False)
    except (ValueError, OSError, EOFError):
        depth = None
    return Frame(bgr, depth, mirrored)


async def press_floor_button(
    rmc: _Camera,
    nav: _Mover,
    elevator: Elevator,
    floor: int,
    looks: Sequence[Look] = LOOKS,
    errors: tuple[type[BaseException], ...] = (Exception,),
    backed_off: Callable[[tuple[float, float, float]], Awaitable[bool]] | None = None,
    backoffs: int = 2,
    min_depth_m: float | None = None,
) -> bool:
    """Find `floor`'s button on the cabin panel, looking again from the `looks`, and press
    it; True when pressed. The label comes from the elevator's panel profile (issue 18).

    Moves are made with the navigator: forward, and sideways as a turn, a short move and
    a turn back. A look closer is shortened so that the panel stays at least `min_depth_m`
    (plus `DEPTH_MARGIN_M`) away by the last frame's depth: nearer, the depth camera reads
    badly and the button could not be pressed from there. Where the button found is still
    too near, `backed_off(xyz)` moves the robot back and answers True: the button is read
    again from there (up to `backoffs` times) before it is pressed. `errors` are the
    RMC/motion errors that make a look (or the press) fail instead of raising.
    """
    label = elevator.panel_label(floor)
    profile = elevator_profile(elevator)
    at = Look()
    last: Frame | None = None

    async def capture(look: Look) -> Frame | None:
        nonlocal at, last
        ahead = look.forward_m - at.forward_m
        if ahead > 0 and min_depth_m is not None and last is not None:
            room = panel_depth_m(last)
            if room is not None:
                ahead = min(ahead, max(0.0, room - min_depth_m - DEPTH_MARGIN_M))
        there = Look(at.forward_m + ahead, look.left_m)
        try:
            await _step(nav, at, there)
            at = there
            png, depth = await rmc.camera("panel")
        except errors as exc:
            log.warning("panel look %s: %s", look, exc)
            return None
        last = decode_frame(png, depth)
        return last

    result = await read_panel_with_retries(capture, label, profile, looks=looks)
    for attempt in range(backoffs + 1):
        match = result.answer.match
        if match is None or match.xyz_arm_m is None:
            log.info("floor %s (%r) not found after %d looks", floor, label, len(result.looks))
            return False
        try:
            if backed_off is not None and await backed_off(match.xyz_arm_m):
                # Too near for good depth (the panel's middle was farther than the button):
                # read it again from where the robot now stands.
                if attempt < backoffs:
                    result = await read_panel_with_retries(capture, label, profile, looks=(at,))
                continue
            await rmc.arm_press(*match.xyz_arm_m)
        except errors as exc:
            log.info("press missed: %s", exc)
            return False
        return True
    return False


DEPTH_MARGIN_M = 0.02


def panel_depth_m(frame: Frame) -> float | None:
    """The median depth (metres) of the middle of `frame`, where the panel is; None
    without a depth image or valid readings there."""
    if frame.depth is None or frame.depth.ndim != 2:
        return None
    h, w = frame.depth.shape
    return median_depth(frame.depth, w / 2, h / 2, window_px=min(h, w) // 3)


async def _step(nav: _Mover, here: Look, there: Look) -> None:
    """Move from one look's spot to another's: sideways first (turn, move, turn back),
    then forward, so the robot faces the panel again for the frame."""
    aside = there.left_m - here.left_m
    if abs(aside) > 1e-6:
        await nav.rotate(90.0)
        await nav.move(aside)
        await nav.rotate(-90.0)
    ahead = there.forward_m - here.forward_m
    if abs(ahead) > 1e-6:
        await nav.move(ahead)
