"""`labfleet vision panel` with a profile, and bad input without a traceback (issue 18)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robot_agent.sim.panel_render import Lighting, render_entry_frame
from robot_agent.sim.panel_render_varied import render_varied_panel
from robot_agent.vision.cli import main

KEYS = {"found", "center_px", "bbox", "text", "score", "xyz_m", "reason"}
LABELS = ("-1", "0", "1", "2")


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict | None, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out.strip() else None), err


@pytest.fixture()
def panel(tmp_path: Path):
    bgr, depth, truth = render_varied_panel(
        41, LABELS, side="left", shape="round", lighting=Lighting(noise_sigma=1.5)
    )
    cv2.imwrite(str(tmp_path / "p.png"), bgr)
    np.save(tmp_path / "d.npy", depth)
    return tmp_path / "p.png", tmp_path / "d.npy", truth


def test_labels_give_the_button_of_a_floor_under_the_ground(
    panel, capsys: pytest.CaptureFixture[str], panel_reader: object
) -> None:
    image, depth, truth = panel
    argv = ["panel", str(image), "--floor", "-1", "--labels", ",".join(LABELS)]
    code, result, _ = _run([*argv, "--depth", str(depth)], capsys)
    assert code == 0 and result is not None and set(result) == KEYS
    assert result["found"] and result["text"] == "-1" and result["reason"] is None
    x, y, w, h = truth.button("-1").bbox
    assert x <= result["center_px"][0] <= x + w and y <= result["center_px"][1] <= y + h
    assert result["xyz_m"] is not None


def test_a_profile_file_maps_a_floor_number_to_its_label(
    panel, tmp_path: Path, capsys: pytest.CaptureFixture[str], panel_reader: object
) -> None:
    image, _, truth = panel
    profile = tmp_path / "profile.yaml"
    profile.write_text("labels: {-1: '-1', 0: '0', 1: '1', 2: '2'}\nlabel_side: left\n")
    code, result, _ = _run(["panel", str(image), "--floor", "2", "--profile", str(profile)], capsys)
    assert code == 0 and result["found"] and result["text"] == "2"
    x, y, w, h = truth.button("2").bbox
    assert x <= result["center_px"][0] <= x + w and y <= result["center_px"][1] <= y + h


def test_a_floor_not_on_the_profile_or_a_bad_profile_is_exit_2(
    panel, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    image, _, _ = panel
    code, result, err = _run(["panel", str(image), "--floor", "7", "--labels", "-1,0,1"], capsys)
    assert code == 2 and result is None and "'7' is not on this panel" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("labels: {1: '1'}\nlabel_side: sideways\n")
    code, _, err = _run(["panel", str(image), "--floor", "1", "--profile", str(bad)], capsys)
    assert code == 2 and err.startswith("error: ") and "label_side" in err
    code, _, err = _run(
        ["panel", str(image), "--floor", "1", "--profile", str(bad), "--labels", "1"], capsys
    )
    assert code == 2 and "not both" in err


def test_tiny_blank_and_huge_images_never_give_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], panel_reader: object
) -> None:
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), np.zeros((1, 1, 3), np.uint8))
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640, 3), 200, np.uint8))
    for path, why in ((tiny, "too small"), (blank, "blank")):
        code, result, _ = _run(["panel", str(path), "--floor", "1"], capsys)
        assert code == 0 and result["found"] is False and why in result["reason"]
    # A valid PNG header that claims 12,000 x 9,000 pixels: refused before decoding.
    _, png = cv2.imencode(".png", render_entry_frame(1, 0.5)[0])
    data = png.tobytes()
    huge = tmp_path / "huge.png"
    huge.write_bytes(
        data[:16] + (12_000).to_bytes(4, "big") + (9_000).to_bytes(4, "big") + data[24:]
    )
    code, result, err = _run(["panel", str(huge), "--floor", "1"], capsys)
    assert code == 2 and result is None and "12000x9000" in err
    unreadable = tmp_path / "garbage.png"
    unreadable.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 64)
    code, result, err = _run(["panel", str(unreadable), "--floor", "1"], capsys)
    assert code == 2 and result is None and err.startswith("error: ")
