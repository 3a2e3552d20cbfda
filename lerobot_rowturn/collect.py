"""Collect raw demonstration episodes with an expert controller, in parallel workers.

Episode ``k`` uses seed ``seed + k``; an episode already on disk (same source and seed) is skipped and its
stored outcome counted. One on disk that does not read back whole (`episodes.read_episode`) is moved aside
to ``.damaged-<episode>`` in ``--out`` (kept, and ignored by ``convert``) and collected again. Each worker
owns one env, so results do not depend on the number of workers. The options are checked (env, expert)
before any worker starts.
Failed episodes are written too (their outcome says so). Add an expert by registering a
``factory(seed, args) -> Controller`` in `EXPERTS`.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_rowturn import synthetic_operator
from lerobot_rowturn.episodes import EpisodeError, read_episode, remove_stale_temporaries
from lerobot_rowturn.recording import Controller, episode_id


@dataclass(frozen=True)
class Expert:
    source: str
    """The episodes' ``source`` (one of `episodes.SOURCES`)."""
    factory: Callable[[int, argparse.Namespace], Controller]
    """Builds a fresh controller for the episode with this seed."""


def _mpc(seed: int, args: argparse.Namespace) -> Controller:
    from lerobot_rowturn.mpc import MPCController
    from lerobot_rowturn.perturb import DartPerturbation

    controller = MPCController(kind=args.planner)
    return DartPerturbation(controller, seed, args.dart_scale) if args.perturb == "dart" else controller


EXPERTS: dict[str, Expert] = {
    "mpc": Expert("mpc", _mpc),
    "synthetic-teleop": Expert(synthetic_operator.SOURCE, synthetic_operator.from_args),
}


def _int_choices(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected an integer or a comma-separated list, got {text!r}"
        ) from e


def _names(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--expert", choices=sorted(EXPERTS), default="mpc", help="demonstration source")
    parser.add_argument("--episodes", type=int, default=10, help="number of episodes")
    parser.add_argument("--workers", type=int, default=2, help="parallel worker processes, one env each")
    parser.add_argument("--seed", type=int, default=0, help="episode k uses seed + k")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="folder of raw episodes; a damaged one there is moved aside to .damaged-<episode> and redone",
    )
    parser.add_argument("--preset", default="default", help="field preset (default, paper)")
    parser.add_argument(
        "--direction", choices=("left", "right", "random"), default="random", help="turn side"
    )
    parser.add_argument("--rows-to-skip", type=_int_choices, default=(1, 2), help="a value or e.g. 1,2")
    parser.add_argument(
        "--initial-condition", choices=("in_row", "row_end", "random"), default="random", help="start pose"
    )
    parser.add_argument("--init-noise-scale", type=float, default=1.0, help="widens the initial pose noise")
    parser.add_argument(
        "--perturb", choices=("off", "dart"), default="off", help="MPC: DART-style noise on executed commands"
    )
    parser.add_argument("--dart-scale", type=float, default=1.0, help="MPC: scales the DART noise")
    parser.add_argument(
        "--crash-rate", type=float, default=0.5, help="synthetic-teleop: share of episodes with a crash"
    )
    parser.add_argument("--planner", choices=("smooth", "ellipse"), default="smooth", help="MPC turn shape")
    parser.add_argument("--image-height", type=int, default=96, help="camera image height (pixels)")
    parser.add_argument("--image-width", type=int, default=128, help="camera image width (pixels)")
    add_state_features_argument(parser)
    parser.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="step limit (default: 300 for mpc, 400 for synthetic-teleop)",
    )


def add_state_features_argument(parser: argparse.ArgumentParser) -> None:
    """``--state-features``, shared by ``collect`` and ``teleop``."""
    parser.add_argument(
        "--state-features",
        type=_names,
        default=("velocity",),
        help="what the observation's state holds, comma-separated from velocity,heading,displacement,goal "
        "(velocity alone is the paper's [v, omega]; see CornRowTurnEnv.STATE_FEATURES)",
    )


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """`CornRowTurnEnv` keywords from the stage options shared by ``collect`` and ``teleop``."""
    return {
        "preset": args.preset,
        "direction": ("left", "right") if args.direction == "random" else args.direction,
        "rows_to_skip": args.rows_to_skip,
        "initial_condition": ("in_row", "row_end")
        if args.initial_condition == "random"
        else args.initial_condition,
        "init_noise_scale": args.init_noise_scale,
        "image_height": args.image_height,
        "image_width": args.image_width,
        "state_features": args.state_features,
    }


_worker: dict[str, Any] = {}


def _init_worker(args: argparse.Namespace) -> None:
    from lerobot_rowturn.env import CornRowTurnEnv

    _worker.update(args=args, env=CornRowTurnEnv(**env_kwargs(args)))


def _collect_one(seed: int) -> dict[str, Any]:
    from lerobot_rowturn.recording import run_episode

    args, env = _worker["args"], _worker["env"]
    expert = EXPERTS[args.expert]
    outcome, _ = run_episode(
        env,
        expert.factory(seed, args),
        seed=seed,
        source=expert.source,
        out_dir=args.out,
        max_steps=args.max_steps,
        extra_meta={"collection": collection_settings(args)},
    )
    return {"seed": seed, **outcome}


def collection_settings(args: argparse.Namespace) -> dict[str, Any]:
    """How an episode was collected, stored in its metadata (and so in the dataset card)."""
    settings = {"expert": args.expert, "command": args.command_line, "max_steps": args.max_steps}
    if args.expert == "mpc":
        settings.update(planner=args.planner, perturb=args.perturb, dart_scale=args.dart_scale)
    else:
        settings.update(crash_rate=args.crash_rate)
    return settings


def check_options(args: argparse.Namespace) -> None:
    """Raise `ValueError` for options that would otherwise fail only inside a worker."""
    from lerobot_rowturn.env import CornRowTurnEnv

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    CornRowTurnEnv(**env_kwargs(args)).close()  # cheap: nothing is built before reset
    EXPERTS[args.expert].factory(args.seed, args)


def _stored_outcome(path: Path) -> dict[str, Any] | None:
    """The outcome of the finished episode at ``path``; None (after moving it aside) if it is damaged."""
    try:
        meta = read_episode(path).meta
    except EpisodeError as e:
        aside = path.with_name(f".damaged-{path.name}")
        n = 1
        while aside.exists():
            n += 1
            aside = path.with_name(f".damaged-{path.name}-{n}")
        path.rename(aside)
        print(f"rowturn collect: {e}; moved to {aside} and collecting it again", file=sys.stderr)
        return None
    return {"seed": meta["seed"], **meta["outcome"]}


def summarize(outcomes: list[dict[str, Any]], seconds: float, collected: int, out: Path) -> dict[str, Any]:
    """The headline figures of a collection (over all requested episodes, including skipped ones)."""
    contacts = [o["contacts"] for o in outcomes]
    successes = sum(o["success"] for o in outcomes)
    return {
        "episodes": len(outcomes),
        "collected": collected,
        "skipped": len(outcomes) - collected,
        "successes": successes,
        "success_rate": round(successes / max(len(outcomes), 1), 4),
        "mean_contacts": round(float(np.mean(contacts)), 3) if contacts else 0.0,
        "median_contacts": float(np.median(contacts)) if contacts else 0.0,
        "terminations": dict(Counter(o["termination"] for o in outcomes)),
        "episodes_per_min": round(60.0 * collected / seconds, 2) if collected and seconds > 0 else 0.0,
        "seconds": round(seconds, 1),
        "out": str(out),
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    if args.episodes < 1 or args.workers < 1:
        raise ValueError("--episodes and --workers must be >= 1")
    expert = EXPERTS[args.expert]
    if args.max_steps is None:
        args.max_steps = 400 if args.expert == "synthetic-teleop" else 300
    check_options(args)
    args.command_line = " ".join(["rowturn", *sys.argv[1:]]) if sys.argv[0].endswith("rowturn") else None
    out = Path(args.out)
    if out.is_dir():
        remove_stale_temporaries(out)
    seeds = [args.seed + k for k in range(args.episodes)]
    on_disk = {s: out / episode_id(expert.source, s) for s in seeds}
    outcomes = {s: _stored_outcome(p) for s, p in on_disk.items() if p.exists()}
    outcomes = {s: o for s, o in outcomes.items() if o is not None}
    todo = [s for s in seeds if s not in outcomes]
    start = time.perf_counter()
    if todo:
        workers = min(args.workers, len(todo))
        context = mp.get_context("forkserver")
        with (
            ProcessPoolExecutor(
                workers, mp_context=context, initializer=_init_worker, initargs=(args,)
            ) as pool,
            tqdm(total=len(todo), desc=f"collect {args.expert}", unit="ep") as bar,
        ):
            for future in as_completed([pool.submit(_collect_one, s) for s in todo]):
                result = future.result()
                outcomes[result["seed"]] = result
                bar.update()
                bar.set_postfix(success=sum(o["success"] for o in outcomes.values()))
    seconds = time.perf_counter() - start
    summary = summarize([outcomes[s] for s in seeds], seconds, len(todo), out)
    if args.expert == "synthetic-teleop":
        summary.update(synthetic_operator.crash_stats(out, seeds))
    return summary
