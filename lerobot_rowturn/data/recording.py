"""Running a controller in the env and recording what it did as a raw episode."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from lerobot_rowturn.constants import MAX_EPISODE_STEPS, SEGMENTS
from lerobot_rowturn.data.episodes import EpisodeWriter
from lerobot_rowturn.experts.controller import Controller
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.lidar import lidar_clutter_record
from lerobot_rowturn.sim.require import require
from lerobot_rowturn.sim.robot import robot_facts
from lerobot_rowturn.sim.task import Phase


def episode_id(source: str, seed: int) -> str:
    return f"{source}-{seed:07d}"


def episode_meta(env: CornRowTurnEnv, source: str, seed: int | None) -> dict[str, Any]:
    """The metadata every raw episode carries, read from an env just after `reset`."""
    return {
        "source": source,
        "seed": seed,
        "field_preset": env.preset,
        "field_params": asdict(env.field_config),
        "field": env.field.summary(),
        "task": require(env.task, "env.task").to_dict(),
        "task_string": env.task_description,
        "initial_condition": env.initial_condition,
        "initial_pose": env.initial_pose.tolist(),
        "control_hz": round(1.0 / env.control_dt),
        "camera_hfov_deg": env.camera_hfov_deg,
        "camera_rig": [c.to_dict() for c in env.cameras],
        "state_names": list(env.state_names),
        "lidar_clutter": lidar_clutter_record(env.lidar_clutter),
        "robot": robot_facts(),
    }


def outcome_of(info: dict[str, Any], steps: int, reason: str | None) -> dict[str, Any]:
    termination = info["termination"] or reason or "time_limit"
    return {
        "success": bool(info["is_success"]),
        "termination": termination,
        "steps": steps,
        "contacts": int(info["contacts"]),
        "plants_hit": int(info["plants_hit"]),
        "distance": round(float(info["distance"]), 4),
    }


def run_episode(
    env: gym.Env,
    controller: Controller,
    *,
    seed: int,
    source: str,
    out_dir: Path | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int = MAX_EPISODE_STEPS,
    extra_meta: dict[str, Any] | None = None,
    on_stop: Callable[[dict[str, Any]], object] | None = None,  # its return value is ignored
) -> tuple[dict[str, Any], Path | None]:
    """Roll ``controller`` out for one episode of ``env`` (a `CornRowTurnEnv`, wrapped or not); with
    ``out_dir``, record it (``extra_meta`` joins its metadata; a decision with ``record=False`` is executed,
    not recorded). The episode ends when the env terminates or truncates it, after ``max_steps``, or when
    the controller stops; then ``on_stop`` gets the last info with the controller's reason as its
    ``termination``. Returns (outcome, path: None where nothing was recorded)."""
    base = cast(CornRowTurnEnv, env.unwrapped)
    obs, info = env.reset(seed=seed, options=options)
    controller.reset(base)
    writer = None
    if out_dir is not None:
        writer = EpisodeWriter(
            Path(out_dir),
            episode_id(source, seed),
            {**episode_meta(base, source, seed), **(extra_meta or {})},
            fps=base.metadata["render_fps"],
            image_shape=base.image_size,
            cameras=[c.name for c in base.cameras],
        )
    steps, reason = 0, None
    try:
        for steps in range(1, max_steps + 1):
            decision = controller.act(obs, info)
            if decision is None:
                reason = controller.stop_reason or "controller_stopped"
                steps -= 1
                if on_stop is not None:
                    on_stop({**info, "termination": reason})
                break
            action = np.asarray(decision.action, np.float32)
            command = action if decision.command is None else np.asarray(decision.command, np.float32)
            if writer is not None and decision.record:
                writer.add(
                    obs.get("pixels", {}),
                    timestamp=require(base.data, "env.data").time,
                    action=action,
                    command=command,
                    state=obs["agent_pos"],
                    velocity=info["velocity"],
                    pose=info["pose"],
                    phase=int(Phase[info["phase"].upper()]),
                    lane=info["lane"],
                    contacts=info["contacts"],
                    in_contact=info["in_contact"],
                    perturbed=decision.command is not None,
                    segment=SEGMENTS[decision.segment],
                )
            obs, _, terminated, truncated, info = env.step(command)
            if terminated or truncated:
                break
        outcome = outcome_of(info, steps, reason)
        path = None
        if writer is not None and len(writer):
            path = writer.save(outcome)
        elif writer is not None:
            writer.discard()
    except BaseException:
        if writer is not None:
            writer.discard()
        raise
    return outcome, path
