"""Evaluation runs: a trained LeRobot policy through stock ``lerobot-eval``, an expert in this process, or
either in blocks of consecutive seeds as Ray tasks; each returns its episodes' metrics records.

The env is given as the plugin's env config (`plugin.config.CornRowTurnEnvConfig`, built by ``rowturn
eval``): this layer sits below the plugin, so it takes the config's settings (`EnvSettings`) rather than
importing it. ``lerobot-eval`` builds the same config from the ``--env.*`` flags in its own process.
Episode ``k`` uses seed ``seed + k``; every run writes its records to ``out / EPISODES_FILE``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from lerobot_rowturn.data.processes import end_with_parent
from lerobot_rowturn.data.ray_tasks import run_ray_tasks
from lerobot_rowturn.envs.cameras import NO_CAMERAS
from lerobot_rowturn.experts.registry import EXPERTS, ExpertOptions

EPISODES_FILE = "episodes.jsonl"


class EnvSettings(Protocol):
    """What a run reads of the plugin's `CornRowTurnEnvConfig`."""

    episode_length: int
    preset: str
    direction: str
    rows_to_skip: int
    initial_condition: str
    init_noise_scale: float
    image_height: int
    image_width: int
    state_features: list[str]
    environment_state_features: list[str]
    lidar_clutter: str
    cameras: str | None
    camera_hfov_deg: float | None

    @property
    def gym_id(self) -> str: ...

    @property
    def gym_kwargs(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Evaluation:
    """One evaluation: a policy checkpoint (``policy_path``) or an expert by name, on ``episodes``
    episodes from ``seed``, in the env of ``env``."""

    env: EnvSettings
    episodes: int
    seed: int
    policy_path: Path | None = None
    expert: str | None = None
    device: str = "cpu"
    """The policy's device (cpu, cuda)."""
    n_action_steps: int | None = None
    """A policy's actions executed per predicted chunk (None: the checkpoint's)."""
    batch_size: int = 2
    """lerobot-eval's parallel envs; in `run_blocks`, a task's episodes."""


def read_json(path: Path) -> Any:
    """The JSON in ``path``; a `ValueError` naming the file if it holds none."""
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e})") from e


def checkpoint_env(policy_path: Path) -> dict[str, Any]:
    """The settings of the env the checkpoint was trained with (empty if it names none)."""
    train = policy_path / "train_config.json"
    config = read_json(train) if train.is_file() else {}
    env = config.get("env") if isinstance(config, dict) else None
    return env if isinstance(env, dict) else {}


def checkpoint_image_size(policy_path: Path) -> tuple[int, int] | None:
    """The checkpoint's camera size: that of its visual inputs (None: it reads no image)."""
    path = policy_path / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no LeRobot checkpoint at {policy_path} (config.json missing)")
    config = read_json(path)
    inputs = config.get("input_features") if isinstance(config, dict) else None
    if not isinstance(inputs, dict) or not inputs:
        raise ValueError(f"{path} names no input_features: it is not a trained LeRobot policy's config")
    try:
        shapes = [f["shape"] for f in inputs.values() if f["type"] == "VISUAL"]
    except (TypeError, KeyError) as e:
        raise ValueError(f"{path}: input_features must map names to {{type, shape}}, got {inputs}") from e
    return (int(shapes[0][1]), int(shapes[0][2])) if shapes else None


def run_policy(evaluation: Evaluation, out: Path) -> list[dict[str, Any]]:
    """Run ``lerobot-eval`` on the checkpoint and return its episodes' metrics."""
    from lerobot_rowturn.evaluation.metrics import read_jsonl

    e, cfg = evaluation, evaluation.env
    env_flags = {
        "episode_length": cfg.episode_length,
        "preset": cfg.preset,
        "direction": cfg.direction,
        "rows_to_skip": cfg.rows_to_skip,
        "initial_condition": cfg.initial_condition,
        "init_noise_scale": cfg.init_noise_scale,
        "image_height": cfg.image_height,
        "image_width": cfg.image_width,
        "state_features": "[" + ",".join(cfg.state_features) + "]",
        "environment_state_features": "[" + ",".join(cfg.environment_state_features) + "]",
        "lidar_clutter": cfg.lidar_clutter,
        "metrics_path": str(out / EPISODES_FILE),
        **{k: getattr(cfg, k) for k in ("cameras", "camera_hfov_deg") if getattr(cfg, k) is not None},
    }
    command = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_eval",
        f"--policy.path={e.policy_path}",
        f"--policy.device={e.device}",
        *([f"--policy.n_action_steps={e.n_action_steps}"] if e.n_action_steps else []),
        "--env.type=cornrowturn",
        *(f"--env.{k}={v}" for k, v in env_flags.items()),
        f"--eval.n_episodes={e.episodes}",
        f"--eval.batch_size={min(e.batch_size, e.episodes)}",
        # Envs without cameras step in this process: worker start-up and pipes cost more than the physics
        # (the same episodes; 20 of a state-only policy in 48 instead of 70 s, benchmarks/README.md).
        f"--eval.use_async_envs={str(cfg.cameras != NO_CAMERAS).lower()}",
        f"--seed={e.seed}",
        f"--output_dir={out / 'lerobot_eval'}",
    ]
    log = out / "lerobot_eval.log"
    with open(log, "w") as f:
        done = subprocess.run(
            command, stdout=f, stderr=subprocess.STDOUT, check=False, preexec_fn=end_with_parent()
        )
    if done.returncode:
        tail = "\n".join(log.read_text().splitlines()[-15:])
        raise ValueError(f"lerobot-eval failed (exit {done.returncode}); see {log}:\n{tail}")
    return read_jsonl(out / EPISODES_FILE, start_seed=e.seed, n_episodes=e.episodes)


def run_expert(evaluation: Evaluation, out: Path) -> list[dict[str, Any]]:
    """Roll the expert out episode by episode through `EpisodeMetricsLogger`."""
    import gymnasium as gym

    from lerobot_rowturn.data.recording import run_episode
    from lerobot_rowturn.evaluation.metrics import EpisodeMetricsLogger

    if evaluation.expert is None:
        raise ValueError("an expert run needs an expert's name")
    expert, expert_options = EXPERTS[evaluation.expert], ExpertOptions()
    cfg = evaluation.env
    kwargs = {**cfg.gym_kwargs, "render_mode": None}
    env = gym.make(cfg.gym_id, disable_env_checker=True, **kwargs)
    env = EpisodeMetricsLogger(env, out / EPISODES_FILE, run_id=uuid.uuid4().hex[:12])
    records = []
    try:
        for seed in range(evaluation.seed, evaluation.seed + evaluation.episodes):
            controller = expert.factory(seed, expert_options)
            run_episode(
                env,
                controller,
                seed=seed,
                source=expert.source,
                max_steps=cfg.episode_length,
                on_stop=env.finish,
            )
            if env.last_record is None:
                raise RuntimeError(f"episode {seed} ended without a metrics record")
            records.append(env.last_record)
    finally:
        env.close()
    return records


def evaluate(evaluation: Evaluation, out: Path) -> list[dict[str, Any]]:
    """One block of episodes, in this process or a Ray worker: a policy through lerobot-eval, or an expert."""
    out.mkdir(parents=True, exist_ok=True)
    (out / EPISODES_FILE).unlink(missing_ok=True)
    return run_policy(evaluation, out) if evaluation.policy_path else run_expert(evaluation, out)


def run_blocks(evaluation: Evaluation, out: Path, ray_address: str) -> list[dict[str, Any]]:
    """The episodes in blocks of ``batch_size`` seeds as Ray tasks, merged into ``out`` by seed."""
    from tqdm import tqdm

    e = evaluation
    blocks = []
    for start in range(e.seed, e.seed + e.episodes, e.batch_size):
        n = min(e.batch_size, e.seed + e.episodes - start)
        blocks.append((replace(e, seed=start, episodes=n), out / "blocks" / f"{start:09d}"))
    records: list[dict[str, Any]] = []
    with tqdm(total=e.episodes, desc="eval blocks", unit="ep") as bar:

        def done(block: list[dict[str, Any]]) -> None:
            records.extend(block)
            bar.update(len(block))

        run_ray_tasks(ray_address, os.cpu_count() or 1, evaluate, blocks, done)
    return write_as_one_run(out, sorted(records, key=lambda r: r["seed"]))


def write_as_one_run(out: Path, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``records`` (from several runs) as one run's in ``out / EPISODES_FILE``, as readers of it expect
    (`metrics.read_jsonl`); returns them with their new run id."""
    run_id = uuid.uuid4().hex[:12]
    records = [{**r, "run_id": run_id} for r in records]
    (out / EPISODES_FILE).write_text("".join(json.dumps(r) + "\n" for r in records))
    return records
