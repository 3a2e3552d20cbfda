"""Reproduce a CPU recipe from nothing: a stock diffusion policy that turns, and its learning curve.

``--config`` picks the recipe: ``cpu-turn`` (state and 2-D lidar, no images), ``cpu-vision`` (the three
cameras and proprioceptive state, no lidar and nothing privileged, as the paper's policy sees), both for
one task (turn left, skip one row), or ``cpu-goal`` (state, the goal ``[turn_sign, rows_to_skip]`` and the
realistic lidar as a bird's-eye grid; one policy for four tasks: left and right, skip one and two rows).

Stages, each reused when re-run (training resumes from its last checkpoint): MPC demonstrations, MPC
demonstrations with DART recovery noise and MPC start clips (the recipe's tasks drawn per episode, both
initial conditions, with the recipe's state features and ``--lidar-clutter`` level; without cameras for a
policy that reads no image), one LeRobotDataset (the recipe's environment state features as
``observation.environment_state``, the videos of only the cameras the policy takes, no ``info.*``
labels), the config's policy trained by stock ``lerobot-train`` (its env at the same lidar level) with a
checkpoint every ``--save-freq`` steps, every checkpoint and the MPC evaluated by ``rowturn eval`` on the
same held-out seeds at that level, for each task (``eval/<step>/<task>``, e.g. ``2L``: turn left, skip one
row, where a recipe has several), with ``--dagger-rounds`` DAgger rounds with the privileged MPC from the
trained policy (``rowturn dagger`` into ``dagger/``, evaluated on the same seeds), and ``REPORT.md`` with
the learning curve (``learning_curve.png``), the success per task and initial condition, the final
policy's per-phase errors and the DAgger rounds.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from lerobot_rowturn.cli import options
from lerobot_rowturn.cli.dagger import FINE_TUNE_STEPS
from lerobot_rowturn.cli.stages import (
    evaluate_tasks,
    last_checkpoint,
    lerobot_train,
    run_rowturn,
    stage,
    task_code,
    task_grid,
    write_report,
)
from lerobot_rowturn.constants import (
    CAMERAS,
    DIRECTIONS,
    IMAGE_SIZE,
    LIDAR_FEATURES,
    MAX_EPISODE_STEPS,
    OBS_ENV_STATE,
    OBS_IMAGES,
    OBS_STATE,
    RANDOM,
    STATE_FEATURES,
)
from lerobot_rowturn.envs.cameras import NO_CAMERAS

TRAIN_SEEDS = {"mpc": 100_000, "dart": 200_000, "teleop": 300_000, "starts": 400_000}
"""First seed of each demonstration source; held-out evaluation seeds must stay clear of these ranges."""


@dataclass(frozen=True)
class Recipe:
    """A bundled recipe: the held-out seeds its figures come from (seeds that chose nothing in it), the
    tasks it trains and evaluates (every direction with every rows-to-skip) and its default number of
    demonstrations per source (`TRAIN_SEEDS`' names)."""

    eval_seed: int
    directions: tuple[str, ...] = ("left",)
    rows_to_skip: tuple[int, ...] = (1,)
    episodes: dict[str, int] = field(
        default_factory=lambda: {"mpc": 80, "dart": 40, "teleop": 0, "starts": 200}
    )

    @property
    def tasks(self) -> list[tuple[str, int]]:
        """``(direction, rows_to_skip)`` of every task."""
        return task_grid(self.directions, self.rows_to_skip)

    def task_argv(self) -> list[str]:
        """The task flags of ``rowturn collect`` and ``rowturn dagger``: the recipe's tasks, drawn per
        episode."""
        direction = self.directions[0] if len(self.directions) == 1 else RANDOM
        return ["--direction", direction, "--rows-to-skip", ",".join(map(str, self.rows_to_skip))]


RECIPES = {
    "cpu-turn": Recipe(5_000_000),
    "cpu-vision": Recipe(6_000_000),
    "cpu-goal": Recipe(
        5_500_000,
        directions=DIRECTIONS,
        rows_to_skip=(1, 2),
        episodes={"mpc": 320, "dart": 0, "teleop": 0, "starts": 400},
    ),
}
"""The bundled recipes by policy config name."""


DAGGER_EPISODES_PER_TASK = 20
"""Default DAgger rollouts per round and task of the recipe."""
START_CLIP_STEPS = 30
"""Length of a start clip (3 s at 10 Hz): the departure from rest, which full episodes hold once each."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="folder for every stage and the report")
    parser.add_argument(
        "--config", choices=tuple(RECIPES), default="cpu-turn", help="the bundled policy config to train"
    )
    sources = {
        "mpc": "MPC demonstrations",
        "dart": "MPC demonstrations with DART recovery noise",
        "teleop": "synthetic-teleop crash-and-recover demonstrations",
        "starts": f"MPC start clips: the first {START_CLIP_STEPS} steps of an episode, for the policy's"
        " departure",
    }
    for source, what in sources.items():
        defaults = ", ".join(f"{name} {recipe.episodes[source]}" for name, recipe in RECIPES.items())
        parser.add_argument(
            f"--{'start' if source == 'starts' else source}-episodes",
            dest=f"{source}_episodes",
            type=int,
            help=f"{what}, over the recipe's tasks (default: the config's, {defaults})",
        )
    parser.add_argument("--steps", type=int, help="training steps (default: the config's)")
    parser.add_argument("--save-freq", type=int, help="checkpoint every N steps (default: the config's)")
    parser.add_argument(
        "--train-seed",
        type=int,
        help="lerobot-train's --seed (the weights' initialisation, the batches' order), for a second training"
        " seed on the same demonstrations; a different seed needs a different --out (default: LeRobot's)",
    )
    parser.add_argument(
        "--eval-freq", type=int, help="evaluate the checkpoints every N steps, and the last (default: all)"
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="held-out episodes per checkpoint")
    parser.add_argument(
        "--eval-seed",
        type=int,
        help="first held-out seed, episode k: seed + k (default: the config's, "
        + ", ".join(f"{name} {recipe.eval_seed}" for name, recipe in RECIPES.items())
        + ")",
    )
    parser.add_argument(
        "--eval-episode-length",
        type=int,
        default=MAX_EPISODE_STEPS,
        help="evaluation steps before the time limit",
    )
    parser.add_argument(
        "--dagger-rounds",
        type=int,
        default=0,
        help="after training, DAgger rounds with the privileged MPC (`rowturn dagger` into --out/dagger: the"
        " policy drives the recipe's tasks, the MPC labels, the grown dataset fine-tunes it or, with"
        " --dagger-retrain, trains a new one); the final JSON line is then the last round's policy's, on"
        " the same held-out seeds (0: none)",
    )
    parser.add_argument(
        "--dagger-episodes",
        type=int,
        help=f"policy rollouts per DAgger round (default: {DAGGER_EPISODES_PER_TASK} per task)",
    )
    parser.add_argument(
        "--dagger-steps",
        type=int,
        help=f"training steps of each DAgger round (default: {FINE_TUNE_STEPS} of fine-tuning; with"
        " --dagger-retrain, the trained policy's)",
    )
    parser.add_argument(
        "--dagger-retrain",
        action="store_true",
        help="each DAgger round trains a new policy from scratch on the aggregated dataset, with the trained"
        " policy's config, seed and steps (rowturn dagger --retrain), in place of fine-tuning",
    )
    parser.add_argument(
        "--dagger-lr",
        type=float,
        help="peak learning rate of each DAgger round's training (default: the trained policy's"
        " optimizer_lr)",
    )
    parser.add_argument(
        "--dagger-takeover-before",
        type=int,
        help="DAgger by takeover: the MPC takes the wheel at a step drawn from [0, K) of each rollout and"
        " only its steps are recorded (rowturn dagger --takeover-before; default: it labels every step)",
    )
    parser.add_argument(
        "--lidar-feature",
        choices=tuple(LIDAR_FEATURES),
        help="the lidar state feature in place of the config's: lidar (each sector's nearest return),"
        " lidar_median (its median return, robust to leaves and weeds) or lidar_grid (the scan's"
        " bird's-eye grid), docs/lidar.md; the policy's input shapes follow, in --out/policy_config.json,"
        " which lerobot-train reads; the stages in"
        " --out/stages/ are reused by name, so a different feature needs a different --out (default: the"
        " config's)",
    )
    parser.add_argument(
        "--add-state-features",
        type=options.names,
        default=(),
        metavar="FEATURES",
        help="state features to add to the config's, e.g. goal_offset (the goal in the robot's odometry),"
        " of constants.STATE_FEATURES; in every stage, the policy's input shapes following as with"
        " --lidar-feature (a different --out for each choice)",
    )
    options.add_lidar_clutter_argument(
        parser,
        stage_default="the config's env.lidar_clutter, else clean. Every collection, the training env and"
        " every evaluation take it; the stages in --out/stages/ are reused by name whatever the level, so"
        " a different level needs a different --out",
    )
    parser.add_argument("--workers", type=int, default=2, help="collection worker processes")
    parser.add_argument("--device", default="cpu", help="training and policy-evaluation device")


def recipe_config(args: argparse.Namespace) -> dict[str, Any]:
    """The recipe's bundled config, its lidar state feature replaced by ``--lidar-feature`` and
    ``--add-state-features`` added to its state if given, with the policy's input shapes to match."""
    from lerobot_rowturn.plugin.config import policy_config

    config = policy_config(args.config)
    if not _config_changed(args):
        return config
    env = config["env"]
    if args.lidar_feature is not None:
        if not any(f in LIDAR_FEATURES for f in env["state_features"]):
            raise ValueError(f"--lidar-feature: the {args.config} recipe's state holds no lidar")
        for key in ("state_features", "environment_state_features"):
            if key in env:
                env[key] = [args.lidar_feature if f in LIDAR_FEATURES else f for f in env[key]]
    for feature in args.add_state_features:
        if feature not in STATE_FEATURES or feature in env["state_features"]:
            raise ValueError(
                f"--add-state-features: {feature!r} is not a state feature the {args.config} recipe lacks;"
                f" it has {env['state_features']}, of {list(STATE_FEATURES)}"
            )
        env["state_features"].append(feature)
    moved = env.get("environment_state_features", [])
    sizes = {
        OBS_STATE: sum(len(STATE_FEATURES[f]) for f in env["state_features"] if f not in moved),
        OBS_ENV_STATE: sum(len(STATE_FEATURES[f]) for f in moved),
    }
    for key, feature in config["policy"].get("input_features", {}).items():
        if key in sizes:
            feature["shape"] = [sizes[key]]
    return config


def _config_changed(args: argparse.Namespace) -> bool:
    """Whether ``--lidar-feature`` or ``--add-state-features`` change the bundled config."""
    return args.lidar_feature is not None or bool(args.add_state_features)


def _config_path(args: argparse.Namespace) -> Path:
    """The config ``lerobot-train`` reads: the bundled one, or the recipe's own copy (`recipe_config`,
    written by `run`) where ``--lidar-feature`` or ``--add-state-features`` change it."""
    from lerobot_rowturn.plugin.config import policy_config_path

    return args.out / "policy_config.json" if _config_changed(args) else policy_config_path(args.config)


def _cameras(config: dict[str, Any]) -> list[str]:
    """The cameras the policy config takes as input (all, if it leaves its inputs to the dataset): the
    dataset keeps only their videos, since LeRobot decodes every video a dataset holds."""
    inputs = config["policy"].get("input_features")
    return [c for c in CAMERAS if inputs is None or f"{OBS_IMAGES}.{c}" in inputs]


def _lidar_clutter(args: argparse.Namespace, config: dict[str, Any]) -> str:
    """The lidar's level: ``--lidar-clutter``, else the config's env's, else the env's default."""
    from lerobot_rowturn.sim.lidar import DEFAULT_LIDAR_CLUTTER

    return args.lidar_clutter or config["env"].get("lidar_clutter") or DEFAULT_LIDAR_CLUTTER


def collect_argvs(args: argparse.Namespace, config: dict[str, Any]) -> dict[str, list[str]]:
    """The ``rowturn collect`` arguments of each demonstration source with episodes, by source name (its
    episodes go to ``--out/raw/NAME``)."""
    image_size = [
        str(config["env"].get(f"image_{side}", default))
        for side, default in zip(("height", "width"), IMAGE_SIZE, strict=True)
    ]
    state = ",".join(config["env"]["state_features"])
    # A policy that reads no image is collected for without cameras: at physics speed, the same episodes.
    rig = [] if _cameras(config) else ["--cameras", NO_CAMERAS]
    sources: tuple[tuple[str, str, list[str]], ...] = (
        ("mpc", "mpc", []),
        ("dart", "mpc", ["--perturb", "dart"]),
        ("teleop", "synthetic-teleop", []),
        ("starts", "mpc", ["--max-steps", str(START_CLIP_STEPS)]),
    )
    task = RECIPES[args.config].task_argv()
    return {
        name: [
            *("--expert", expert, "--episodes", str(n), "--seed", str(TRAIN_SEEDS[name])),
            *("--out", str(args.out / "raw" / name), "--workers", str(args.workers)),
            *("--state-features", state, "--lidar-clutter", _lidar_clutter(args, config), *task, *extra),
            *("--image-height", image_size[0], "--image-width", image_size[1], *rig),
        ]
        for name, expert, extra in sources
        if (n := getattr(args, f"{name}_episodes")) > 0
    }


def train_flags(args: argparse.Namespace, config: dict[str, Any], repo_id: str, dataset: Path) -> list[str]:
    """The ``lerobot-train`` flags (less the output folder's)."""
    return [
        f"--config_path={_config_path(args)}",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
        f"--env.lidar_clutter={_lidar_clutter(args, config)}",
        f"--policy.device={args.device}",
        f"--steps={args.steps or config['steps']}",
        f"--save_freq={args.save_freq or config['save_freq']}",
        *([f"--seed={args.train_seed}"] if args.train_seed is not None else []),
    ]


def eval_argv(args: argparse.Namespace, config: dict[str, Any]) -> list[str]:
    """The ``rowturn eval`` arguments every evaluation shares, the policy's and the MPC's, on every task
    (less the task's flags)."""
    argv = ["--initial-condition", "random", "--episodes", str(args.eval_episodes)]
    argv += ["--episode-length", str(args.eval_episode_length), "--seed", str(args.eval_seed)]
    argv += ["--lidar-clutter", _lidar_clutter(args, config)]
    return [*argv, "--demos", str(args.out / "raw" / next(iter(collect_argvs(args, config))))]


def dagger_argv(
    args: argparse.Namespace, config: dict[str, Any], checkpoint: str, repo_id: str, trained_eval: Path
) -> list[str]:
    """``rowturn dagger`` from the trained ``checkpoint`` on the recipe's dataset, tasks, held-out seeds and
    re-planning rate, its round 0 the recipe's own evaluation of it (``trained_eval``)."""
    recipe = RECIPES[args.config]
    argv = ["--policy.path", checkpoint, "--dataset-root", str(args.out / "dataset"), "--repo-id", repo_id]
    argv += ["--trained-eval", str(trained_eval)]
    argv += ["--out", str(args.out / "dagger"), "--rounds", str(args.dagger_rounds)]
    argv += ["--episodes-per-round", str(args.dagger_episodes)]
    if args.dagger_steps is not None:
        argv += ["--train-steps", str(args.dagger_steps)]
    if args.dagger_retrain:
        argv.append("--retrain")
    argv += ["--eval-episodes", str(args.eval_episodes), "--eval-seed", str(args.eval_seed)]
    argv += ["--max-steps", str(args.eval_episode_length), "--initial-condition", RANDOM]
    argv += [*recipe.task_argv(), "--policy.n_action_steps", str(config["policy"]["n_action_steps"])]
    if args.dagger_lr is not None:
        argv += ["--train-lr", str(args.dagger_lr)]
    if args.dagger_takeover_before is not None:
        argv += ["--takeover-before", str(args.dagger_takeover_before)]
    return [*argv, "--workers", str(args.workers), "--device", args.device]


def _check(args: argparse.Namespace) -> None:
    recipe = RECIPES[args.config]
    if args.eval_seed is None:
        args.eval_seed = recipe.eval_seed
    for source, default in recipe.episodes.items():
        if getattr(args, f"{source}_episodes") is None:
            setattr(args, f"{source}_episodes", default)
    counts = {source: getattr(args, f"{source}_episodes") for source in TRAIN_SEEDS}
    if min(counts.values()) < 0 or sum(counts.values()) < 1:
        raise ValueError("episode counts must be >= 0 and at least one demonstration is needed")
    for source, first in TRAIN_SEEDS.items():
        if first <= args.eval_seed + args.eval_episodes - 1 and args.eval_seed <= first + counts[source] - 1:
            raise ValueError(
                f"--eval-seed {args.eval_seed} overlaps the {source} training seeds from {first}"
            )
    if args.eval_episodes < 1:
        raise ValueError("--eval-episodes must be >= 1")
    if any(v is not None and v < 1 for v in (args.steps, args.save_freq, args.eval_freq)):
        raise ValueError("--steps, --save-freq and --eval-freq must be >= 1")
    if args.dagger_rounds < 0:
        raise ValueError("--dagger-rounds must be >= 0")
    if args.dagger_lr is not None and not args.dagger_lr > 0:  # refused now, not after the training
        raise ValueError("--dagger-lr must be > 0")
    if args.dagger_takeover_before is not None and args.dagger_takeover_before < 1:
        raise ValueError("--dagger-takeover-before must be >= 1")
    if args.dagger_steps is not None and args.dagger_steps < 1:
        raise ValueError("--dagger-steps must be >= 1")
    if args.dagger_episodes is None:
        args.dagger_episodes = DAGGER_EPISODES_PER_TASK * len(recipe.tasks)
    recipe_config(args)  # refuses a --lidar-feature or --add-state-features the config cannot take


def _checkpoints(run_dir: Path, every: int | None) -> dict[int, Path]:
    """The checkpoints to evaluate: those every ``every`` steps (None: all) and the last one."""
    folders = sorted((int(p.name), p) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    last = folders[-1][0]
    return {
        step: p / "pretrained_model"
        for step, p in folders
        if every is None or step % every == 0 or step == last
    }


def eval_folder(out: Path, step: int) -> Path:
    """Where the recipe in ``out`` evaluates its checkpoint of training step ``step``."""
    return out / "eval" / f"{step:06d}"


def _report(
    out: Path,
    stages: dict[str, dict[str, Any]],
    curve: list[dict[str, Any]],
    config: dict,
    args: argparse.Namespace,
) -> Path:
    from lerobot_rowturn.sim.task import Task

    final, recipe = curve[-1], RECIPES[args.config]
    tasks = "; ".join(Task(0, d, s).describe() for d, s in recipe.tasks)
    several = len(recipe.tasks) > 1
    return write_report(
        out,
        "recipe.md",
        stages,
        recipe=args.config,
        cameras=_cameras(config),
        state_features=config["env"]["state_features"],
        environment_state_features=config["env"].get("environment_state_features", []),
        lidar_clutter=_lidar_clutter(args, config),
        eval_seed=args.eval_seed,
        eval_episodes=args.eval_episodes,
        tasks=tasks,
        breakdown="by_task" if several else "by",
        columns=[task_code(d, s) for d, s in recipe.tasks] if several else ["in_row", "row_end"],
        curve=curve,
        final=final,
        final_metrics=(eval_folder(out, final["step"]) / "metrics.md").read_text(),
        dagger_table=(out / "dagger" / "dagger.md").read_text() if "dagger" in stages else None,
        mpc_metrics=(out / "eval" / "mpc" / "metrics.md").read_text(),
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    _check(args)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    config, recipe = recipe_config(args), RECIPES[args.config]
    repo_id = f"local/rowturn_{args.config.replace('-', '_')}"
    steps = args.steps or config["steps"]
    state = ",".join(config["env"]["state_features"])
    environment_state = config["env"].get("environment_state_features", [])
    stages: dict[str, dict[str, Any]] = {}
    raw_dirs = []
    for name, argv in collect_argvs(args, config).items():
        stages[f"collect_{name}"] = stage(out, f"collect_{name}", partial(run_rowturn, "collect", argv))
        raw_dirs.append(str(out / "raw" / name))
    dataset = out / "dataset"
    convert_argv = [*raw_dirs, "--repo-id", repo_id, "--root", str(dataset), "--crash-segments", "drop"]
    if environment_state:
        convert_argv += ["--environment-state", ",".join(environment_state)]
    convert_argv += ["--cameras", ",".join(_cameras(config)) or "none", "--no-extras"]
    stages["convert"] = stage(
        out, "convert", lambda: run_rowturn("convert", [*convert_argv, "--overwrite", "--no-progress"])
    )

    run_dir = out / "train"
    if _config_changed(args):
        _config_path(args).write_text(json.dumps(config, indent=2))
    flags = train_flags(args, config, repo_id, dataset)

    def train() -> dict[str, Any]:
        command = lerobot_train(run_dir, flags, out / "train.log", resume=True)
        return {"checkpoint": str(last_checkpoint(run_dir)), "steps": steps, "command": " ".join(command)}

    stages["train"] = stage(out, "train", train)
    evaluate = eval_argv(args, config)
    curve = []
    for step, checkpoint in _checkpoints(run_dir, args.eval_freq).items():
        argv = ["--policy.path", str(checkpoint), "--device", args.device, *evaluate]
        # The preset's re-planning rate, whatever the checkpoint says: training does not read it.
        argv += ["--policy.n_action_steps", str(config["policy"]["n_action_steps"])]
        metrics = evaluate_tasks(out, f"eval_{step:06d}", eval_folder(out, step), argv, recipe.tasks, stages)
        curve.append(
            {
                "step": step,
                "episodes": metrics["overall"]["episodes"],
                "overall": metrics["overall"],
                "by": metrics["by"]["initial_condition"],
                "by_task": metrics["by_task"],
            }
        )
    mpc_argv = ["--expert", "mpc", *evaluate, "--state-features", state]
    mpc = evaluate_tasks(out, "eval_mpc", out / "eval" / "mpc", mpc_argv, recipe.tasks, stages)
    final = curve[-1]
    from lerobot_rowturn.evaluation.plots import learning_curve_figure

    learning_curve_figure(
        curve, {"policy": final["overall"], "MPC": mpc["overall"]}, out / "learning_curve.png"
    )
    (out / "learning_curve.json").write_text(json.dumps(curve, indent=2) + "\n")
    policy = {
        "checkpoint": stages["train"]["checkpoint"],
        **_success(final["overall"], final["by"], final["by_task"]),
        "episodes": final["episodes"],
        "steps": final["step"],
    }
    if args.dagger_rounds:
        argv = dagger_argv(args, config, policy["checkpoint"], repo_id, eval_folder(out, final["step"]))
        # Not a stage of its own: `rowturn dagger` reuses its finished rounds, and goes on with more.
        stages["dagger"] = run_rowturn("dagger", argv)
        last, round_steps = stages["dagger"]["rounds"][-1], stages["dagger"]["train_steps"]
        overall = {k: last[k] for k in ("success_rate", "success_ci95")}
        policy = {
            "checkpoint": stages["dagger"]["final_checkpoint"],
            **_success(overall, last["by_initial_condition"], last["by_task"]),
            "episodes": last["episodes"],
            "steps": round_steps
            if args.dagger_retrain
            else policy["steps"] + args.dagger_rounds * round_steps,
            "trained": policy,
            "dagger_rounds": [
                {k: r[k] for k in ("round", "success_rate", "success_ci95")}
                for r in stages["dagger"]["rounds"]
            ],
        }
    report = _report(out, stages, curve, config, args)
    return {
        "config": args.config,
        "lidar_clutter": _lidar_clutter(args, config),
        "state_features": config["env"]["state_features"],
        "report": str(report),
        **policy,
        "mpc_success_rate": mpc["overall"]["success_rate"],
        "mpc_success_by_task": {k: v["success_rate"] for k, v in mpc["by_task"].items()},
        "minutes": round((time.perf_counter() - start) / 60, 2),
    }


def _success(overall: dict[str, Any], by: dict[str, Any], by_task: dict[str, Any]) -> dict[str, Any]:
    """A policy's held-out success in the JSON line: overall, by initial condition and by task, each task
    with its interval."""
    return {
        "success_rate": overall["success_rate"],
        "success_ci95": overall["success_ci95"],
        "success_by_initial_condition": {k: v["success_rate"] for k, v in by.items()},
        "success_by_task": {k: v["success_rate"] for k, v in by_task.items()},
        "success_ci95_by_task": {k: v["success_ci95"] for k, v in by_task.items()},
    }
