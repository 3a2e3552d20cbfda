"""A trained LeRobot checkpoint in this process: loaded with its own pre- and post-processors
(`load_policy`), an env observation as its batch (`policy_batch`), and `PolicyLearner`, which drives the
env closed loop as ``lerobot-eval`` does (``select_action`` with its observation history and action
queue), one env at a time: DAgger's learner (`lerobot_rowturn.experts.dagger`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from lerobot_rowturn.sim.env import CornRowTurnEnv


@dataclass
class LoadedPolicy:
    """A checkpoint's policy (in eval mode, on ``device``) and its processors."""

    policy: Any
    pre: Any
    post: Any
    device: str

    @property
    def config(self) -> Any:
        return self.policy.config


def load_policy(policy_path: Path, device: str = "cpu", n_action_steps: int | None = None) -> LoadedPolicy:
    """The ``pretrained_model`` folder ``policy_path``'s policy, of whichever type its config names,
    with the pre- and post-processors it was saved with (its normalisation stats); ``n_action_steps``
    overrides its re-planning rate."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    config = PreTrainedConfig.from_pretrained(str(policy_path))
    if n_action_steps is not None:
        config.n_action_steps = n_action_steps
    policy = get_policy_class(config.type).from_pretrained(str(policy_path), config=config)
    policy.to(device).eval()
    pre, post = make_pre_post_processors(
        policy.config,
        pretrained_path=str(policy_path),
        preprocessor_overrides={"device_processor": {"device": device}},
    )
    return LoadedPolicy(policy, pre, post, device)


def policy_batch(loaded: LoadedPolicy, obs: dict[str, Any], task: str = "") -> dict[str, Any]:
    """One env observation (``pixels`` per camera, ``agent_pos``, ``environment_state``), batched,
    in LeRobot's keys and through the policy's preprocessor."""
    from lerobot.envs.utils import preprocess_observation

    batched: dict[str, Any] = {k: np.asarray(v)[None] for k, v in obs.items() if k != "pixels"}
    if obs.get("pixels"):
        batched["pixels"] = {cam: image[None] for cam, image in obs["pixels"].items()}
    return loaded.pre({**preprocess_observation(batched), "task": [task]})


def checkpoint_env(policy_path: Path) -> dict[str, Any]:
    """The settings of the env the checkpoint was trained with (its ``train_config.json``'s ``env``)."""
    config = Path(policy_path) / "train_config.json"
    if not config.is_file():
        raise FileNotFoundError(f"no train_config.json in {policy_path}: not a lerobot-train checkpoint")
    try:
        return json.loads(config.read_text()).get("env") or {}
    except json.JSONDecodeError as e:
        raise ValueError(f"{config} is not valid JSON: {e}") from None


def normalization_stats(policy_path: Path) -> dict[str, dict[str, list[float]]]:
    """The statistics the checkpoint's preprocessor normalises its features with (its normaliser step's state
    file), in the form of a dataset's ``meta/stats.json``: ``{feature: {statistic: values}}``."""
    from safetensors.numpy import load_file

    preprocessor = Path(policy_path) / "policy_preprocessor.json"
    steps = json.loads(preprocessor.read_text())["steps"] if preprocessor.is_file() else []
    normalizers = [s for s in steps if s.get("registry_name") == "normalizer_processor"]
    if not normalizers:
        raise ValueError(f"{policy_path} has no normaliser statistics (no normalizer_processor step)")
    features = normalizers[0]["config"]["features"]
    stats: dict[str, dict[str, list[float]]] = {}
    for key, values in load_file(Path(policy_path) / normalizers[0]["state_file"]).items():
        feature, _, statistic = key.rpartition(".")
        if feature in features:
            stats.setdefault(feature, {})[statistic] = values.tolist()
    return stats


def reads_images(policy_path: Path) -> bool:
    """Whether the checkpoint's inputs include a camera image."""
    config = json.loads((Path(policy_path) / "config.json").read_text())
    return any(f.get("type") == "VISUAL" for f in (config.get("input_features") or {}).values())


class PolicyLearner:
    """A checkpoint driving one env closed loop (`experts.dagger.Learner`): per episode, the policy is
    reset (its observation history and action queue) and torch is seeded from the episode seed, so an
    episode's commands depend on its seed alone. ``environment_state`` names the state features the
    checkpoint takes as ``observation.environment_state`` rather than in ``observation.state`` (its
    training env's ``environment_state_features``): they are split out of ``agent_pos`` as the LeRobot
    env does."""

    def __init__(
        self,
        policy_path: Path,
        *,
        device: str = "cpu",
        n_action_steps: int | None = None,
        environment_state: Sequence[str] = (),
    ) -> None:
        self.loaded = load_policy(policy_path, device, n_action_steps)
        self.environment_state = tuple(environment_state)
        self._state: list[int] | None = None
        self._environment: list[int] = []
        self.task = ""

    def reset(self, env: CornRowTurnEnv, seed: int) -> None:
        import torch

        from lerobot_rowturn.sim.env import state_names

        moved = set(state_names(self.environment_state))
        names = list(env.state_names)
        self._state = [i for i, n in enumerate(names) if n not in moved]
        self._environment = [i for i, n in enumerate(names) if n in moved]
        self.task = env.task_description
        self.loaded.policy.reset()
        torch.manual_seed(seed)

    def command(self, obs: dict[str, Any]) -> np.ndarray:
        import torch

        assert self._state is not None, "reset the learner before its first command"
        obs = dict(obs)
        state = np.asarray(obs["agent_pos"], np.float32)
        obs["agent_pos"] = state[self._state]
        if self._environment:
            obs["environment_state"] = state[self._environment]
        batch = policy_batch(self.loaded, obs, self.task)
        with torch.inference_mode():
            action = self.loaded.policy.select_action(batch)
        return self.loaded.post(action)[0].detach().cpu().numpy().astype(np.float64)
