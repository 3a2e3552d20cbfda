"""Where a policy's failed episodes end, from ``rowturn eval``'s ``episodes.jsonl``: inside the start row
(and whether it had turned toward the turn's side there: the paper's failure, turning early inside the
row), in the headland, or inside a lane (the target or another).

Each episode's last pose is its trajectory's; a lane's rows end at the nearer of its two rows' ends.

    python tools/failure_places.py runs/recipe/eval/008000 [more evaluation folders]
"""

import argparse
import json
import math
from collections import Counter
from pathlib import Path

TURNED_DEG = 15.0
"""A heading this far (degrees) toward the turn's side counts as turned."""


def place(episode: dict) -> tuple[str, float]:
    """Where ``episode`` ended and its last heading (degrees, positive toward the turn's side)."""
    x, y, yaw = episode["trajectory"][-1]
    side = 1.0 if episode["direction"] == "left" else -1.0
    heading = math.degrees(math.atan2(math.sin(yaw), math.cos(yaw))) * side
    row_end = episode["field"]["row_end_x"]
    lane = episode["end_lane"]
    inside = lane is not None and x < min(row_end[lane], row_end[lane + 1])
    if not inside:
        return "headland", heading
    if lane == episode["start_lane"] and episode["rows_skipped"] is None:
        return ("start row, turned" if heading > TURNED_DEG else "start row, not turned"), heading
    return ("target lane" if lane == episode["target_lane"] else "another lane"), heading


def main(folders: list[Path]) -> dict:
    result = {}
    for folder in folders:
        episodes = [json.loads(line) for line in (folder / "episodes.jsonl").open()]
        failed = [e for e in episodes if not e["success"]]
        places = Counter()
        by_start = Counter()
        for e in failed:
            where, _ = place(e)
            places[where] += 1
            by_start[f"{e['initial_condition']}: {where}"] += 1
        result[str(folder)] = {
            "episodes": len(episodes),
            "failed": len(failed),
            "places": dict(places.most_common()),
            "by_initial_condition": dict(sorted(by_start.items())),
        }
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folders", type=Path, nargs="+", help="rowturn eval output folders")
    main(parser.parse_args().folders)
