"""Seeded synthetic camera frames of elevator panels, with depth and ground truth.

The simulator answers `CAMERA entry|panel` with these frames, and tests and benchmarks use
them because every pixel's truth is known. A frame is a textured wall plane seen by a
640x480 pinhole camera (the Kinect of 3.4.1 (a)) from 45-60 cm under a random yaw and
pitch, then lit: brightness, colour temperature, a sunlight gradient, specular highlights,
sensor noise and blur. Only numpy and OpenCV are used, and a frame takes a few ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.geometry import Intrinsics
from robot_agent.vision.settings import KINECT_CX, KINECT_CY, KINECT_FX, KINECT_FY

WIDTH, HEIGHT = 640, 480
INTRINSICS = Intrinsics(KINECT_FX, KINECT_FY, KINECT_CX, KINECT_CY)
# The landmark's paint in BGR: a saturated mid green (HLS hue 60).
LANDMARK_BGR = (40, 180, 40)

LightingName = Literal[
    "normal", "dim", "bright", "warm", "cool", "sunlight", "specular", "noisy", "blurred"
]
LIGHTING_NAMES: tuple[LightingName, ...] = (
    "normal",
    "dim",
    "bright",
    "warm",
    "cool",
    "sunlight",
    "specular",
    "noisy",
    "blurred",
)


@dataclass(frozen=True)
class Lighting:
    """How a frame is lit and degraded; `random` draws the mix the benchmarks use."""

    brightness: float = 1.0  # global gain
    warmth: float = 0.0  # -1 cool (bluish, ~9000 K) .. +1 warm (tungsten, ~2700 K)
    sun_strength: float = 0.0  # extra light at the bright edge of a linear gradient
    sun_angle_rad: float = 0.0
    specular_count: int = 0
    specular_gain: float = 0.0  # peak added intensity of a highlight, 0..255
    noise_sigma: float = 2.0
    blur_sigma: float = 0.0

    @classmethod
    def named(cls, name: LightingName) -> Lighting:
        """One of the test variants: each pushes one factor to the end of its range."""
        presets: dict[str, Lighting] = {
            "normal": cls(),
            "dim": cls(brightness=0.35, noise_sigma=3.0),
            "bright": cls(brightness=1.6),
            "warm": cls(warmth=1.0),
            "cool": cls(warmth=-1.0),
            "sunlight": cls(sun_strength=1.2, sun_angle_rad=0.4),
            "specular": cls(specular_count=3, specular_gain=160.0),
            "noisy": cls(noise_sigma=9.0),
            "blurred": cls(blur_sigma=2.0),
        }
        return presets[name]

    @classmethod
    def random(cls, rng: np.random.Generator, max_blur: float = 2.0) -> Lighting:
        """A random mix of all factors (the benchmark's lighting distribution).

        Half the frames are blurred, with a sigma drawn up to `max_blur` pixels.
        """
        return cls(
            brightness=float(rng.uniform(0.35, 1.6)),
            warmth=float(rng.uniform(-1.0, 1.0)),
            sun_strength=float(rng.uniform(0.0, 1.2)) if rng.random() < 0.5 else 0.0,
            sun_angle_rad=float(rng.uniform(0, 2 * np.pi)),
            specular_count=int(rng.integers(0, 4)),
            specular_gain=float(rng.uniform(60, 160)),
            noise_sigma=float(rng.uniform(1.0, 9.0)),
            blur_sigma=float(rng.uniform(0.0, max_blur)) if rng.random() < 0.5 else 0.0,
        )


@dataclass(frozen=True)
class ButtonTruth:
    """Where a rendered button is: its label, pixel box and centre, and camera-frame point."""

    label: str
    bbox: tuple[int, int, int, int]  # x, y, w, h of the button (or the landmark frame)
    center_px: tuple[float, float]
    xyz_m: tuple[float, float, float]  # camera frame: x right, y down, z forward


@dataclass(frozen=True)
class FrameTruth:
    """Everything known about a rendered frame."""

    buttons: list[ButtonTruth] = field(default_factory=list)
    mirrored: bool = False
    lighting: Lighting = field(default_factory=Lighting)
    distance_m: float = 0.5
    label_boxes: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)

    def button(self, label: str) -> ButtonTruth:
        """The button with this label (KeyError if the frame has none)."""
        for truth in self.buttons:
            if truth.label == label:
                return truth
        raise KeyError(label)


@dataclass(frozen=True)
class _View:
    """The wall plane in the camera frame and the texture that paints it."""

    origin: np.ndarray  # camera-frame point of texture coordinate (0, 0) m on the wall
    axis_s: np.ndarray  # wall "right" unit vector
    axis_t: np.ndarray  # wall "down" unit vector
    metres_per_px: float
    texture_origin_px: tuple[float, float]  # texture pixel of wall point (0, 0)

    def wall_to_camera(self, s: float, t: float) -> np.ndarray:
        return self.origin + s * self.axis_s + t * self.axis_t

    def homography(self) -> np.ndarray:
        """Texture pixel -> image pixel."""
        k = np.array(
            [[INTRINSICS.fx, 0, INTRINSICS.cx], [0, INTRINSICS.fy, INTRINSICS.cy], [0, 0, 1]]
        )
        wall_to_img = k @ np.column_stack([self.axis_s, self.axis_t, self.origin])
        j0, i0 = self.texture_origin_px
        r = self.metres_per_px
        tex_to_wall = np.array([[r, 0, -j0 * r], [0, r, -i0 * r], [0, 0, 1]])
        return wall_to_img @ tex_to_wall

    def depth(self) -> np.ndarray:
        """z of the wall plane at every pixel (float32 metres)."""
        normal = np.cross(self.axis_s, self.axis_t)
        u = (np.arange(WIDTH, dtype=np.float32) - INTRINSICS.cx) / INTRINSICS.fx
        v = (np.arange(HEIGHT, dtype=np.float32) - INTRINSICS.cy) / INTRINSICS.fy
        denom = normal[0] * u[None, :] + normal[1] * v[:, None] + normal[2]
        return (float(normal @ self.origin) / denom).astype(np.float32)


def _make_view(
    rng: np.random.Generator,
    distance_m: float,
    metres_per_px: float,
    texture_shape: tuple[int, int],
    offset_m: tuple[float, float],
) -> _View:
    yaw = rng.uniform(-0.25, 0.25)  # ~±15° perspective
    pitch = rng.uniform(-0.15, 0.15)
    cy_, sy_ = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    rot_yaw = np.array([[cy_, 0, sy_], [0, 1, 0], [-sy_, 0, cy_]])
    rot_pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rot = rot_yaw @ rot_pitch
    centre = np.array([offset_m[0], offset_m[1], distance_m])
    th, tw = texture_shape
    return _View(centre, rot[:, 0], rot[:, 1], metres_per_px, (tw / 2.0, th / 2.0))


def view_from_pose(
    camera_from_wall: np.ndarray, metres_per_px: float, texture_shape: tuple[int, int]
) -> _View:
    """The view of a wall whose frame is at `camera_from_wall` (4x4) in the camera frame.

    The wall frame: origin at the wall point the texture centre shows (the entry button,
    the panel centre), x to the right and y down as seen by a viewer facing the wall, z into
    the wall. A camera squarely in front of the origin at distance d has
    `[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, d], [0, 0, 0, 1]]`.
    """
    pose = np.asarray(camera_from_wall, dtype=float)
    if pose.shape != (4, 4):
        raise ValueError(f"camera_from_wall must be 4x4, got shape {pose.shape}")
    th, tw = texture_shape
    return _View(
        pose[:3, 3].copy(),
        pose[:3, 0].copy(),
        pose[:3, 1].copy(),
        metres_per_px,
        (tw / 2.0, th / 2.0),
    )


def _valid_depth(depth: np.ndarray) -> np.ndarray:
    """Pixels whose ray misses the wall (behind the camera, parallel) read 0 (no depth)."""
    depth[~np.isfinite(depth) | (depth <= 0.0)] = 0.0
    return depth


def _project(view: _View, s: float, t: float) -> tuple[np.ndarray, np.ndarray]:
    point = view.wall_to_camera(s, t)
    return np.array(
        [
            INTRINSICS.fx * point[0] / point[2] + INTRINSICS.cx,
            INTRINSICS.fy * point[1] / point[2] + INTRINSICS.cy,
        ]
    ), point


def _pixel_box(
    view: _View, s: float, t: float, half_w: float, half_h: float
) -> tuple[int, int, int, int]:
    corners = [
        _project(view, s + dx, t + dy)[0] for dx in (-half_w, half_w) for dy in (-half_h, half_h)
    ]
    pts = np.array(corners)
    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


def _truth(
    view: _View, label: str, s: float, t: float, half_w: float, half_h: float
) -> ButtonTruth:
    centre_px, point = _project(view, s, t)
    return ButtonTruth(
        label,
        _pixel_box(view, s, t, half_w, half_h),
        (float(centre_px[0]), float(centre_px[1])),
        tuple(float(c) for c in point),
    )


@lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    """Standard normal noise, drawn once; frames cut seeded windows from it (fast)."""
    return np.random.default_rng(12345).standard_normal((2 * HEIGHT, 2 * WIDTH)).astype(np.float32)


def _noise(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A (h, w) window of unit normal noise at a seeded offset (h <= 960, w <= 1280)."""
    bank = _noise_bank()
    h, w = shape
    y = int(rng.integers(0, bank.shape[0] - h + 1))
    x = int(rng.integers(0, bank.shape[1] - w + 1))
    window = bank[y : y + h, x : x + w]
    return window if rng.random() < 0.5 else window[::-1, ::-1]


def _brushed_metal(rng: np.random.Generator, shape: tuple[int, int], base: float) -> np.ndarray:
    """A grey brushed-steel texture: horizontal streaks plus a soft vertical sheen."""
    h, w = shape
    streaks = rng.normal(0, 6, (h, 1)).astype(np.float32) + rng.normal(0, 3, (h, w)).astype(
        np.float32
    )
    sheen = 18 * np.sin(np.linspace(0, np.pi * rng.uniform(1, 3), w, dtype=np.float32))[None, :]
    grey = streaks + sheen
    # Steel is slightly blue.
    return cv2.merge([cv2.convertScaleAbs(grey, alpha=a, beta=base * a) for a in (1.02, 1.0, 0.97)])


def _wall(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    colour = rng.uniform(150, 215, 3) * np.array([0.92, 0.98, 1.0])
    grain = _noise(rng, shape)
    return cv2.merge([cv2.convertScaleAbs(grain, alpha=3.0, beta=float(c)) for c in colour])


def _apply_lighting(image: np.ndarray, lighting: Lighting, rng: np.random.Generator) -> np.ndarray:
    img = image.astype(np.float32)
    # Colour temperature: warm light boosts red and cuts blue, cool light the reverse.
    w = lighting.warmth
    gains = np.array([1.0 - 0.28 * w, 1.0 + 0.02 * w, 1.0 + 0.28 * w], np.float32)  # B, G, R
    img = cv2.multiply(img, (*(float(g) for g in lighting.brightness * gains), 0.0))
    if lighting.sun_strength > 0:
        # Sunlight through a window: a linear ramp of warm light across the frame.
        xs = np.linspace(-1, 1, WIDTH, dtype=np.float32)[None, :]
        ys = np.linspace(-0.75, 0.75, HEIGHT, dtype=np.float32)[:, None]
        ramp = np.clip(
            0.5 + 0.5 * (np.cos(lighting.sun_angle_rad) * xs + np.sin(lighting.sun_angle_rad) * ys),
            0,
            1,
        )
        img *= (1.0 + lighting.sun_strength * ramp)[:, :, None] * np.array(
            [0.95, 1.0, 1.05], np.float32
        )
    if lighting.specular_count > 0:
        highlight = np.zeros((HEIGHT, WIDTH), np.float32)
        for _ in range(lighting.specular_count):
            cx, cy = rng.uniform(0, WIDTH), rng.uniform(0, HEIGHT)
            sigma = rng.uniform(8, 30)
            x0, x1 = int(max(cx - 3 * sigma, 0)), int(min(cx + 3 * sigma, WIDTH))
            y0, y1 = int(max(cy - 3 * sigma, 0)), int(min(cy + 3 * sigma, HEIGHT))
            if x1 <= x0 or y1 <= y0:
                continue
            gx = np.exp(-(((np.arange(x0, x1) - cx) / sigma) ** 2) / 2)
            gy = np.exp(-(((np.arange(y0, y1) - cy) / sigma) ** 2) / 2)
            highlight[y0:y1, x0:x1] += lighting.specular_gain * np.outer(gy, gx)
        img += highlight[:, :, None]
    if lighting.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), lighting.blur_sigma)
    if lighting.noise_sigma > 0:
        # Luminance noise shared by the channels plus weaker per-channel chroma noise.
        luma = lighting.noise_sigma * _noise(rng, (HEIGHT, WIDTH))
        chroma = cv2.merge([_noise(rng, (HEIGHT, WIDTH)) for _ in range(3)])
        img += cv2.merge([luma, luma, luma])
        img = cv2.scaleAdd(chroma, 0.5 * lighting.noise_sigma, img)
    # Saturates to 0..255 (a negative noise value on black folds to a small positive one).
    return cv2.convertScaleAbs(img)


def _sensor_depth(view: _View, rng: np.random.Generator) -> np.ndarray:
    """The plane's depth with Kinect-like noise (~1 mm at 0.5 m) and a few dropouts (0)."""
    depth = view.depth()
    noise = _noise(rng, depth.shape)
    depth += (0.0016 * noise) * depth
    # About 1% of pixels drop out (the tail of the same noise, beyond 2.33 sigma).
    depth[_noise(rng, depth.shape) > 2.33] = 0.0
    return depth


def _lighting_for(
    lighting: Lighting | LightingName | None, rng: np.random.Generator, max_blur: float = 2.0
) -> Lighting:
    if lighting is None:
        return Lighting.random(rng, max_blur)
    if isinstance(lighting, str):
        return Lighting.named(lighting)
    return lighting


def _wall_view(
    rng: np.random.Generator,
    distance_m: float,
    res: float,
    tex_shape: tuple[int, int],
    jitter_m: tuple[float, float],
    camera_from_wall: np.ndarray | None,
) -> tuple[_View, float]:
    """The camera's view of the wall: a random one at `distance_m`, or the given pose."""
    if camera_from_wall is None:
        offset = (
            float(rng.uniform(-jitter_m[0], jitter_m[0])),
            float(rng.uniform(-jitter_m[1], jitter_m[1])),
        )
        return _make_view(rng, distance_m, res, tex_shape, offset), distance_m
    view = view_from_pose(camera_from_wall, res, tex_shape)
    return view, float(view.origin[2])


def render_entry_frame(
    seed: int,
    distance_m: float = 0.5,
    with_landmark: bool = True,
    lighting: Lighting | LightingName | None = None,
    *,
    camera_from_wall: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, FrameTruth]:
    """(BGR uint8 640x480, depth float32 metres, truth) of the hall call panel at the door.

    The entry button sits on a steel plate; with `with_landmark` a green square frame is
    painted around it (3.4.1). Frames may also hold green distractors that are not the
    landmark (an exit sign, a filled sticker). `lighting=None` draws random lighting from
    the seed; the same arguments always give the same frame.

    By default the camera looks at the button from `distance_m` under a random offset, yaw
    and pitch. With `camera_from_wall` (4x4, see `view_from_pose`; the wall origin is the
    button's centre) the frame is rendered from exactly that pose and `distance_m` is unused:
    the simulator passes the camera's true pose, so the button is where it really is.
    """
    rng = np.random.default_rng(seed)
    light = _lighting_for(lighting, rng)
    res = 0.0015  # metres per texture pixel
    tex_shape = (640, 840)
    view, distance_m = _wall_view(rng, distance_m, res, tex_shape, (0.1, 0.07), camera_from_wall)
    texture = _wall(rng, tex_shape)
    j0, i0 = view.texture_origin_px

    def px(s: float, t: float) -> tuple[int, int]:
        return round(j0 + s / res), round(i0 + t / res)

    # The call plate (12 x 26 cm), the up button at wall (0, 0), a down button below it.
    plate_tl, plate_br = px(-0.06, -0.08), px(0.06, 0.18)
    texture[plate_tl[1] : plate_br[1], plate_tl[0] : plate_br[0]] = _brushed_metal(
        rng, (plate_br[1] - plate_tl[1], plate_br[0] - plate_tl[0]), rng.uniform(120, 190)
    )
    radius_px = round(0.016 / res)
    for t in (0.0, 0.1):
        centre = px(0.0, t)
        cv2.circle(texture, centre, radius_px + 4, (70, 70, 75), -1, cv2.LINE_AA)
        cv2.circle(texture, centre, radius_px, (175, 178, 180), -1, cv2.LINE_AA)
    if with_landmark:
        # 10 cm outer, 7 cm inner square frame around the button.
        outer, inner = px(-0.05, -0.05), px(0.05, 0.05)
        cv2.rectangle(texture, outer, inner, LANDMARK_BGR, -1)
        hole_tl, hole_br = px(-0.035, -0.035), px(0.035, 0.035)
        texture[hole_tl[1] : hole_br[1], hole_tl[0] : hole_br[0]] = _brushed_metal(
            rng, (hole_br[1] - hole_tl[1], hole_br[0] - hole_tl[0]), 160
        )
        cv2.circle(texture, px(0, 0), radius_px + 4, (70, 70, 75), -1, cv2.LINE_AA)
        cv2.circle(texture, px(0, 0), radius_px, (175, 178, 180), -1, cv2.LINE_AA)
    # Distractors in the landmark's colour that must not be taken for it.
    if rng.random() < 0.5:  # an exit sign: green, but 3:1
        s, t = rng.uniform(-0.28, -0.12), rng.uniform(-0.2, 0.2)
        cv2.rectangle(texture, px(s - 0.06, t - 0.02), px(s + 0.06, t + 0.02), LANDMARK_BGR, -1)
        cv2.putText(
            texture,
            "EXIT",
            px(s - 0.045, t + 0.012),
            cv2.FONT_HERSHEY_SIMPLEX,
            1.2,
            (235, 235, 235),
            3,
            cv2.LINE_AA,
        )
    if rng.random() < 0.5:  # a filled green sticker: square but not a frame
        s, t = rng.uniform(0.12, 0.28), rng.uniform(-0.2, 0.2)
        cv2.rectangle(texture, px(s - 0.04, t - 0.04), px(s + 0.04, t + 0.04), LANDMARK_BGR, -1)
    image = cv2.warpPerspective(
        texture,
        view.homography(),
        (WIDTH, HEIGHT),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    image = _apply_lighting(image, light, rng)
    depth = _sensor_depth(view, rng)
    if camera_from_wall is not None:
        depth = _valid_depth(depth)
    buttons = [_truth(view, "entry", 0.0, 0.0, 0.05, 0.05)] if with_landmark else []
    return image, depth, FrameTruth(buttons=buttons, lighting=light, distance_m=distance_m)


# ADA (and the paper, 3.4.2): characters 16-51 mm high; buttons at least 19 mm across.
LABEL_HEIGHT_M = 0.020  # a label left of its button
ON_LABEL_HEIGHT_M = 0.016  # a label engraved on the button face
BUTTON_RADIUS_M = 0.0125  # a button with its label left of it: 25 mm across
ON_BUTTON_RADIUS_M = 0.015  # a button that carries its label: 30 mm across
# The arm camera focuses on the panel at 45-60 cm: less defocus than the entry camera.
PANEL_MAX_BLUR = 1.2

_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX)


def _label_width(text: str, height_px: int, font: int) -> int:
    """Width in texture pixels of `text` drawn by `_draw_label` at `height_px`."""
    scale = cv2.getFontScaleFromHeight(font, height_px, 2)
    thickness = max(2, round(height_px / 9))
    return cv2.getTextSize(text, font, scale, thickness)[0][0]


def _draw_label(
    texture: np.ndarray,
    text: str,
    centre: tuple[int, int],
    height_px: int,
    font: int,
    colour: tuple[int, int, int],
) -> tuple[int, int, int, int]:
    scale = cv2.getFontScaleFromHeight(font, height_px, 2)
    thickness = max(2, round(height_px / 9))
    (tw, th), _ = cv2.getTextSize(text, font, scale, thickness)
    origin = (centre[0] - tw // 2, centre[1] + th // 2)
    cv2.putText(texture, text, origin, font, scale, colour, thickness, cv2.LINE_AA)
    return origin[0], origin[1] - th, tw, th


def render_panel_frame(
    seed: int,
    floors: list[str],
    mirrored: bool = False,
    distance_m: float = 0.5,
    label_position: Literal["left", "on"] = "left",
    lighting: Lighting | LightingName | None = None,
    *,
    camera_from_wall: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, FrameTruth]:
    """(BGR uint8 640x480, depth float32 metres, truth) of the cabin's floor button panel.

    An ADA layout (3.4.2): round buttons of 2.5 cm in one or two columns, lowest floor at
    the bottom, each label 2 cm high to the left of its button (or buttons of 3 cm with a
    1.6 cm label engraved on them), plus door-open/close and alarm buttons. Blur is at
    most PANEL_MAX_BLUR (the arm camera focuses on the panel). `mirrored` flips the frame
    as the Kinect's stream is mirrored; the truth is flipped with it. Same arguments, same
    frame.

    With `camera_from_wall` (4x4, see `view_from_pose`; the wall origin is the panel plate's
    centre) the frame is rendered from exactly that pose instead of a random one, and
    `distance_m` is unused. On the plate, floor `k` (0 = first of `floors`) of `n` sits in
    column `k // rows` and `rows - 1 - k % rows` rows from the top, with one column up to
    five floors, else two, `rows = ceil(n / columns)`; buttons 9 cm apart across and 5 cm
    apart down; the simulator's layout (`robot_agent.sim.layout`) places its buttons so.
    """
    if not floors:
        raise ValueError("a panel needs at least one floor")
    rng = np.random.default_rng(seed)
    light = _lighting_for(lighting, rng, PANEL_MAX_BLUR)
    res = 0.0008
    columns = 1 if len(floors) <= 5 else 2
    rows = -(-len(floors) // columns)
    pitch_t, pitch_s = 0.05, 0.09
    tex_shape = (700, 900)
    view, distance_m = _wall_view(rng, distance_m, res, tex_shape, (0.04, 0.03), camera_from_wall)
    texture = _wall(rng, tex_shape)
    j0, i0 = view.texture_origin_px

    def px(s: float, t: float) -> tuple[int, int]:
        return round(j0 + s / res), round(i0 + t / res)

    panel_w = columns * pitch_s + 0.05
    panel_h = (rows + 1) * pitch_t + 0.04
    top = -panel_h / 2
    tl, br = px(-panel_w / 2, top), px(panel_w / 2, top + panel_h)
    texture[tl[1] : br[1], tl[0] : br[0]] = _brushed_metal(
        rng, (br[1] - tl[1], br[0] - tl[0]), rng.uniform(130, 185)
    )
    font = _FONTS[int(rng.integers(len(_FONTS)))]
    dark_plaque = rng.random() < 0.3
    radius = BUTTON_RADIUS_M if label_position == "left" else ON_BUTTON_RADIUS_M
    radius_px = round(radius / res)
    text_px = round(LABEL_HEIGHT_M / res)
    buttons: list[ButtonTruth] = []
    label_boxes: dict[str, tuple[int, int, int, int]] = {}
    for index, label in enumerate(floors):
        column, row = index // rows, rows - 1 - index % rows  # lowest floor at the bottom
        s = -panel_w / 2 + 0.025 + column * pitch_s + 0.06
        t = top + 0.03 + row * pitch_t + pitch_t / 2
        centre = px(s, t)
        cv2.circle(texture, centre, radius_px + 5, (60, 60, 64), -1, cv2.LINE_AA)
        cv2.circle(texture, centre, radius_px, (190, 192, 195), -1, cv2.LINE_AA)
        if label_position == "on":
            box = _draw_label(
                texture, label, centre, round(ON_LABEL_HEIGHT_M / res), font, (30, 30, 30)
            )
        else:
            label_centre = px(s - 0.04, t)
            if dark_plaque:
                # The plaque encloses its text with a 4 mm margin (at least 36 mm square).
                half = round(0.018 / res)
                half_w = max(half, _label_width(label, text_px, font) // 2 + round(0.004 / res))
                cv2.rectangle(
                    texture,
                    (label_centre[0] - half_w, label_centre[1] - half),
                    (label_centre[0] + half_w, label_centre[1] + half),
                    (25, 25, 25),
                    -1,
                )
                box = _draw_label(texture, label, label_centre, text_px, font, (235, 235, 235))
            else:
                box = _draw_label(texture, label, label_centre, text_px, font, (25, 25, 25))
        label_boxes[label] = box
        buttons.append(_truth(view, label, s, t, radius, radius))
    # Door and alarm buttons in a row under the floors: not floors, must never match.
    t = top + 0.03 + rows * pitch_t + 0.02
    for k, colour in enumerate(((190, 192, 195), (190, 192, 195), (40, 190, 230))):
        centre = px(-panel_w / 2 + 0.03 + k * (panel_w - 0.06) / 2, t)
        cv2.circle(texture, centre, radius_px, colour, -1, cv2.LINE_AA)
        if k < 2:
            d = radius_px // 2
            sign = 1 if k == 0 else -1
            for side in (-1, 1):
                tip = (centre[0] + side * sign * 2, centre[1])
                base = centre[0] + side * sign * d
                pts = np.array([tip, (base, centre[1] - d), (base, centre[1] + d)], np.int32)
                cv2.fillConvexPoly(texture, pts, (30, 30, 30), cv2.LINE_AA)
    homography = view.homography()
    image = cv2.warpPerspective(
        texture,
        homography,
        (WIDTH, HEIGHT),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    image = _apply_lighting(image, light, rng)
    depth = _sensor_depth(view, rng)
    if camera_from_wall is not None:
        depth = _valid_depth(depth)
    projected_labels = {}
    for label, (x, y, w, h) in label_boxes.items():
        corners = np.array([[x, y], [x + w, y], [x, y + h], [x + w, y + h]], np.float32)[None]
        pts = cv2.perspectiveTransform(corners, homography)[0]
        x0, y0 = np.floor(pts.min(axis=0)).astype(int)
        x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
        projected_labels[label] = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    if mirrored:
        image = np.ascontiguousarray(image[:, ::-1])
        depth = np.ascontiguousarray(depth[:, ::-1])
        buttons = [_mirror(b) for b in buttons]
        projected_labels = {
            k: (WIDTH - x - w, y, w, h) for k, (x, y, w, h) in projected_labels.items()
        }
    truth = FrameTruth(
        buttons=buttons,
        mirrored=mirrored,
        lighting=light,
        distance_m=distance_m,
        label_boxes=projected_labels,
    )
    return image, depth, truth


def _mirror(button: ButtonTruth) -> ButtonTruth:
    x, y, w, h = button.bbox
    # The mirrored stream shows the scene flipped; the 3D point does not move, but a
    # mirrored stream's pixel u maps back to WIDTH-1-u before back-projection.
    return ButtonTruth(
        button.label,
        (WIDTH - x - w, y, w, h),
        (WIDTH - 1 - button.center_px[0], button.center_px[1]),
        button.xyz_m,
    )
