"""DAgger with the privileged MPC: the policy drives, the MPC labels every state it reaches, retrain, repeat.

Round 0 evaluates ``--policy.path`` with ``rowturn eval`` on the held-out seeds ``--eval-seed`` + k, on
each task (``--direction random`` and ``--rows-to-skip 1,2``: the four, for a policy that reads the goal;
rollouts draw the task per episode), or reads that evaluation from ``--trained-eval``. Each
round r = 1..R then: rolls the current policy out on ``--episodes-per-round`` new seeds (round r's
episode k: ``--seed + (r-1) * N + k``) while the MPC, stepped on the true state, labels what it would
have commanded (`experts.dagger.DaggerLabeller`; with ``--beta``, the MPC's own command is executed with
probability ``beta * beta_decay^(r-1)`` per episode or per step; with ``--takeover-before K``, the
MPC takes the wheel at a step drawn from [0, K) and only its steps are recorded), as raw episodes of source
``dagger`` (executed ``command``: the policy's, ``action``: the MPC's); appends them to a copy of the
training dataset (``rowturn convert --append``, the dataset's own state, environment state, cameras and
extras); fine-tunes with stock ``lerobot-train`` initialised from the current checkpoint
(``--policy.path``, the checkpoint's ``train_config.json`` otherwise, ``--train-steps`` steps) or, with
``--retrain``, trains a new policy from scratch on the aggregated dataset (DAgger's own form: the
checkpoint's training config and seed, by default its steps); in the checkpoint's own normalisation by
default (``--normalization``: LeRobot would recompute it from the aggregated dataset's stats, which the
rollouts widen); and evaluates the new checkpoint on the same held-out seeds. A policy that reads no
camera is rolled out without cameras (physics speed).

Every step of every round is a cached stage under ``--out`` (``stages/``): a rerun reuses what finished,
skips rollouts already on disk, appends no episode twice and resumes training from its last checkpoint.
Writes ``dagger.json`` and ``dagger.md`` (the per-round table); prints the summary: per-round held-out
success with its 95% Wilson interval, and the final checkpoint.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from lerobot_rowturn.cli import options
from lerobot_rowturn.cli.stages import (
    evaluate_tasks,
    last_checkpoint,
    lerobot_train,
    run_rowturn,
    stage,
    task_grid,
    tasks_metrics,
)
from lerobot_rowturn.constants import DIRECTIONS, MAX_EPISODE_STEPS, RANDOM

DEFAULT_SEED = 8_000_000
"""First rollout seed: clear of `recipe.TRAIN_SEEDS` and of the recipes' held-out seeds."""
ROUND_FIELDS = ("round", "success_rate", "success_ci95", "episodes", "by_task", "by_initial_condition")
"""What the printed summary gives of each round (``dagger.json`` has the whole row)."""
NORMALIZATIONS = ("checkpoint", "dataset")
"""``--normalization`` choices, the default first: the round-0 weights of the seed-2 cpu-goal run went from
45/80 to 32/80 validation episodes given the aggregated dataset's statistics alone (docs/dagger.md)."""
FINE_TUNE_STEPS = 2000
"""``--train-steps`` of a fine-tuning round; a ``--retrain`` round takes the checkpoint's own steps."""
DEFAULT_EVAL_SEED = 5_000_000
"""The ``cpu-turn`` recipe's held-out seeds, so that round 0 can be read beside its learning curve."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--policy.path", dest="policy_path", type=Path, required=True, help="the lerobot-train checkpoint"
    )
    parser.add_argument(
        "--dataset-root", type=Path, required=True, help="its training dataset (copied, never changed)"
    )
    parser.add_argument("--repo-id", required=True, type=options.repo_id, help="its dataset repo id")
    parser.add_argument("--out", type=Path, required=True, help="folder for every round")
    parser.add_argument("--rounds", type=int, default=3, help="DAgger rounds")
    parser.add_argument("--episodes-per-round", type=int, default=20, help="policy rollouts per round")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="first rollout seed")
    parser.add_argument(
        "--train-steps",
        type=int,
        help=f"training steps per round (default: {FINE_TUNE_STEPS} of fine-tuning; with --retrain, the"
        " checkpoint's own training's steps)",
    )
    parser.add_argument(
        "--retrain",
        action="store_true",
        help="each round trains a new policy from scratch on the aggregated dataset, with the checkpoint's"
        " training config and seed (DAgger's own form; equal steps to the checkpoint's by default), in place"
        " of fine-tuning the current one",
    )
    parser.add_argument(
        "--train-lr",
        type=float,
        help="each round's peak learning rate, reached after the checkpoint's warm-up and decayed by its"
        " schedule over --train-steps (default: the checkpoint's optimizer_lr)",
    )
    parser.add_argument(
        "--normalization",
        choices=NORMALIZATIONS,
        default=NORMALIZATIONS[0],
        help="what each round's training normalises with: the statistics of the checkpoint it starts from"
        " (through a view of the aggregated dataset whose meta/stats.json holds them; the dataset keeps its"
        " own) or the aggregated dataset's (stock lerobot-train's choice for a --policy.path)",
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="held-out episodes per round")
    parser.add_argument(
        "--trained-eval",
        type=Path,
        help="round 0 from this evaluation of --policy.path instead of evaluating it again: a folder with"
        " each task's episodes.jsonl (in <task>/ where there are several, as rowturn recipe writes"
        " eval/<step>/), on the same held-out seeds and settings (default: evaluate it)",
    )
    parser.add_argument("--eval-seed", type=int, default=DEFAULT_EVAL_SEED, help="first held-out seed")
    parser.add_argument(
        "--max-steps",
        type=int,
        default=MAX_EPISODE_STEPS,
        help="step limit of a rollout and of an evaluation",
    )
    parser.add_argument(
        "--beta", type=float, default=0.0, help="round 1's probability that the MPC's command is executed"
    )
    parser.add_argument("--beta-decay", type=float, default=0.5, help="beta of round r: beta * decay^(r-1)")
    parser.add_argument(
        "--beta-per", choices=("episode", "step"), default="episode", help="what each beta draw decides"
    )
    parser.add_argument(
        "--takeover-before",
        type=int,
        help="takeover instead of labelling every step: per rollout, the policy drives up to a step drawn"
        " from [0, K), then the MPC drives to the end and only its steps are recorded (episodes that end"
        " before the draw leave nothing); without --beta",
    )
    parser.add_argument(
        "--label-max-cross-track",
        type=float,
        default=0.5,
        help="the MPC labels up to this cross-track error (m) from its path; beyond it the episode ends",
    )
    options.add_task_arguments(
        parser,
        direction="left",
        initial_condition=RANDOM,
        rows_to_skip=(1,),
        rows_to_skip_type=options.int_choices,
    )
    parser.add_argument(
        "--policy.n_action_steps",
        dest="n_action_steps",
        type=int,
        help="actions executed per predicted chunk, in rollouts and evaluations (default: the checkpoint's)",
    )
    parser.add_argument("--workers", type=int, default=1, help="rollout worker processes, one policy each")
    parser.add_argument("--device", default="cpu", help="policy and training device")


def _check(args: argparse.Namespace) -> None:
    for name in ("rounds", "episodes_per_round", "eval_episodes", "max_steps", "workers"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1")
    if args.train_steps is not None and args.train_steps < 1:
        raise ValueError("--train-steps must be >= 1")
    if args.train_lr is not None and not args.train_lr > 0:
        raise ValueError("--train-lr must be > 0")
    if not 0 <= args.beta <= 1 or not 0 <= args.beta_decay <= 1:
        raise ValueError("--beta and --beta-decay must be in [0, 1]")
    if args.takeover_before is not None and (args.takeover_before < 1 or args.beta > 0):
        raise ValueError("--takeover-before must be >= 1 and comes without --beta")
    if args.seed < 0 or args.eval_seed < 0:
        raise ValueError("--seed and --eval-seed must be >= 0")
    last = args.seed + args.rounds * args.episodes_per_round - 1
    if args.seed <= args.eval_seed + args.eval_episodes - 1 and args.eval_seed <= last:
        raise ValueError(f"the held-out seeds from --eval-seed {args.eval_seed} overlap the rollout seeds")
    if not (args.policy_path / "train_config.json").is_file():
        raise ValueError(f"{args.policy_path} is not a lerobot-train checkpoint (no train_config.json)")
    if args.retrain:
        _check_retrain(args)
    elif args.train_steps is None:
        args.train_steps = FINE_TUNE_STEPS
    from lerobot_rowturn.evaluation.policy import checkpoint_env

    state = checkpoint_env(args.policy_path).get("state_features") or []
    if len(tasks(args)) > 1 and "goal" not in state:
        raise ValueError(
            f"{len(tasks(args))} tasks need a policy that reads the goal; the state of {args.policy_path}"
            f" is {state}"
        )
    if not (args.dataset_root / "meta" / "info.json").is_file():
        raise ValueError(f"{args.dataset_root} is not a LeRobotDataset (no meta/info.json)")


def _check_retrain(args: argparse.Namespace) -> None:
    """``--retrain`` trains with the checkpoint's own training config: it must have trained from scratch
    (a fine-tuned one's config would load its starting weights) and, unless ``--train-steps``, say how
    long."""
    config = json.loads((args.policy_path / "train_config.json").read_text())
    if start := (config.get("policy") or {}).get("pretrained_path"):
        raise ValueError(
            f"--retrain: {args.policy_path} was fine-tuned from {start}, and its training config would start"
            " from those weights; retrain from the checkpoint that was trained from scratch"
        )
    if args.train_steps is None:
        if not isinstance(config.get("steps"), int):
            raise ValueError(
                f"--retrain: {args.policy_path}'s train_config.json gives no steps; name --train-steps"
            )
        args.train_steps = config["steps"]


def tasks(args: argparse.Namespace) -> list[tuple[str, int]]:
    """``(direction, rows_to_skip)`` of every task the options name (``random``: both directions)."""
    return task_grid(DIRECTIONS if args.direction == RANDOM else (args.direction,), args.rows_to_skip)


def rollout_settings(args: argparse.Namespace, checkpoint: Path, beta: float) -> dict[str, Any]:
    """What a rollout worker needs: the env the checkpoint was trained in (its state features, cameras
    only if it reads images), the task, the policy and the labeller's settings."""
    from lerobot_rowturn.constants import DIRECTIONS, INITIAL_CONDITIONS, PAPER_STATE
    from lerobot_rowturn.envs.cameras import NO_CAMERAS
    from lerobot_rowturn.evaluation.policy import checkpoint_env, reads_images

    trained = checkpoint_env(checkpoint)
    visual = reads_images(checkpoint)
    env = {
        "preset": args.preset,
        "direction": options.drawn(args.direction, DIRECTIONS),
        "rows_to_skip": args.rows_to_skip,
        "initial_condition": options.drawn(args.initial_condition, INITIAL_CONDITIONS),
        "init_noise_scale": args.init_noise_scale,
        "cameras": trained.get("cameras") if visual else NO_CAMERAS,
        "state_features": tuple(trained.get("state_features") or PAPER_STATE),
        **{
            k: trained[k]
            for k in ("image_height", "image_width", "camera_hfov_deg", "lidar_clutter")
            if trained.get(k)
        },
    }
    return {
        "env": env,
        "policy": str(checkpoint),
        "environment_state": tuple(trained.get("environment_state_features") or ()),
        "device": args.device,
        "n_action_steps": args.n_action_steps,
        "beta": beta,
        "beta_per": args.beta_per,
        "takeover_before": args.takeover_before,
        "max_cross_track": args.label_max_cross_track,
        "max_steps": args.max_steps,
    }


_worker: dict[str, Any] = {}


def _init_worker(settings: dict[str, Any], out: Path) -> None:
    from lerobot_rowturn.evaluation.policy import PolicyLearner
    from lerobot_rowturn.sim.env import CornRowTurnEnv

    learner = PolicyLearner(
        Path(settings["policy"]),
        device=settings["device"],
        n_action_steps=settings["n_action_steps"],
        environment_state=settings["environment_state"],
    )
    _worker.update(settings=settings, out=out, env=CornRowTurnEnv(**settings["env"]), learner=learner)


def _init_pool_worker(settings: dict[str, Any], out: Path) -> None:
    """A pooled worker: one torch thread, since the workers share the cores (with torch's default, a thread
    a core in each worker, 6 rollouts on 2 workers took 29 s against 13 s on two quiet cores)."""
    import torch

    torch.set_num_threads(1)
    _init_worker(settings, out)


def _rollout_one(seed: int) -> dict[str, Any]:
    from lerobot_rowturn.data.recording import run_episode
    from lerobot_rowturn.experts.dagger import SOURCE, DaggerLabeller
    from lerobot_rowturn.experts.mpc import MPCController

    settings = _worker["settings"]
    controller = DaggerLabeller(
        MPCController(max_cross_track=settings["max_cross_track"]),
        _worker["learner"],
        seed,
        beta=settings["beta"],
        beta_per=settings["beta_per"],
        takeover_before=settings["takeover_before"],
    )
    meta = {k: settings[k] for k in ("policy", "beta", "beta_per", "n_action_steps", "max_cross_track")}
    if settings["takeover_before"] is not None:
        meta["takeover_step"] = controller.takeover_step
    outcome, _ = run_episode(
        _worker["env"],
        controller,
        seed=seed,
        source=SOURCE,
        out_dir=_worker["out"],
        max_steps=settings["max_steps"],
        extra_meta={"dagger": meta},
    )
    return {"seed": seed, "expert_steps": controller.expert_steps, **outcome}


def rollouts(settings: dict[str, Any], seeds: list[int], out: Path, workers: int) -> dict[str, Any]:
    """Roll the policy out on ``seeds`` into ``out``, the MPC labelling (episodes on disk are kept)."""
    from concurrent.futures import as_completed

    from lerobot_rowturn.data.episodes import EpisodeError, read_episode, remove_stale_temporaries
    from lerobot_rowturn.data.processes import worker_pool
    from lerobot_rowturn.data.recording import episode_id
    from lerobot_rowturn.experts.dagger import SOURCE

    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    outcomes: dict[int, dict[str, Any]] = {}
    for seed in seeds:
        path = out / episode_id(SOURCE, seed)
        if path.exists():
            try:
                outcomes[seed] = {"seed": seed, **read_episode(path).meta["outcome"]}
            except EpisodeError:
                shutil.rmtree(path)
    todo = [s for s in seeds if s not in outcomes]
    start = time.perf_counter()
    if todo and workers == 1:
        _init_worker(settings, out)
        try:
            outcomes.update((s, _rollout_one(s)) for s in todo)
        finally:
            _worker.pop("env").close()
            _worker.clear()
    elif todo:
        with worker_pool(min(workers, len(todo)), _init_pool_worker, (settings, out)) as pool:
            for future in as_completed([pool.submit(_rollout_one, s) for s in todo]):
                result = future.result()
                outcomes[result["seed"]] = result
        remove_stale_temporaries(out)
    done = [outcomes[s] for s in seeds]
    successes = sum(o["success"] for o in done)
    return {
        "episodes": len(done),
        "recorded": sum((out / episode_id(SOURCE, s)).is_dir() for s in seeds),
        "collected": len(todo),
        "successes": successes,
        "success_rate": round(successes / len(done), 4),
        "terminations": dict(Counter(o["termination"] for o in done)),
        "steps": sum(o["steps"] for o in done),
        "seconds": round(time.perf_counter() - start, 1),
        "out": str(out),
    }


def convert_argv(dataset: Path) -> list[str]:
    """``rowturn convert --append`` flags that give new episodes the dataset's own features."""
    from lerobot_rowturn.data.schema import dataset_cameras

    features = json.loads((dataset / "meta" / "info.json").read_text())["features"]
    argv = ["--state", ",".join(features["observation.state"]["names"])]
    if env_state := (features.get("observation.environment_state") or {}).get("names"):
        argv += ["--environment-state", ",".join(env_state)]
    argv += ["--cameras", ",".join(dataset_cameras(features)) or "none"]
    if not any(k.startswith("info.") for k in features):
        argv.append("--no-extras")
    return argv


def train_flags(
    checkpoint: Path,
    repo_id: str,
    dataset: Path,
    steps: int,
    device: str,
    lr: float | None = None,
    retrain: bool = False,
) -> list[str]:
    """Stock ``lerobot-train`` on ``dataset`` with ``checkpoint``'s training config (batch size, optimiser,
    seed, env): fine-tuning from its weights and policy config (``--policy.path``), or with ``retrain`` a
    new policy of that config from scratch; ``lr`` replaces its ``optimizer_lr``; no in-training
    evaluation."""
    return [
        f"--config_path={checkpoint / 'train_config.json'}",
        *([] if retrain else [f"--policy.path={checkpoint}"]),
        f"--policy.device={device}",
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--env_eval_freq=0",
        "--resume=false",
        "--wandb.enable=false",
        *([f"--policy.optimizer_lr={lr}"] if lr is not None else []),
    ]


def training_view(dataset: Path, checkpoint: Path, view: Path) -> dict[str, Any]:
    """Write at ``view`` a LeRobotDataset that is ``dataset`` (its files linked, never copied) but for
    ``meta/stats.json``: the statistics ``checkpoint`` normalises with, the dataset's for the features and
    statistics it has none of; so stock ``lerobot-train`` fine-tunes in the checkpoint's normalisation."""
    from lerobot_rowturn.data.atomic import remove_stale, swap, workspace
    from lerobot_rowturn.evaluation.policy import normalization_stats

    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    kept = normalization_stats(checkpoint)
    for feature, values in kept.items():
        stats[feature] = {**stats.get(feature, {}), **values}
    remove_stale(view)
    view.parent.mkdir(parents=True, exist_ok=True)
    with workspace(view) as work:
        (work / "meta").mkdir()
        # Each link relative to where it will lie once the workspace is ``view``: a run folder moved or
        # renamed keeps reading its own dataset, never one that a later run writes at the old path.
        for entry in [*dataset.iterdir(), *(dataset / "meta").iterdir()]:
            inside = entry.relative_to(dataset)
            if inside.as_posix() not in ("meta", "meta/stats.json"):
                target = os.path.relpath(entry.absolute(), (view / inside.parent).absolute())
                (work / inside).symlink_to(target)
        (work / "meta" / "stats.json").write_text(json.dumps(stats, indent=4) + "\n")
        swap(work, view)
    return {"dataset": str(dataset), "view": str(view), "stats_of": str(checkpoint), "features": sorted(kept)}


def _dataset_episodes(dataset: Path) -> int:
    return int(json.loads((dataset / "meta" / "info.json").read_text())["total_episodes"])


def _copy_dataset(source: Path, dataset: Path) -> dict[str, Any]:
    shutil.rmtree(dataset, ignore_errors=True)  # what an interrupted copy left
    shutil.copytree(source, dataset, symlinks=True)
    return {"source": str(source), "root": str(dataset), "episodes": _dataset_episodes(dataset)}


def _success(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: summary[k] for k in ("successes", "episodes", "success_rate", "success_ci95")}


def _row(r: int, checkpoint: Path, metrics: dict[str, Any], **extra: Any) -> dict[str, Any]:
    overall = metrics["overall"]
    return {
        "round": r,
        "checkpoint": str(checkpoint),
        "success_rate": overall["success_rate"],
        "success_ci95": overall["success_ci95"],
        "episodes": overall["episodes"],
        "by_task": {code: _success(s) for code, s in metrics["by_task"].items()},
        "by_initial_condition": {k: _success(s) for k, s in metrics["by"]["initial_condition"].items()},
        **extra,
    }


def table_markdown(rows: list[dict[str, Any]], eval_seed: int) -> str:
    codes = list(rows[0]["by_task"]) if len(rows[0]["by_task"]) > 1 else []
    lines = [
        f"# DAgger rounds (held-out seeds from {eval_seed})",
        "",
        "| round | held-out success | 95% CI |"
        + "".join(f" {c} |" for c in codes)
        + " rollouts (their success) | dataset episodes | checkpoint |",
        "|---|---|---|" + "---|" * len(codes) + "---|---|---|",
    ]
    for row in rows:
        lo, hi = row["success_ci95"] or (float("nan"), float("nan"))
        rollout = f"{row['rollouts']} ({row['rollout_success_rate']:.0%})" if "rollouts" in row else "-"
        if row.get("takeover_before"):  # the MPC finished what it took over: not the policy's success
            rollout = rollout.replace(")", " with the MPC's takeover)")
        lines.append(
            f"| {row['round']} | {row['success_rate']:.0%} of {row['episodes']} | [{lo:.2f}, {hi:.2f}] |"
            + "".join(f" {row['by_task'][c]['successes']}/{row['by_task'][c]['episodes']} |" for c in codes)
            + f" {rollout} | {row['dataset_episodes']} | `{row['checkpoint']}` |"
        )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> dict[str, Any]:
    _check(args)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    dataset = out / "dataset"
    stages: dict[str, dict[str, Any]] = {}
    stages["dataset"] = stage(out, "dataset", lambda: _copy_dataset(args.dataset_root.resolve(), dataset))
    evaluate = ["--episodes", str(args.eval_episodes), "--seed", str(args.eval_seed), "--device", args.device]
    evaluate += ["--episode-length", str(args.max_steps), "--preset", args.preset]
    evaluate += [
        "--initial-condition",
        args.initial_condition,
        "--init-noise-scale",
        str(args.init_noise_scale),
    ]
    if args.n_action_steps:
        evaluate += ["--policy.n_action_steps", str(args.n_action_steps)]

    def evaluation(r: int, checkpoint: Path) -> dict[str, Any]:
        if r == 0 and args.trained_eval is not None:
            return tasks_metrics(args.trained_eval, tasks(args), args.eval_seed, args.eval_episodes)[0]
        argv = ["--policy.path", str(checkpoint), *evaluate]
        return evaluate_tasks(
            out, f"eval_round_{r:02d}", out / "eval" / f"round_{r:02d}", argv, tasks(args), stages
        )

    checkpoint = args.policy_path.resolve()
    episodes = stages["dataset"]["episodes"]
    rows = [_row(0, checkpoint, evaluation(0, checkpoint), dataset_episodes=episodes)]
    for r in range(1, args.rounds + 1):
        checkpoint, row = _round(args, r, checkpoint, out, stages)
        rows.append(_row(r, checkpoint, evaluation(r, checkpoint), **row))
    (out / "dagger.json").write_text(json.dumps({"rounds": rows, "stages": stages}, indent=2) + "\n")
    (out / "dagger.md").write_text(table_markdown(rows, args.eval_seed))
    return {
        "rounds": [{k: row[k] for k in ROUND_FIELDS} for row in rows],
        "eval_seed": args.eval_seed,
        "final_checkpoint": str(checkpoint),
        "dataset": str(dataset),
        "dataset_episodes": rows[-1]["dataset_episodes"],
        "retrain": args.retrain,
        "train_steps": args.train_steps,
        "table": str(out / "dagger.md"),
        "minutes": round((time.perf_counter() - start) / 60, 2),
    }


def _round(
    args: argparse.Namespace, r: int, checkpoint: Path, out: Path, stages: dict[str, dict[str, Any]]
) -> tuple[Path, dict[str, Any]]:
    """Round ``r`` from ``checkpoint``: its rollouts, their append and the fine-tuning, each a stage;
    returns the new checkpoint and the round's row of the table (less its evaluation)."""
    name, n, dataset = f"round_{r:02d}", args.episodes_per_round, out / "dataset"
    beta = args.beta * args.beta_decay ** (r - 1)
    raw = out / "raw" / name
    seeds = [args.seed + (r - 1) * n + k for k in range(n)]
    settings = rollout_settings(args, checkpoint, beta)
    rollout = stage(
        out, f"{name}_rollouts", lambda: {**rollouts(settings, seeds, raw, args.workers), "beta": beta}
    )
    argv = [str(raw), "--repo-id", args.repo_id, "--root", str(dataset), "--append"]
    argv += convert_argv(dataset)
    appended = stage(out, f"{name}_convert", lambda: _append(argv, dataset, seeds, raw))
    run_dir = out / "train" / name
    trained_on = dataset
    if args.normalization == "checkpoint":
        trained_on = out / "train_datasets" / name
        view = stage(out, f"{name}_view", lambda: training_view(dataset, checkpoint, trained_on))
        stages[f"{name}_view"] = view
    flags = train_flags(
        checkpoint, args.repo_id, trained_on, args.train_steps, args.device, args.train_lr, args.retrain
    )

    def train() -> dict[str, Any]:
        command = lerobot_train(run_dir, flags, out / f"train_{name}.log", resume=True)
        # The numbered folder `last` links to, which a later run into ``run_dir`` would not move.
        return {"checkpoint": str(last_checkpoint(run_dir).resolve()), "command": " ".join(command)}

    trained = stage(out, f"{name}_train", train)
    stages.update({f"{name}_rollouts": rollout, f"{name}_convert": appended, f"{name}_train": trained})
    row = {
        "beta": beta,
        "takeover_before": args.takeover_before,
        "retrain": args.retrain,
        "train_steps": args.train_steps,
        "rollouts": rollout["episodes"],
        "rollout_success_rate": rollout["success_rate"],
        "dataset_episodes": appended["total_episodes"],
    }
    return Path(trained["checkpoint"]), row


def _append(argv: list[str], dataset: Path, seeds: list[int], raw: Path) -> dict[str, Any]:
    """``rowturn convert --append`` of a round's rollouts; after an interruption that left them appended
    already (the converter skips them as duplicates), the dataset as it is."""
    try:
        return run_rowturn("convert", [*argv, "--no-progress"])
    except ValueError as e:
        if "nothing to convert" not in str(e).lower():
            raise
        print(f"rowturn dagger: {raw} is in {dataset} already", file=sys.stderr)
        return {"episodes": 0, "total_episodes": _dataset_episodes(dataset), "seeds": seeds}
