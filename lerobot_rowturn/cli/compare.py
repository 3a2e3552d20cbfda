"""Compare evaluations run on the same seeds: success with 95% intervals, overall, per initial condition
and per task (where the evaluations cover several), and each arm's difference from the first (Newcombe's
interval), as a Markdown table.

Each ARM is ``NAME=DIR`` with ``DIR`` the ``--out`` of a ``rowturn eval``, or an evaluation folder of
``rowturn recipe`` or ``rowturn dagger`` (on several tasks: the pooled one); the arms must have
evaluated exactly the same seeds and tasks, so that they differ only in what was evaluated.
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


def _evaluation(folder: Path) -> tuple[dict[str, Any], list[tuple[int, str, int]]]:
    """The metrics ``rowturn eval`` wrote in ``folder`` and the seed and task of each of its episodes."""
    from lerobot_rowturn.evaluation.metrics import read_jsonl
    from lerobot_rowturn.evaluation.runners import EPISODES_FILE

    metrics_file = folder / "metrics.json"
    if not metrics_file.is_file() or not (folder / EPISODES_FILE).is_file():
        raise FileNotFoundError(f"{folder} is not a rowturn eval output (no metrics.json or {EPISODES_FILE})")
    metrics = json.loads(metrics_file.read_text())
    n = metrics["overall"]["episodes"]
    episodes = read_jsonl(folder / EPISODES_FILE, start_seed=metrics["seed"], n_episodes=n)
    return metrics, sorted((e["seed"], e["direction"], e["rows_to_skip"]) for e in episodes)


def _cell(summary: dict[str, Any]) -> str:
    lo, hi = summary["success_ci95"]
    return f"{summary['successes']}/{summary['episodes']} [{lo:.2f}, {hi:.2f}]"


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lerobot_rowturn.evaluation.metrics import difference_interval

    arms = [_arm(a) for a in args.arms]
    if len(arms) < 2 or len({name for name, _ in arms}) < len(arms):
        raise ValueError("give two or more arms with distinct names")
    evaluations = {name: _evaluation(folder) for name, folder in arms}
    (ref, (ref_metrics, ref_seeds)), *others = evaluations.items()
    for name, (_, seeds) in others:
        if seeds != ref_seeds:
            raise ValueError(
                f"arm {name!r} evaluated other seeds or tasks than {ref!r}: compare on the same ones"
            )

    tasks = list(ref_metrics.get("by_task", {})) if len(ref_metrics.get("by_task", {})) > 1 else []
    header = ["arm", "success [95% CI]", *INITIAL_CONDITIONS, *tasks, f"difference from {ref} [95% CI]"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    numbers = [seed for seed, _, _ in ref_seeds]
    summary: dict[str, Any] = {"seeds": [min(numbers), max(numbers)], "episodes": len(ref_seeds), "arms": {}}
    k0, n0 = ref_metrics["overall"]["successes"], ref_metrics["overall"]["episodes"]
    for name, (metrics, _) in evaluations.items():
        overall, by_init = metrics["overall"], metrics["by"]["initial_condition"]
        k, n = overall["successes"], overall["episodes"]
        per_init = [_cell(by_init[init]) if init in by_init else "-" for init in INITIAL_CONDITIONS]
        per_init += [_cell(metrics["by_task"][task]) for task in tasks]
        diff = None if name == ref else difference_interval(k0, n0, k, n)
        delta = "" if diff is None else f"{k / n - k0 / n0:+.2f} [{diff[0]:+.2f}, {diff[1]:+.2f}]"
        lines.append(f"| {name} | {_cell(overall)} | {' | '.join(per_init)} | {delta} |")
        summary["arms"][name] = {
            "successes": k,
            "success_rate": overall["success_rate"],
            "difference_ci95": diff,
        }
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out is not None:
        args.out.write_text(table)
        summary["out"] = str(args.out)
    return summary
