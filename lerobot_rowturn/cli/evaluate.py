"""Evaluate a trained LeRobot policy or an expert on CornRowTurn-v0 and report row-skip metrics.

``--policy.path=DIR`` runs stock ``lerobot-eval`` on the checkpoint (``--env.type=cornrowturn``, image size
and camera rig from the checkpoint) and reads the metrics JSON lines its envs write; ``--expert=NAME``
runs an expert from ``rowturn collect``'s registry in this process, through the same metrics wrapper. A
policy that reads no image, and an expert, get the env without cameras (``--cameras`` to choose), which
steps at physics speed and gives each seed its episode with cameras. Episode ``k`` uses seed ``seed + k``.
Writes to ``--out``: ``episodes.jsonl`` (one line per episode, with its poses),
``metrics.json``, ``metrics.md``, ``birdseye.png`` (with ``--demos`` next to the rollouts) and, for a
policy, lerobot-eval's own output under ``lerobot_eval/``. ``--ray`` splits the episodes into blocks of
``--batch-size`` consecutive seeds, evaluates each block as a Ray task (its own lerobot-eval, or expert
rollouts) into ``blocks/`` and merges them in seed order: the same episodes as one local run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from lerobot_rowturn.cli import options
from lerobot_rowturn.constants import IMAGE_SIZE, MAX_EPISODE_STEPS, PAPER_STATE, RANDOM, RANDOM_ALIASES
from lerobot_rowturn.data.ray_tasks import add_ray_argument
from lerobot_rowturn.envs.cameras import DEFAULT_RIG, NO_CAMERAS
from lerobot_rowturn.evaluation import runners
from lerobot_rowturn.evaluation.runners import EPISODES_FILE
from lerobot_rowturn.experts.registry import EXPERTS


def _random_alias(text: str) -> str:
    """``both`` (the older name) means ``random``: drawn per episode."""
    return RANDOM if text in RANDOM_ALIASES else text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy.path", dest="policy_path", type=Path, help="a LeRobot pretrained_model folder")
    who.add_argument("--expert", choices=sorted(EXPERTS), help="an expert from `rowturn collect`")
    parser.add_argument("--episodes", type=int, default=10, help="number of evaluation episodes")
    parser.add_argument(
        "--seed", type=int, default=1000, help="episode k uses seed + k (lerobot-eval's default)"
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    options.add_task_arguments(
        parser,
        direction="left",
        initial_condition=options.RANDOM,
        value_type=_random_alias,
        random_help=" (random: drawn per episode; both is an alias)",
    )
    parser.add_argument(
        "--episode-length", type=int, default=MAX_EPISODE_STEPS, help="steps before the time limit"
    )
    parser.add_argument(
        "--image-height", type=int, help=f"default: the checkpoint's, or {IMAGE_SIZE[0]} for an expert"
    )
    parser.add_argument(
        "--image-width", type=int, help=f"default: the checkpoint's, or {IMAGE_SIZE[1]} for an expert"
    )
    parser.add_argument(
        "--cameras",
        help="camera rig (default: the checkpoint's, or none for a policy that reads no image and for an"
        f" expert; {DEFAULT_RIG} renders the paper's three)",
    )
    options.add_state_features_argument(
        parser, default=None, default_help="; default: the checkpoint's training env's, else velocity"
    )
    options.add_lidar_clutter_argument(parser, stage_default="the checkpoint's training env's, else clean")
    parser.add_argument(
        "--policy.n_action_steps",
        dest="n_action_steps",
        type=int,
        help="actions executed per predicted chunk before re-planning (default: the checkpoint's)",
    )
    parser.add_argument(
        "--batch-size",
        type=int,
        default=2,
        help="lerobot-eval's envs (worker processes with cameras, stepped in its own process without);"
        " with --ray, a task's episodes",
    )
    add_ray_argument(parser, "all this machine's")
    parser.add_argument("--device", default="cpu", help="policy device (cpu, cuda)")
    parser.add_argument(
        "--demos", type=Path, help="raw episodes or a LeRobotDataset to plot beside the rollouts"
    )


def _env_config(args: argparse.Namespace, metrics_path: Path | None) -> Any:
    """The env to evaluate in: the options' settings; image size, camera rig, state and lidar level from the
    options, else the checkpoint's (a policy; no cameras if it reads no image) or the defaults (an expert, no
    cameras). Checks them all (`CornRowTurnEnvConfig`)."""
    from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig
    from lerobot_rowturn.sim.lidar import DEFAULT_LIDAR_CLUTTER

    (height, width), trained, cameras = IMAGE_SIZE, {}, NO_CAMERAS
    if args.policy_path:
        trained = runners.checkpoint_env(args.policy_path)
        visual = runners.checkpoint_image_size(args.policy_path)
        height, width = visual or (
            int(trained.get("image_height") or IMAGE_SIZE[0]),
            int(trained.get("image_width") or IMAGE_SIZE[1]),
        )
        if visual:
            cameras = trained.get("cameras")
            if args.cameras == NO_CAMERAS:
                raise ValueError(f"--cameras={NO_CAMERAS}: the policy at {args.policy_path} reads images")
    return CornRowTurnEnvConfig(
        state_features=list(args.state_features or trained.get("state_features") or PAPER_STATE),
        environment_state_features=list(trained.get("environment_state_features") or []),
        lidar_clutter=args.lidar_clutter or trained.get("lidar_clutter") or DEFAULT_LIDAR_CLUTTER,
        episode_length=args.episode_length,
        **options.task_settings(args),
        image_height=height if args.image_height is None else args.image_height,
        image_width=width if args.image_width is None else args.image_width,
        # The camera rig the policy was trained with: its cameras and, if it set one, their field of view.
        cameras=cameras if args.cameras is None else args.cameras,
        camera_hfov_deg=trained.get("camera_hfov_deg"),
        metrics_path=None if metrics_path is None else str(metrics_path),
    )


def evaluation(args: argparse.Namespace) -> runners.Evaluation:
    """The options as an `evaluation.runners.Evaluation`, with its env (`_env_config`)."""
    return runners.Evaluation(
        env=_env_config(args, None),
        episodes=args.episodes,
        seed=args.seed,
        policy_path=args.policy_path,
        expert=args.expert,
        device=args.device,
        n_action_steps=args.n_action_steps,
        batch_size=args.batch_size,
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lerobot_rowturn.evaluation.metrics import aggregate, markdown_table
    from lerobot_rowturn.evaluation.plots import birdseye_figure, load_demonstrations, tracks_from_records

    if args.episodes < 1:
        raise ValueError("--episodes must be >= 1")
    if args.n_action_steps is not None and (args.n_action_steps < 1 or not args.policy_path):
        raise ValueError("--policy.n_action_steps must be >= 1 and needs --policy.path")
    if args.batch_size < 1:
        raise ValueError("--batch-size must be >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    # checks the checkpoint and the env settings before anything is written
    job = evaluation(args)
    out: Path = args.out
    episodes = runners.run_blocks(job, out, args.ray) if args.ray else runners.evaluate(job, out)
    if len(episodes) != args.episodes:
        raise ValueError(f"expected {args.episodes} episodes in {out / EPISODES_FILE}, found {len(episodes)}")
    who = f"policy {args.policy_path}" if args.policy_path else f"expert {args.expert}"
    metrics = {"evaluated": who, "seed": args.seed, **aggregate(episodes)}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "metrics.md").write_text(markdown_table(metrics, title=f"CornRowTurn-v0: {who}"))
    panels = {"demonstrations": load_demonstrations(args.demos) if args.demos else [], "evaluation": []}
    panels["evaluation"] = tracks_from_records(episodes)
    plot = birdseye_figure(panels, out / "birdseye.png")
    overall = metrics["overall"]
    return {
        "episodes": overall["episodes"],
        "success_rate": overall["success_rate"],
        "success_ci95": overall["success_ci95"],
        "wrong_lane_rate": overall["wrong_lane_rate"],
        "metrics": str(out / "metrics.json"),
        "plot": str(plot),
    }
