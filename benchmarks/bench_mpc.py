"""MPC expert benchmark: solve time per control step, planner comparison, and collection throughput.

    python benchmarks/bench_mpc.py [--episodes 4] [--planner-seeds 0] [--collect 0]

Targets: solve median <= 10 ms and p95 <= 30 ms; collection >= 10 episodes/min with 2 workers at the
default camera size; with Ray installed, the same collection as Ray tasks and its rate over the local
workers' (``ray_over_local``). ``--planner-seeds N`` runs both turn shapes on seeds ``0..N-1`` (both
directions, skip 1-2, both initial conditions) and reports success and plant contacts.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import tempfile
from typing import Any

import numpy as np

from lerobot_rowturn.cli import collect
from lerobot_rowturn.data.recording import run_episode
from lerobot_rowturn.experts.mpc import MPCController
from lerobot_rowturn.sim.env import CornRowTurnEnv


def _episodes(kind: str, seeds: range) -> tuple[list[dict[str, Any]], list[float]]:
    env = CornRowTurnEnv(
        image_height=16, image_width=16, camera_noise=False, direction=("left", "right"), rows_to_skip=(1, 2)
    )
    outcomes, solve_times = [], []
    for seed in seeds:
        controller = MPCController(kind=kind)
        outcome, _ = run_episode(env, controller, seed=seed, source="mpc")
        outcomes.append(outcome)
        solve_times += controller.solve_times
    env.close()
    return outcomes, solve_times


def solve_times(episodes: int) -> dict[str, float]:
    _, times = _episodes("smooth", range(1000, 1000 + episodes))
    ms = 1e3 * np.asarray(times)
    return {
        "solve_ms_median": round(float(np.median(ms)), 2),
        "solve_ms_p95": round(float(np.percentile(ms, 95)), 2),
        "solve_ms_max": round(float(ms.max()), 2),
        "solves": len(ms),
    }


def compare_planners(seeds: int) -> dict[str, dict[str, float]]:
    results = {}
    for kind in ("smooth", "ellipse"):
        outcomes, _ = _episodes(kind, range(seeds))
        contacts = [o["contacts"] for o in outcomes]
        results[kind] = {
            "success_rate": float(np.mean([o["success"] for o in outcomes])),
            "mean_contacts": float(np.mean(contacts)),
            "median_contacts": float(np.median(contacts)),
        }
    return results


def collection_rate(episodes: int, workers: int = 2, ray: bool = False) -> dict[str, Any]:
    """``rowturn collect --expert=mpc`` on ``workers`` local processes, or as tasks on a local Ray of as
    many CPUs (its start-up included, as a user sees it)."""
    parser = argparse.ArgumentParser()
    collect.add_arguments(parser)
    with tempfile.TemporaryDirectory() as out:
        argv = ["--episodes", str(episodes), "--workers", str(workers), "--seed", "5000", "--out", out]
        return collect.run(parser.parse_args(argv + (["--ray"] if ray else [])))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="episodes for the solve-time figures")
    parser.add_argument("--planner-seeds", type=int, default=0)
    parser.add_argument("--collect", type=int, default=0, help="episodes for the collection rate (0: skip)")
    args = parser.parse_args(argv)
    results: dict[str, Any] = {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)}
    results.update(solve_times(args.episodes))
    if args.planner_seeds:
        results["planners"] = compare_planners(args.planner_seeds)
    if args.collect:
        rate = collection_rate(args.collect)
        results["collection"] = {k: rate[k] for k in ("episodes", "success_rate", "episodes_per_min")}
        if importlib.util.find_spec("ray") is not None:  # the same episodes as Ray tasks, right after
            ray_rate = collection_rate(args.collect, ray=True)
            results["collection_ray"] = {
                k: ray_rate[k] for k in ("episodes", "success_rate", "episodes_per_min")
            }
            results["ray_over_local"] = round(ray_rate["episodes_per_min"] / rate["episodes_per_min"], 3)
    print(json.dumps(results, sort_keys=True))
    return results


if __name__ == "__main__":
    main()
