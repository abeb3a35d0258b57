"""The `vision` CLI: JSON contract and clear errors for bad files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from robot_agent.sim.panel_render import render_entry_frame, render_panel_frame
from robot_agent.vision.cli import main

KEYS = {"found", "center_px", "bbox", "text", "score", "xyz_m"}


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict | None, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out.strip() else None), err


def test_entry_button_json_with_arm_xyz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image, depth, truth = render_entry_frame(4, 0.5, lighting="normal")
    cv2.imwrite(str(tmp_path / "f.png"), image)
    np.save(tmp_path / "d.npy", depth)
    code, result, _ = _run(
        ["entry-button", str(tmp_path / "f.png"), "--depth", str(tmp_path / "d.npy")], capsys
    )
    assert code == 0 and result is not None and set(result) == KEYS
    assert result["found"] is True
    x, y, w, h = truth.buttons[0].bbox
    assert x <= result["center_px"][0] <= x + w and y <= result["center_px"][1] <= y + h
    assert len(result["xyz_m"]) == 3


def test_entry_button_not_found_is_exit_zero(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    image, _, _ = render_entry_frame(4, 0.5, with_landmark=False)
    cv2.imwrite(str(tmp_path / "f.png"), image)
    code, result, _ = _run(["entry-button", str(tmp_path / "f.png")], capsys)
    assert code == 0 and result == dict.fromkeys(KEYS) | {"found": False}


def test_panel_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], panel_reader: object
) -> None:
    image, depth, truth = render_panel_frame(21, ["1", "2", "3"], lighting="normal")
    cv2.imwrite(str(tmp_path / "p.png"), image)
    np.save(tmp_path / "d.npy", depth)
    code, result, _ = _run(
        ["panel", str(tmp_path / "p.png"), "--floor", "2", "--depth", str(tmp_path / "d.npy")],
        capsys,
    )
    assert code == 0 and result is not None and result["found"] and result["text"] == "2"
    x, y, w, h = truth.button("2").bbox
    assert x <= result["center_px"][0] <= x + w and y <= result["center_px"][1] <= y + h
    assert result["xyz_m"] is not None


def _bad_files(tmp_path: Path) -> dict[str, Path]:
    image, _, _ = render_entry_frame(1, 0.5)
    _, png = cv2.imencode(".png", image)
    _, jpg = cv2.imencode(".jpg", image)
    files = {
        "empty": b"",
        "truncated_png": png.tobytes()[:2000],
        "truncated_jpg": jpg.tobytes()[: len(jpg) // 2],
        "text": b"this is not an image\n" * 10,
        # A valid PNG header that claims 100000 x 100000 pixels.
        "huge": png.tobytes()[:16] + (100_000).to_bytes(4, "big") * 2 + png.tobytes()[24:200],
    }
    paths = {}
    for name, data in files.items():
        path = tmp_path / f"{name}.png"
        path.write_bytes(data)
        paths[name] = path
    paths["missing"] = tmp_path / "missing.png"
    return paths


@pytest.mark.parametrize(
    "name", ["empty", "truncated_png", "truncated_jpg", "text", "huge", "missing"]
)
def test_bad_image_files_give_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    path = _bad_files(tmp_path)[name]
    code, result, err = _run(["entry-button", str(path)], capsys)
    assert code == 2 and result is None
    assert err.startswith("error: ") and str(path) in err


def test_bad_depth_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image, _, _ = render_entry_frame(1, 0.5)
    cv2.imwrite(str(tmp_path / "f.png"), image)
    (tmp_path / "d.npy").write_bytes(b"garbage")
    np.save(tmp_path / "small.npy", np.zeros((10, 10), np.float32))
    for depth in ("d.npy", "small.npy"):
        code, _, err = _run(
            ["entry-button", str(tmp_path / "f.png"), "--depth", str(tmp_path / depth)], capsys
        )
        assert code == 2 and "error:" in err


def test_module_runs_as_a_script(tmp_path: Path) -> None:
    (tmp_path / "x.png").write_bytes(b"")
    done = subprocess.run(
        [sys.executable, "-m", "robot_agent.vision.cli", "entry-button", str(tmp_path / "x.png")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "empty" in done.stderr


def test_a_malformed_setting_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    image, _, _ = render_entry_frame(4, 0.5, lighting="normal")
    cv2.imwrite(str(tmp_path / "f.png"), image)
    monkeypatch.setenv("LABFLEET_VISION_PHOTO_LAYOUT", "maybe")
    for argv in (
        ["entry-button", str(tmp_path / "f.png")],
        ["panel", str(tmp_path / "f.png"), "--floor", "3"],
    ):
        code, result, err = _run(argv, capsys)
        assert code == 2 and result is None
        assert "LABFLEET_VISION_PHOTO_LAYOUT" in err and "boolean" in err, err
