"""Reading camera frames and depth frames from files, with clear errors for bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from robot_agent.vision.settings import VisionSettings, default_settings


class VisionInputError(ValueError):
    """A file is not a usable image or depth frame; the message says why."""


def _read_bytes(path: Path, max_bytes: int) -> bytes:
    if not path.is_file():
        raise VisionInputError(f"{path}: no such file")
    size = path.stat().st_size
    if size == 0:
        raise VisionInputError(f"{path}: file is empty")
    if size > max_bytes:
        raise VisionInputError(f"{path}: file is {size} bytes, more than the limit of {max_bytes}")
    return path.read_bytes()


def _header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header without decoding, to refuse huge images early."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] == b"\xff\xd8":
        i = 2
        while i + 9 < len(data):
            if data[i] != 0xFF:
                return None
            marker = data[i + 1]
            length = int.from_bytes(data[i + 2 : i + 4], "big")
            if marker in (0xC0, 0xC1, 0xC2):
                return int.from_bytes(data[i + 7 : i + 9], "big"), int.from_bytes(
                    data[i + 5 : i + 7], "big"
                )
            i += 2 + length
    return None


def load_image(path: str | Path, settings: VisionSettings | None = None) -> np.ndarray:
    """The BGR uint8 image in `path`; VisionInputError if it is missing, empty, too large,
    truncated or not an image OpenCV can decode."""
    settings = settings or default_settings()
    path = Path(path)
    data = _read_bytes(path, settings.max_file_bytes)
    size = _header_size(data)
    if size is not None and size[0] * size[1] > settings.max_image_pixels:
        raise VisionInputError(
            f"{path}: image is {size[0]}x{size[1]} pixels,"
            f" more than the limit of {settings.max_image_pixels}"
        )
    if data[:2] == b"\xff\xd8" and not data.rstrip(b"\x00").endswith(b"\xff\xd9"):
        raise VisionInputError(f"{path}: JPEG data is truncated (no end-of-image marker)")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise VisionInputError(f"{path}: not a readable image (or the file is truncated)")
    if image.shape[0] * image.shape[1] > settings.max_image_pixels:
        raise VisionInputError(
            f"{path}: image is {image.shape[1]}x{image.shape[0]} pixels, too large"
        )
    return image


def load_depth(
    path: str | Path, shape: tuple[int, int] | None = None, settings: VisionSettings | None = None
) -> np.ndarray:
    """A depth frame from a .npy file: 2D, float metres or integer millimetres.

    With `shape` (height, width) the frame must match the image it belongs to.
    """
    settings = settings or default_settings()
    path = Path(path)
    _read_bytes(path, settings.max_file_bytes)
    try:
        depth = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise VisionInputError(f"{path}: not a readable .npy depth frame ({error})") from error
    if depth.ndim != 2 or not (
        np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)
    ):
        raise VisionInputError(
            f"{path}: depth must be a 2D numeric array, got {depth.dtype} {depth.shape}"
        )
    if shape is not None and depth.shape != shape:
        raise VisionInputError(f"{path}: depth is {depth.shape}, the image is {shape}")
    return depth
