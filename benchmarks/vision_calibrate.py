"""Choose the default reader's cuts (`VisionSettings.auto_*`) on training data (issue 18).

Measured on the held-out tenth of the photographs' train/ split (images 1270 on: the
networks never trained on them) and on the tuning seeds of both renderers
(`vision_cases.TUNING_SEEDS`); never on valid/ or the held-out seeds. For each cut of the
faces pipeline and of the cabin pipeline it prints hit / wrong without a profile and with
one, and names the lowest cuts whose wrong-button rate stays within the budget on the
photographs and on the rendered panels.

    cd benchmarks && python vision_calibrate.py [--photo-limit N] [--seeds N]
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections import Counter
from pathlib import Path

from vision_cases import TUNING_SEEDS, Case, photo_cases, rendered_cases

from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_answer import _cabin_candidate, _faces_candidate, decide, look
from robot_agent.vision.settings import VisionSettings

FACES_CUTS = (0.75, 0.8, 0.85, 0.9, 0.95)
CABIN_CUTS = (0.7, 0.8, 0.9, 0.95, 0.98, 1.01)  # 1.01: the cabin pipeline off
WRONG_BUDGET = 0.8  # % of queries, on each kind of frame: margin under the 1 % aim


def records(reader: PanelReader, cases: list[Case], with_profile: bool) -> list[dict]:
    """Per query: the outcome of `panel_answer.decide` at every pair of cuts."""
    readers = {
        cut: PanelReader(
            reader.settings.model_copy(update={"auto_faces_min": cut, "auto_faces_vocab_min": cut}),
            engine=reader.engine,
        )
        for cut in FACES_CUTS
    }
    out = []
    for case in cases:
        seen = look(reader, case.image, case.profile if with_profile else None, case.mirrored)
        for floor in case.floors:
            label = seen.profile.label_for(floor) if seen.profile else floor
            cabin = _cabin_candidate(reader, seen, label, cut=0.0)
            record: dict = {"source": case.source}
            for fc, cut_reader in readers.items():
                faces = _faces_candidate(cut_reader, seen, label)
                for cc in CABIN_CUTS:
                    best, _, _ = decide(seen, label, faces, cabin, fc, cc)
                    point = (best.button.x, best.button.y) if best else None
                    record[f"{fc}/{cc}"] = case.judge(floor, point) if best else "none"
            out.append(record)
    return out


def decide_at(record: dict, faces_cut: float, cabin_cut: float) -> str:
    return record[f"{faces_cut}/{cabin_cut}"]


def table(name: str, recs: list[dict]) -> dict[tuple[float, float], dict[str, dict[str, float]]]:
    sources = sorted({r["source"] for r in recs})
    print(f"\n{name}: hit / wrong % per kind of frame ({len(recs)} queries)")
    print(f"{'faces':>6}{'cabin':>6}  " + "".join(f"{s:>18}" for s in sources))
    result = {}
    for fc, cc in itertools.product(FACES_CUTS, CABIN_CUTS):
        row = {}
        for source in sources:
            mine = [r for r in recs if r["source"] == source]
            counts = Counter(decide_at(r, fc, cc) for r in mine)
            row[source] = {k: 100 * counts[k] / len(mine) for k in ("hit", "wrong")}
        result[(fc, cc)] = row
        cells = "".join(f"{row[s]['hit']:10.1f} {row[s]['wrong']:6.2f}" for s in sources)
        print(f"{fc:6.2f}{cc:6.2f}  {cells}")
    return result


def choose(result: dict, budget: float = WRONG_BUDGET) -> tuple[float, float]:
    """The cuts with the most hits within the wrong-button budget on every kind of frame."""
    allowed = [
        (cuts, row)
        for cuts, row in result.items()
        if all(v["wrong"] <= budget for v in row.values())
    ]
    if not allowed:
        return (max(FACES_CUTS), max(CABIN_CUTS))
    return max(allowed, key=lambda item: sum(v["hit"] for v in item[1].values()))[0]


def main(photo_limit: int | None, seeds: int, save: str | None = None) -> None:
    settings = VisionSettings(floor_aliases={})
    reader = PanelReader(settings)
    reader.engine.warm_up()
    cases = list(photo_cases("train", 1270, photo_limit))
    for source, seed_range in TUNING_SEEDS.items():
        cases += list(rendered_cases(source, seed_range[:seeds]))
    for name, with_profile in (("no profile", False), ("with profile", True)):
        recs = records(reader, cases, with_profile)
        if save:
            Path(f"{save}.{'profile' if with_profile else 'none'}.json").write_text(
                json.dumps(recs)
            )
        result = table(name, recs)
        for budget in (WRONG_BUDGET, 1.0):
            fc, cc = choose(result, budget)
            print(f"{name}: chosen faces cut {fc}, cabin cut {cc} (wrong <= {budget} % each)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--photo-limit", type=int, default=None)
    parser.add_argument("--seeds", type=int, default=200, help="tuning frames per renderer")
    parser.add_argument("--save", help="also write the records to SAVE.none.json / .profile.json")
    args = parser.parse_args()
    main(args.photo_limit, args.seeds, args.save)
