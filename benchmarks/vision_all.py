"""Every vision benchmark in one run (issues 5 and 18).

The entry button (HSL vs the RGB baseline), then the default panel reading (`--layout
auto`, what a robot uses) without and with a panel profile: rendered panels of both
renderers (held-out seeds and tuning seeds) and the real photographs of valid/, overall
and by button size, hit / wrong / ms per image. `--legacy` also runs the single-pipeline
benchmarks of issue 5 (`vision_panel.py`, `vision_photos.py` with whole-image OCR).
Options shrink the runs for a quick look.
"""

from __future__ import annotations

import argparse

import vision_default
import vision_entry
import vision_panel
import vision_photos


def main(
    entry_frames: int, seeds: int | None, photo_limit: int | None, legacy: bool, panel_frames: int
) -> None:
    vision_entry.main(entry_frames)
    print()
    vision_default.main(photo_limit, seeds)
    if legacy:
        print()
        vision_panel.main(panel_frames)
        print()
        vision_photos.main("valid", photo_limit)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--entry-frames", type=int, default=1000)
    parser.add_argument("--seeds", type=int, default=None, help="first N seeds of each range")
    parser.add_argument("--photo-limit", type=int, default=None, help="first N valid/ images")
    parser.add_argument("--legacy", action="store_true", help="also issue 5's benchmarks")
    parser.add_argument("--panel-frames", type=int, default=500, help="with --legacy")
    args = parser.parse_args()
    main(args.entry_frames, args.seeds, args.photo_limit, args.legacy, args.panel_frames)
