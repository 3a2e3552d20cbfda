"""Run the whole pipeline small: collect, convert, train a diffusion policy that turns, evaluate, report.

Stages, each reused when re-run (a finished stage leaves ``stages/<name>.json`` in ``--out``): MPC
demonstrations, MPC start clips and synthetic-teleop demonstrations with the three cameras (``rowturn
collect``); one LeRobotDataset of them with its card and camera videos (``rowturn convert``) and a
camera-free copy that the state policy trains on (LeRobot decodes every video a dataset holds); the
``cpu-turn`` diffusion policy (state and 2-D lidar) trained by stock ``lerobot-train`` on a short
schedule; the policy and the MPC evaluated with row-skip metrics at physics speed (``rowturn eval``);
and ``REPORT.md`` with the metrics tables, bird's-eye plots and the commands to run each step at full
scale.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import time
from pathlib import Path
from typing import Any

from lerobot_rowturn.cli.recipe import START_CLIP_STEPS
from lerobot_rowturn.cli.stages import last_checkpoint, lerobot_train, run_rowturn, stage, write_report

TASK = ["--direction", "left", "--rows-to-skip", "1"]
POLICY = "cpu-turn"
"""The bundled policy config the quickstart trains: it reads the state and the 2-D lidar, so a short
schedule on two cores already turns."""
SEEDS = {"mpc": 0, "teleop": 100, "starts": 400}
"""First seed of each demonstration source; the evaluations start at ``rowturn eval``'s default, 1000."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, required=True, help="folder for every stage's output and the report"
    )
    parser.add_argument("--mpc-episodes", type=int, default=24, help="MPC demonstrations")
    parser.add_argument(
        "--start-episodes",
        type=int,
        default=60,
        help=f"MPC start clips (the first {START_CLIP_STEPS} steps of an episode: the departure from rest)",
    )
    parser.add_argument("--teleop-episodes", type=int, default=8, help="synthetic-teleop demonstrations")
    parser.add_argument(
        "--train-steps", type=int, default=1500, help=f"lerobot-train steps of the {POLICY} policy"
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes per controller")
    parser.add_argument("--workers", type=int, default=2, help="collection worker processes")
    parser.add_argument("--device", default="cpu", help="training and policy-evaluation device")


def train_command(out: Path, dataset: Path, steps: int, device: str) -> list[str]:
    """The stock ``lerobot-train`` command line (program first) that trains the quickstart's policy."""
    from lerobot_rowturn.plugin.config import policy_config_path

    return [
        "lerobot-train",
        f"--config_path={policy_config_path(POLICY)}",
        "--dataset.repo_id=local/rowturn_quickstart_state",
        f"--dataset.root={dataset}",
        f"--policy.device={device}",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--env_eval_freq=0",
        f"--output_dir={out / 'train'}",
    ]


def _train(out: Path, dataset: Path, steps: int, device: str) -> dict[str, Any]:
    """Train from scratch (an interrupted run is started again)."""
    command = train_command(out, dataset, steps, device)
    flags = [flag for flag in command[1:] if not flag.startswith("--output_dir=")]
    lerobot_train(out / "train", flags, out / "train.log", resume=False)
    return {"checkpoint": str(last_checkpoint(out / "train")), "steps": steps, "command": shlex.join(command)}


def _first_video(root: Path) -> Path | None:
    videos = sorted(root.rglob("*.mp4"))
    return videos[0] if videos else None


def _report(out: Path, stages: dict[str, dict[str, Any]], full_steps: int) -> Path:
    from lerobot_rowturn.plugin.config import policy_config_path

    video = _first_video(out / "eval_policy")
    if video is not None:
        shutil.copy(video, out / "rollout.mp4")
    return write_report(
        out,
        "quickstart.md",
        stages,
        policy_metrics=(out / "eval_policy" / "metrics.md").read_text(),
        mpc_metrics=(out / "eval_mpc" / "metrics.md").read_text(),
        video="rollout.mp4" if video else None,
        policy=POLICY,
        full_steps=full_steps,
        start_clip_steps=START_CLIP_STEPS,
        paper_config=policy_config_path("paper"),
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    from lerobot_rowturn.plugin.config import policy_config

    config = policy_config(POLICY)
    env = config["env"]
    common = ["--workers", str(args.workers), "--state-features", ",".join(env["state_features"]), *TASK]
    stages: dict[str, dict[str, Any]] = {}

    def collect(expert: str, source: str, n: int, *extra: str) -> dict[str, Any]:
        argv = ["--expert", expert, "--episodes", str(n), "--seed", str(SEEDS[source]), *extra]
        return run_rowturn("collect", [*argv, "--out", str(out / f"raw_{source}"), *common])

    stages["collect_mpc"] = stage(out, "collect_mpc", lambda: collect("mpc", "mpc", args.mpc_episodes))
    clip = ["--max-steps", str(START_CLIP_STEPS)]
    stages["collect_starts"] = stage(
        out, "collect_starts", lambda: collect("mpc", "starts", args.start_episodes, *clip)
    )
    stages["collect_teleop"] = stage(
        out, "collect_teleop", lambda: collect("synthetic-teleop", "teleop", args.teleop_episodes)
    )
    raw = [str(out / f"raw_{source}") for source in SEEDS]
    lidar = ["--environment-state", ",".join(env["environment_state_features"])]
    dataset, state_dataset = out / "dataset", out / "dataset_state"

    def convert(repo_id: str, root: Path, *extra: str) -> dict[str, Any]:
        argv = [*raw, "--repo-id", repo_id, "--root", str(root), "--crash-segments", "drop", *lidar]
        return run_rowturn("convert", [*argv, *extra, "--overwrite", "--no-progress"])

    stages["convert"] = stage(out, "convert", lambda: convert("local/rowturn_quickstart", dataset))
    stages["convert_state"] = stage(
        out,
        "convert_state",
        lambda: convert("local/rowturn_quickstart_state", state_dataset, "--cameras", "none", "--no-extras"),
    )
    stages["train"] = stage(out, "train", lambda: _train(out, state_dataset, args.train_steps, args.device))
    eval_common = ["--episodes", str(args.eval_episodes), "--initial-condition", "random", *TASK]

    def evaluate(who: list[str], folder: str) -> dict[str, Any]:
        argv = [*who, *eval_common, "--out", str(out / folder), "--demos", str(out / "raw_mpc")]
        return run_rowturn("eval", argv)

    checkpoint = stages["train"]["checkpoint"]
    stages["eval_policy"] = stage(
        out,
        "eval_policy",
        lambda: evaluate(["--policy.path", checkpoint, "--device", args.device], "eval_policy"),
    )
    stages["eval_mpc"] = stage(out, "eval_mpc", lambda: evaluate(["--expert", "mpc"], "eval_mpc"))
    report = _report(out, stages, config["steps"])
    return {
        "report": str(report),
        "mpc_demo_success_rate": stages["collect_mpc"]["success_rate"],
        "teleop_demo_success_rate": stages["collect_teleop"]["success_rate"],
        "dataset_episodes": stages["convert"]["episodes"],
        "dataset_frames": stages["convert"]["frames"],
        "checkpoint": checkpoint,
        "policy_success_rate": stages["eval_policy"]["success_rate"],
        "policy_success_ci95": stages["eval_policy"]["success_ci95"],
        "mpc_success_rate": stages["eval_mpc"]["success_rate"],
        "episodes": stages["eval_policy"]["episodes"],
        "minutes": round((time.perf_counter() - start) / 60, 2),
    }
