"""Evaluation throughput: episodes per minute through LeRobot's rollout and through ``rowturn eval``.

``harness``: `lerobot_eval.rollout` on `CornRowTurnEnvConfig.create_envs` (metrics wrapper included,
AsyncVectorEnv when ``--batch-size > 1``) with a constant-command policy, so it measures the env side
of evaluation. ``mpc``: ``rowturn eval --expert=mpc`` in-process. ``policy`` (with ``--policy-path``):
``rowturn eval --policy.path``, i.e. a lerobot-eval subprocess with a real checkpoint, start-up included.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_rowturn.cli import evaluate
from lerobot_rowturn.evaluation.metrics import read_jsonl
from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig


class ConstantPolicy(torch.nn.Module):
    """Drives straight at 0.5 m/s: out of the row and into the headland until stuck or the time limit."""

    def reset(self) -> None:
        pass

    def select_action(self, batch: dict) -> torch.Tensor:
        return torch.tensor([[0.5, 0.0]]).repeat(len(batch["observation.state"]), 1)


def bench_harness(episodes: int, batch_size: int, length: int, size: tuple[int, int], tmp: Path) -> dict:
    from lerobot.scripts.lerobot_eval import rollout

    path = tmp / "harness.jsonl"
    cfg = CornRowTurnEnvConfig(
        image_height=size[0],
        image_width=size[1],
        episode_length=length,
        metrics_path=str(path),
        render_mode=None,
    )
    vec = cfg.create_envs(batch_size, use_async_envs=batch_size > 1)["cornrowturn"][0]
    identity = lambda x: x  # noqa: E731
    policy = ConstantPolicy()
    t = time.perf_counter()
    try:
        for b in range(0, episodes, batch_size):
            rollout(vec, policy, identity, identity, identity, identity, seeds=list(range(b, b + batch_size)))
    finally:
        vec.close()
    seconds = time.perf_counter() - t
    records = read_jsonl(path, start_seed=0, n_episodes=episodes)
    steps = sum(r["steps"] for r in records)
    return {
        "episodes_per_min": round(60 * len(records) / seconds, 2),
        "steps_per_s": round(steps / seconds, 1),
    }


def bench_rowturn_eval(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser()
    evaluate.add_arguments(parser)
    args = parser.parse_args(argv)
    t = time.perf_counter()
    summary = evaluate.run(args)
    seconds = time.perf_counter() - t
    steps = sum(r["steps"] for r in read_jsonl(args.out / evaluate.EPISODES_FILE))
    return {
        "episodes_per_min": round(60 * summary["episodes"] / seconds, 2),
        "steps_per_s": round(steps / seconds, 1),
        "success_rate": summary["success_rate"],
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--episode-length", type=int, default=300)
    parser.add_argument("--image-height", type=int, default=96)
    parser.add_argument("--image-width", type=int, default=128)
    parser.add_argument("--policy-path", type=Path, help="a trained checkpoint to time rowturn eval on")
    args = parser.parse_args(argv)
    size = (args.image_height, args.image_width)
    common = [f"--episodes={args.episodes}", f"--episode-length={args.episode_length}"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        result = {
            "episodes": args.episodes,
            "episode_length": args.episode_length,
            "image_size": list(size),
            "harness": bench_harness(args.episodes, args.batch_size, args.episode_length, size, tmp),
            "mpc": bench_rowturn_eval(
                [
                    "--expert=mpc",
                    *common,
                    f"--image-height={size[0]}",
                    f"--image-width={size[1]}",
                    f"--out={tmp / 'mpc'}",
                ]
            ),
        }
        if args.policy_path:
            policy_args = [f"--policy.path={args.policy_path}", f"--batch-size={args.batch_size}", *common]
            result["policy"] = bench_rowturn_eval([*policy_args, f"--out={tmp / 'policy'}"])
    result["torch_threads"] = torch.get_num_threads()
    result["cpu_load_1min"] = round(float(np.loadtxt("/proc/loadavg", usecols=0)), 2)
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
