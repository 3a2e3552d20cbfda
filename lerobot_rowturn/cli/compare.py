"""Compare evaluations run on the same seeds: success with 95% intervals, overall and per initial
condition, and each arm's difference from the first (Newcombe's interval), as a Markdown table.

Each ARM is ``NAME=DIR`` with ``DIR`` the ``--out`` of a ``rowturn eval``; the arms must have evaluated
exactly the same seeds, so that they differ only in what was evaluated.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from lerobot_rowturn.constants import INITIAL_CONDITIONS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "arms", nargs="+", metavar="NAME=DIR", help="two or more evaluations; the first is the reference"
    )
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")


def _arm(text: str) -> tuple[str, Path]:
    name, sep, folder = text.partition("=")
    if not sep or not name or not folder:
        raise ValueError(f"an arm is NAME=DIR (a rowturn eval --out), got {text!r}")
    return name, Path(folder)


def _episodes(folder: Path) -> list[dict[str, Any]]:
    from lerobot_rowturn.cli.evaluate import EPISODES_FILE
    from lerobot_rowturn.evaluation.metrics import read_jsonl

    metrics_file = folder / "metrics.json"
    if not metrics_file.is_file() or not (folder / EPISODES_FILE).is_file():
        raise FileNotFoundError(f"{folder} is not a rowturn eval output (no metrics.json or {EPISODES_FILE})")
    metrics = json.loads(metrics_file.read_text())
    n = metrics["overall"]["episodes"]
    return read_jsonl(folder / EPISODES_FILE, start_seed=metrics["seed"], n_episodes=n)


def _cell(k: int, n: int) -> str:
    from lerobot_rowturn.evaluation.metrics import wilson_interval

    lo, hi = wilson_interval(k, n) or (0.0, 0.0)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lerobot_rowturn.evaluation.metrics import difference_interval

    arms = [_arm(a) for a in args.arms]
    if len(arms) < 2 or len({name for name, _ in arms}) < len(arms):
        raise ValueError("give two or more arms with distinct names")
    episodes = {name: _episodes(folder) for name, folder in arms}
    seeds = {name: sorted(e["seed"] for e in eps) for name, eps in episodes.items()}
    (ref, ref_seeds), *others = seeds.items()
    for name, s in others:
        if s != ref_seeds:
            raise ValueError(f"arm {name!r} evaluated other seeds than {ref!r}: compare on the same seeds")

    def counts(eps: list[dict[str, Any]], init: str | None = None) -> tuple[int, int]:
        chosen = [e for e in eps if init is None or e["initial_condition"] == init]
        return sum(bool(e["success"]) for e in chosen), len(chosen)

    header = ["arm", "success [95% CI]", *INITIAL_CONDITIONS, f"difference from {ref} [95% CI]"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    summary: dict[str, Any] = {"seeds": [ref_seeds[0], ref_seeds[-1]], "episodes": len(ref_seeds), "arms": {}}
    k0, n0 = counts(episodes[ref])
    for name, eps in episodes.items():
        k, n = counts(eps)
        per_init = [_cell(*counts(eps, init)) if counts(eps, init)[1] else "-" for init in INITIAL_CONDITIONS]
        diff = difference_interval(k0, n0, k, n)
        delta = "" if name == ref else f"{k / n - k0 / n0:+.2f} [{diff[0]:+.2f}, {diff[1]:+.2f}]"
        lines.append(f"| {name} | {_cell(k, n)} | {' | '.join(per_init)} | {delta} |")
        summary["arms"][name] = {
            "successes": k,
            "success_rate": round(k / n, 4),
            "difference_ci95": None if name == ref else diff,
        }
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out is not None:
        args.out.write_text(table)
        summary["out"] = str(args.out)
    return summary
