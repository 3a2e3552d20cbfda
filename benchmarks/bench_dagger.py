"""DAgger rollouts on two pooled workers, each with one torch thread (what `rowturn dagger --workers 2`
does) against torch's default threads (a thread a core in each worker, as before), side by side: the
same seeds, the same checkpoint: control steps/s of the rollouts with the MPC labelling, the workers'
start-up (imports, env, policy) included, as a user of `rowturn dagger` waits for it.

The checkpoint is made here (no download): two MPC episodes without cameras, their state-only dataset
and two steps of stock ``lerobot-train`` from the ``cpu-turn`` config.

    python -m benchmarks.bench_dagger [--episodes 6 --max-steps 120]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import as_completed
from pathlib import Path

from lerobot_rowturn.cli import build_parser
from lerobot_rowturn.cli import dagger as dagger_cli
from lerobot_rowturn.cli import main as rowturn
from lerobot_rowturn.data.processes import worker_pool
from lerobot_rowturn.plugin.config import policy_config, policy_config_path

WORKERS = 2
POLICY = "cpu-turn"
SEED = 8_100_000


def _checkpoint(root: Path) -> Path:
    env = policy_config(POLICY)["env"]
    raw, dataset = root / "raw", root / "dataset"
    state = ",".join(env["state_features"])
    collect = ["collect", "--expert", "mpc", "--episodes", "2", "--seed", "100", "--out", str(raw)]
    assert rowturn([*collect, "--state-features", state, "--cameras", "none", "--workers", "1"]) == 0
    convert = ["convert", str(raw), "--repo-id", "local/bench_dagger", "--root", str(dataset)]
    convert += ["--environment-state", ",".join(env["environment_state_features"]), "--cameras", "none"]
    assert rowturn([*convert, "--no-extras", "--no-progress"]) == 0
    train = [
        str(Path(sys.executable).parent / "lerobot-train"),
        f"--config_path={policy_config_path(POLICY)}",
        "--dataset.repo_id=local/bench_dagger",
        f"--dataset.root={dataset}",
        *("--steps=2", "--save_freq=2", "--batch_size=4", "--num_workers=0"),
        f"--output_dir={root / 'train'}",
    ]
    subprocess.run(train, check=True, capture_output=True, timeout=900)
    return root / "train/checkpoints/last/pretrained_model"


def _default_threads(settings: dict, seeds: list[int], out: Path) -> tuple[float, int]:
    """Seconds and control steps of the rollouts of ``seeds`` on `WORKERS` pooled workers that keep
    torch's default threads (`rowturn dagger`'s pool before it set one thread a worker)."""
    start = time.perf_counter()
    with worker_pool(WORKERS, dagger_cli._init_worker, (settings, out)) as pool:
        done = [f.result() for f in as_completed([pool.submit(dagger_cli._rollout_one, s) for s in seeds])]
    return time.perf_counter() - start, sum(o["steps"] for o in done)


def _one_thread(settings: dict, seeds: list[int], out: Path) -> tuple[float, int]:
    """The same rollouts as `rowturn dagger --workers 2` pools them (one torch thread a worker)."""
    start = time.perf_counter()
    done = dagger_cli.rollouts(settings, seeds, out, WORKERS)
    return time.perf_counter() - start, done["steps"]


def main(argv: list[str]) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=6, help="rollouts per arm")
    parser.add_argument("--max-steps", type=int, default=120, help="step limit of a rollout")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        checkpoint = _checkpoint(root)
        dagger_args = build_parser().parse_args(
            ["dagger", "--policy.path", str(checkpoint), "--dataset-root", str(root / "dataset")]
            + ["--repo-id", "local/x", "--out", str(root / "dagger"), "--max-steps", str(args.max_steps)]
        )
        settings = dagger_cli.rollout_settings(dagger_args, checkpoint, beta=0.0)
        seeds = list(range(SEED, SEED + args.episodes))
        arms = {}
        for name, arm in (("default_threads", _default_threads), ("one_thread", _one_thread)):
            seconds, steps = arm(settings, seeds, root / name)
            arms[name] = {
                "seconds": round(seconds, 1),
                "steps": steps,
                "steps_per_s": round(steps / seconds, 1),
            }
    result = {
        "rollouts": args.episodes,
        "workers": WORKERS,
        **arms,
        "one_thread_over_default": round(
            arms["one_thread"]["steps_per_s"] / arms["default_threads"]["steps_per_s"], 2
        ),
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
