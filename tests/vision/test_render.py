"""Rendered frames: seeded, consistent with their truth, mirrored correctly."""

from __future__ import annotations

import numpy as np

from robot_agent.sim.panel_render import render_entry_frame, render_panel_frame

FLOORS = ["B1", "G", "1", "2", "3", "4"]


def test_same_seed_gives_the_same_frame() -> None:
    a = render_entry_frame(5, 0.5)
    b = render_entry_frame(5, 0.5)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not np.array_equal(a[0], render_entry_frame(6, 0.5)[0])


def test_entry_truth_depth_matches_the_depth_frame() -> None:
    image, depth, truth = render_entry_frame(3, 0.55)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    button = truth.buttons[0]
    u, v = (round(c) for c in button.center_px)
    window = depth[v - 2 : v + 3, u - 2 : u + 3]
    assert abs(np.median(window[window > 0]) - button.xyz_m[2]) < 0.005


def test_panel_truth_has_every_floor_and_mirroring_flips_it() -> None:
    image, _, truth = render_panel_frame(2, FLOORS)
    mirrored, _, mirrored_truth = render_panel_frame(2, FLOORS, mirrored=True)
    assert np.array_equal(mirrored, image[:, ::-1])
    for floor in FLOORS:
        x, y, w, h = truth.button(floor).bbox
        mx, my, mw, mh = mirrored_truth.button(floor).bbox
        assert (mx, my, mw, mh) == (640 - x - w, y, w, h)
    # ADA: each label is left of its button in the unmirrored frame.
    for floor in FLOORS:
        assert truth.label_boxes[floor][0] < truth.button(floor).bbox[0]
