"""Run the whole pipeline small: collect, convert, train the cpu-tiny diffusion policy, evaluate, report.

Stages, each reused when re-run (a finished stage leaves ``stages/<name>.json`` in ``--out``):
MPC and synthetic-teleop demonstrations (``rowturn collect``), one LeRobotDataset with its card
(``rowturn convert``), the ``cpu-tiny`` diffusion policy trained by stock ``lerobot-train``, the policy
and the MPC evaluated with row-skip metrics (``rowturn eval``), and ``REPORT.md`` with the metrics
tables, bird's-eye plots, a rollout video and the commands to run each step at full scale.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import time
from pathlib import Path
from typing import Any

from lerobot_rowturn.cli.stages import last_checkpoint, lerobot_train, run_rowturn, stage, write_report

TASK = ["--direction", "left", "--rows-to-skip", "1"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, required=True, help="folder for every stage's output and the report"
    )
    parser.add_argument("--mpc-episodes", type=int, default=16, help="MPC demonstrations")
    parser.add_argument("--teleop-episodes", type=int, default=8, help="synthetic-teleop demonstrations")
    parser.add_argument(
        "--train-steps", type=int, default=300, help="lerobot-train steps of the cpu-tiny policy"
    )
    parser.add_argument("--eval-episodes", type=int, default=4, help="evaluation episodes per controller")
    parser.add_argument("--workers", type=int, default=2, help="collection worker processes")
    parser.add_argument("--device", default="cpu", help="training and policy-evaluation device")


def train_command(out: Path, dataset: Path, steps: int, device: str) -> list[str]:
    """The stock ``lerobot-train`` command line (program first) that trains the cpu-tiny policy."""
    from lerobot_rowturn.plugin.config import policy_config_path

    return [
        "lerobot-train",
        f"--config_path={policy_config_path('cpu-tiny')}",
        "--dataset.repo_id=local/rowturn_quickstart",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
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


def _report(out: Path, stages: dict[str, dict[str, Any]]) -> Path:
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
        paper_config=policy_config_path("paper"),
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    common = ["--workers", str(args.workers), *TASK]
    stages: dict[str, dict[str, Any]] = {}

    def collect(expert: str, n: int, seed: int, folder: str) -> dict[str, Any]:
        argv = ["--expert", expert, "--episodes", str(n), "--seed", str(seed), "--out", str(out / folder)]
        return run_rowturn("collect", [*argv, *common])

    stages["collect_mpc"] = stage(out, "collect_mpc", lambda: collect("mpc", args.mpc_episodes, 0, "raw_mpc"))
    stages["collect_teleop"] = stage(
        out, "collect_teleop", lambda: collect("synthetic-teleop", args.teleop_episodes, 100, "raw_teleop")
    )
    dataset = out / "dataset"
    convert_argv = [
        str(out / "raw_mpc"),
        str(out / "raw_teleop"),
        "--repo-id",
        "local/rowturn_quickstart",
        "--root",
        str(dataset),
        "--crash-segments",
        "drop",
        "--overwrite",
        "--no-progress",
    ]
    stages["convert"] = stage(
        out,
        "convert",
        lambda: run_rowturn("convert", convert_argv),
    )
    stages["train"] = stage(out, "train", lambda: _train(out, dataset, args.train_steps, args.device))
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
    report = _report(out, stages)
    return {
        "report": str(report),
        "mpc_demo_success_rate": stages["collect_mpc"]["success_rate"],
        "teleop_demo_success_rate": stages["collect_teleop"]["success_rate"],
        "dataset_episodes": stages["convert"]["episodes"],
        "dataset_frames": stages["convert"]["frames"],
        "policy_success_rate": stages["eval_policy"]["success_rate"],
        "mpc_success_rate": stages["eval_mpc"]["success_rate"],
        "episodes": stages["eval_policy"]["episodes"],
        "minutes": round((time.perf_counter() - start) / 60, 2),
    }
