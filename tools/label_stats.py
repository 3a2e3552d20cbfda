"""How the recorded actions of raw episodes turn: the mean |v| and |omega| of the labels, the share of steps
turning faster than ``FAST_OMEGA``, the mean step-to-step change of omega, and where the executed command
differs from the label (DART, DAgger), the mean |label - command| of omega. Compares the MPC's own
demonstrations with DAgger's labels along a policy's path, or with a takeover round's.

    python tools/label_stats.py runs/recipe/raw/mpc runs/recipe/dagger/raw/round_01 [--episodes 80]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_rowturn.data.episodes import read_episode

FAST_OMEGA = 2.0
"""rad/s: a turn this fast or faster counts as fast."""


def folder_stats(folder: Path, episodes: int | None) -> dict:
    paths = sorted(p for p in folder.iterdir() if (p / "meta.json").is_file())[:episodes]
    if not paths:
        raise SystemExit(f"{folder}: no raw episodes (folders with a meta.json)")
    steps = [read_episode(p).steps for p in paths]
    label = np.concatenate([s["action"] for s in steps])
    command = np.concatenate([s["command"] for s in steps])
    change = np.mean([np.abs(np.diff(s["action"][:, 1])).mean() for s in steps if len(s["action"]) > 1])
    return {
        "episodes": len(paths),
        "frames": len(label),
        "mean_abs_v": round(float(np.abs(label[:, 0]).mean()), 3),
        "mean_abs_omega": round(float(np.abs(label[:, 1]).mean()), 3),
        "fast_omega_share": round(float((np.abs(label[:, 1]) >= FAST_OMEGA).mean()), 3),
        "mean_abs_omega_change": round(float(change), 3),
        "mean_abs_label_minus_command_omega": round(float(np.abs(label[:, 1] - command[:, 1]).mean()), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="raw episode folders (one source each)")
    parser.add_argument("--episodes", type=int, help="the first N episodes of each folder (default: all)")
    args = parser.parse_args()
    print(json.dumps({str(f): folder_stats(f, args.episodes) for f in args.folders}, indent=1))


if __name__ == "__main__":
    main()
