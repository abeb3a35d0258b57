"""Floor buttons on rendered cabin panels (paper 4(B): 98.66% over 600 runs)."""

from __future__ import annotations

import argparse
import time

from robot_agent.sim.panel_render import render_panel_frame
from robot_agent.vision.panel import PanelReader

PANELS = (
    ["B1", "G", "1", "2", "3", "4", "5", "6"],
    ["1", "2", "3", "4", "5"],
    ["P2", "P1", "L", "2", "3", "4", "5", "6"],
)


def main(frames: int = 500) -> None:
    reader = PanelReader()
    reader.engine.warm_up()
    hits = wrong = 0
    elapsed = 0.0
    for seed in range(frames):
        floors = PANELS[seed % len(PANELS)]
        mirrored = seed % 2 == 1
        layout = "on" if seed % 4 == 3 else "left"
        image, _, truth = render_panel_frame(seed, floors, mirrored=mirrored, label_position=layout)
        wanted = floors[(seed // 2) % len(floors)]
        start = time.perf_counter()
        match = reader.find_floor_button(image, wanted, mirrored=mirrored)
        elapsed += time.perf_counter() - start
        if match is None:
            continue
        u, v = match.center_px
        inside = [
            b.label
            for b in truth.buttons
            if b.bbox[0] <= u <= b.bbox[0] + b.bbox[2] and b.bbox[1] <= v <= b.bbox[1] + b.bbox[3]
        ]
        if wanted in inside:
            hits += 1
        elif inside:
            wrong += 1
    print(
        f"panel buttons, {frames} rendered frames"
        " (half mirrored, 1/4 labels on buttons, random lighting)"
    )
    print(f"{'':10}{'success':>10}{'wrong btn':>11}{'ms/frame':>10}")
    print(
        f"{'ours':10}{100 * hits / frames:9.2f}%"
        f"{100 * wrong / frames:10.2f}%{1000 * elapsed / frames:10.1f}"
    )
    print(f"{'paper':10}{98.66:9.2f}%{'n/a':>11}{'n/a':>10}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=500)
    main(parser.parse_args().frames)
