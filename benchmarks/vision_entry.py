"""Entry button on rendered frames: HSL vs the RGB baseline (paper 4(B): 99% vs 88.5%)."""

from __future__ import annotations

import argparse
import time

from robot_agent.sim.panel_render import render_entry_frame
from robot_agent.vision.entry import detect_entry_button


def main(frames: int = 1000) -> None:
    distances = (0.45, 0.50, 0.55, 0.60)
    hits = {"hsl": 0, "rgb": 0}
    false = {"hsl": 0, "rgb": 0}
    elapsed = {"hsl": 0.0, "rgb": 0.0}
    # CPU time too: wall time per frame grows with other jobs on the shared cores.
    cpu = {"hsl": 0.0, "rgb": 0.0}
    for seed in range(frames):
        with_lm, _, truth = render_entry_frame(seed, distances[seed % 4])
        without, _, _ = render_entry_frame(
            1_000_000 + seed, distances[seed % 4], with_landmark=False
        )
        x, y, w, h = truth.buttons[0].bbox
        for method in ("hsl", "rgb"):
            start, start_cpu = time.perf_counter(), time.process_time()
            found = detect_entry_button(with_lm, method=method)
            elapsed[method] += time.perf_counter() - start
            cpu[method] += time.process_time() - start_cpu
            if (
                found is not None
                and x <= found.center_px[0] <= x + w
                and y <= found.center_px[1] <= y + h
            ):
                hits[method] += 1
            if detect_entry_button(without, method=method) is not None:
                false[method] += 1
    print(
        f"entry button, {frames} rendered 640x480 frames, random lighting"
        f" (+{frames} without landmark)"
    )
    print(f"{'method':8}{'success':>10}{'false det':>11}{'ms/frame':>10}{'cpu ms':>8}   paper")
    for method, paper in (("hsl", "99%"), ("rgb", "88.5%")):
        print(
            f"{method:8}{100 * hits[method] / frames:9.2f}%"
            f"{100 * false[method] / frames:10.2f}%"
            f"{1000 * elapsed[method] / frames:10.2f}{1000 * cpu[method] / frames:8.2f}   {paper}"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=1000)
    main(parser.parse_args().frames)
