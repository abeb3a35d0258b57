"""Every vision benchmark in one run, each printed beside its baseline (issue 5).

Entry button (HSL vs the RGB baseline), rendered cabin panels (vs the paper's 98.66 %),
real photographs (vs whole-image OCR). Options shrink the runs for a quick look.
"""

from __future__ import annotations

import argparse

import vision_entry
import vision_panel
import vision_photos


def main(entry_frames: int, panel_frames: int, photo_limit: int | None) -> None:
    vision_entry.main(entry_frames)
    print()
    vision_panel.main(panel_frames)
    print()
    vision_photos.main("valid", photo_limit)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--entry-frames", type=int, default=1000)
    parser.add_argument("--panel-frames", type=int, default=500)
    parser.add_argument("--photo-limit", type=int, default=None, help="first N valid/ images")
    args = parser.parse_args()
    main(args.entry_frames, args.panel_frames, args.photo_limit)
