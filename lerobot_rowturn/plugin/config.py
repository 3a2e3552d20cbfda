"""LeRobot env config ``cornrowturn``: ``--env.type=cornrowturn`` in ``lerobot-train`` and ``lerobot-eval``.

Discovered through the ``lerobot_env_rowturn`` distribution (LeRobot imports ``lerobot_env_*`` dists),
which imports this module. Every env is wrapped in `EpisodeMetricsLogger` (row-skip metrics as JSON lines
to ``--env.metrics_path``) inside LeRobot's ``FreezeAfterEpisodeEnd``.
"""

from __future__ import annotations

import functools
import importlib.resources
import json
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from lerobot_rowturn import ENV_ID
from lerobot_rowturn.constants import (
    ACTION,
    CONTROL_HZ,
    DIRECTIONS,
    IMAGE_SIZE,
    INITIAL_CONDITIONS,
    MAX_EPISODE_STEPS,
    OBS_ENV_STATE,
    OBS_IMAGES,
    OBS_STATE,
    PAPER_STATE,
    RANDOM,
    RANDOM_ALIASES,
)
from lerobot_rowturn.envs.cameras import Rig, resolve_rig
from lerobot_rowturn.evaluation.metrics import EpisodeMetricsLogger
from lerobot_rowturn.sim.env import CornRowTurnEnv, state_names
from lerobot_rowturn.sim.lidar import DEFAULT_LIDAR_CLUTTER

POLICY_CONFIGS = ("cpu-tiny", "cpu-turn", "cpu-vision", "cpu-goal", "paper")


def policy_config_path(name: str) -> Path:
    """A bundled diffusion training config for ``lerobot-train --config_path=...``.

    ``cpu-tiny`` trains a few hundred steps in minutes on two CPU cores; ``cpu-turn`` (state and lidar),
    ``cpu-vision`` (three cameras and proprioception) and ``cpu-goal`` (state, goal and the realistic
    lidar as a bird's-eye grid, four tasks) are the CPU recipes of ``rowturn recipe``; ``paper`` is the
    GPU recipe.
    Both still need ``--dataset.repo_id`` (and ``--dataset.root`` for a local dataset).
    """
    if name not in POLICY_CONFIGS:
        raise ValueError(f"unknown policy config {name!r}; choose one of {list(POLICY_CONFIGS)}")
    return Path(str(importlib.resources.files("lerobot_rowturn.plugin") / "policy_configs" / f"{name}.json"))


def policy_config(name: str) -> dict[str, Any]:
    """The bundled training config ``name`` (`policy_config_path`) as a dict."""
    return json.loads(policy_config_path(name).read_text())


class SplitEnvironmentState(gym.ObservationWrapper):
    """Moves the ``features`` (some of the env's ``state_features``) out of ``agent_pos`` into
    ``environment_state``, which LeRobot reads as ``observation.environment_state``."""

    def __init__(self, env: gym.Env, features: Sequence[str]) -> None:
        super().__init__(env)
        moved = set(state_names(features))
        names = cast(CornRowTurnEnv, env.unwrapped).state_names
        self._state = [i for i, n in enumerate(names) if n not in moved]
        self._environment = [i for i, n in enumerate(names) if n in moved]
        box = functools.partial(gym.spaces.Box, -np.inf, np.inf, dtype=np.float32)
        self.observation_space = gym.spaces.Dict(
            {
                **cast(gym.spaces.Dict, env.observation_space).spaces,
                "agent_pos": box((len(self._state),)),
                "environment_state": box((len(self._environment),)),
            }
        )

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        state = observation["agent_pos"]
        return {
            **observation,
            "agent_pos": state[self._state],
            "environment_state": state[self._environment],
        }


def _make_env(
    gym_id: str,
    kwargs: dict[str, Any],
    environment_state: Sequence[str],
    metrics_path: str | None,
    run_id: str,
) -> gym.Env:
    """One env for a vector env: module-level so AsyncVectorEnv workers can unpickle it."""
    from lerobot.envs.utils import FreezeAfterEpisodeEnd

    env = gym.make(gym_id, disable_env_checker=True, **kwargs)
    if environment_state:
        env = SplitEnvironmentState(env, environment_state)
    return FreezeAfterEpisodeEnd(EpisodeMetricsLogger(env, metrics_path, run_id))


@EnvConfig.register_subclass("cornrowturn")
@dataclass
class CornRowTurnEnvConfig(EnvConfig):
    """CornRowTurn-v0 for LeRobot: an image per camera of the rig, ``observation.images.<camera>`` (by
    default the paper's ``front``, ``left`` and ``right``), and ``observation.state`` (the
    ``state_features``, by default the measured ``[v, omega]``, less those in
    ``environment_state_features``, which go to ``observation.environment_state``); action ``[v, omega]``.

    ``direction`` and ``initial_condition`` take one value or ``random`` (drawn per episode; ``both``, the
    older name, is an alias, so older checkpoints' configs still load).

    ``cameras`` names the camera rig: a bundled rig (``cameras``, the default, ``stereo_rear``, or
    ``none``: no cameras, no image features, an env that steps at physics speed for state-only
    policies) or the path of a rig file (docs/cameras.md). ``image_height`` and ``image_width`` are every
    camera's size (LeRobot's policies stack the cameras' images, so they share one); ``camera_hfov_deg``,
    where given, is every camera's field of view (None: each camera's own in the rig).
    """

    task: str | None = ENV_ID
    fps: int = CONTROL_HZ
    episode_length: int = MAX_EPISODE_STEPS
    preset: str = "default"
    direction: str = "left"
    rows_to_skip: int = 1
    start_lane: int | None = None
    initial_condition: str = RANDOM
    init_noise_scale: float = 1.0
    cameras: str | None = None
    image_height: int = IMAGE_SIZE[0]
    image_width: int = IMAGE_SIZE[1]
    camera_hfov_deg: float | None = None
    state_features: list[str] = field(default_factory=lambda: list(PAPER_STATE))
    """What the robot measures (`constants.STATE_FEATURES`); the paper's is ``[velocity]``."""
    environment_state_features: list[str] = field(default_factory=list)
    """Of the ``state_features``, those given as ``observation.environment_state`` instead of in
    ``observation.state`` (the diffusion policy conditions on both; without images it needs this one)."""
    lidar_clutter: str = DEFAULT_LIDAR_CLUTTER
    """The lidar's level of realism, a name of `sim.lidar.LIDAR_CLUTTER` (``clean`` or ``realistic``,
    docs/lidar.md)."""
    render_mode: str | None = "rgb_array"
    metrics_path: str | None = None
    """Append one JSON line of row-skip metrics per finished episode here (None: off)."""
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")
        # The env checks the rest of its settings when built, which is cheap: nothing is built before reset.
        CornRowTurnEnv(**{k: v for k, v in self.gym_kwargs.items() if k != "max_episode_steps"}).close()
        environment_state = self.environment_state_features
        kept = [f for f in self.state_features if f not in environment_state]
        if not kept or any(f not in self.state_features for f in environment_state):
            raise ValueError(
                f"environment_state_features {environment_state} must be some, not all, of the "
                f"state_features {self.state_features}"
            )
        # Visual keys already in policy form, so `--eval.recording=true` can name its dataset features.
        images = {
            f"{OBS_IMAGES}.{c.name}": PolicyFeature(type=FeatureType.VISUAL, shape=(*c.shape, 3))
            for c in self.rig
        }
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(2,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(state_names(kept)),)),
            **images,
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, **{k: k for k in images}}
        if environment_state:
            self.features["environment_state"] = PolicyFeature(
                type=FeatureType.ENV, shape=(len(state_names(environment_state)),)
            )
            self.features_map["environment_state"] = OBS_ENV_STATE

    @property
    def rig(self) -> Rig:
        """The cameras the env carries, with this config's image size and field of view."""
        return resolve_rig(
            self.cameras, height=self.image_height, width=self.image_width, hfov_deg=self.camera_hfov_deg
        )

    @property
    def package_name(self) -> str:
        return "lerobot_rowturn"

    @property
    def gym_id(self) -> str:
        """``lerobot_rowturn:CornRowTurn-v0``: gymnasium imports the package, which registers the id."""
        return f"{self.package_name}:{self.task}"

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "direction": list(DIRECTIONS) if self.direction in RANDOM_ALIASES else self.direction,
            "rows_to_skip": self.rows_to_skip,
            "start_lane": self.start_lane,
            "initial_condition": (
                list(INITIAL_CONDITIONS)
                if self.initial_condition in RANDOM_ALIASES
                else self.initial_condition
            ),
            "init_noise_scale": self.init_noise_scale,
            "control_hz": self.fps,
            "cameras": self.cameras,
            "image_height": self.image_height,
            "image_width": self.image_width,
            "camera_hfov_deg": self.camera_hfov_deg,
            "state_features": tuple(self.state_features),
            "lidar_clutter": self.lidar_clutter,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
        }

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{"cornrowturn": {0: VectorEnv}}``; AsyncVectorEnv (forkserver) when async and ``n_envs > 1``.

        Each call is one metrics run: its JSON lines share a fresh ``run_id``.
        """
        from gymnasium.vector import AutoresetMode

        make_one = functools.partial(
            _make_env,
            self.gym_id,
            self.gym_kwargs,
            tuple(self.environment_state_features),
            self.metrics_path,
            uuid.uuid4().hex[:12],
        )
        kwargs: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}
        vec: gym.vector.VectorEnv
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv([make_one] * n_envs, context="forkserver", **kwargs)
        else:
            vec = gym.vector.SyncVectorEnv([make_one] * n_envs, **kwargs)
        return {self.type: {0: vec}}
