"""What a trained diffusion policy looks at: its spatial-softmax keypoints and the saliency of its yaw-rate
command on each camera image, at the start of the row and at the row end.

The privileged MPC drives one ``in_row`` episode (so that the robot reaches the row end whatever the
policy would do); at its first frame and at the first frame past the row end the policy's own vision
encoder is run on the images. Its keypoints are the expected positions (soft argmax) of each keypoint
channel over the ResNet's last feature map, drawn in image pixels; the saliency is the magnitude of the
gradient of the policy's first yaw-rate command (one denoising run from fixed noise) with respect to the
pixels.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_rowturn.constants import VIEW_ORDER

MOMENTS = ("start of the row", "row end")


@dataclass(frozen=True)
class Look:
    """The policy's view of one moment."""

    moment: str
    images: dict[str, np.ndarray]
    """(H, W, 3) uint8 per camera."""
    keypoints: dict[str, np.ndarray]
    """(K, 2) keypoint positions (x, y) in image pixels per camera."""
    saliency: dict[str, np.ndarray]
    """(H, W) gradient magnitude per camera, scaled so that the largest over all cameras is 1."""
    omega: float
    """The policy's first yaw-rate command there (rad/s)."""

    def saliency_share(self) -> dict[str, float]:
        """Each camera's share of the total saliency."""
        total = sum(float(s.sum()) for s in self.saliency.values()) or 1.0
        return {cam: round(float(s.sum()) / total, 3) for cam, s in self.saliency.items()}


def _train_env(policy_path: Path) -> dict[str, Any]:
    """The env settings the checkpoint was trained with (its ``train_config.json``)."""
    config = policy_path / "train_config.json"
    if not config.is_file():
        raise FileNotFoundError(f"no train_config.json in {policy_path}: not a lerobot-train checkpoint")
    try:
        return json.loads(config.read_text()).get("env") or {}
    except json.JSONDecodeError as e:
        raise ValueError(f"{config} is not valid JSON: {e}") from None


def mpc_frames(env_settings: dict[str, Any], seed: int) -> list[tuple[str, dict[str, Any]]]:
    """The observations at the start of an ``in_row`` episode driven by the MPC and at its row end."""
    import gymnasium as gym

    from lerobot_rowturn import ENV_ID
    from lerobot_rowturn.experts.mpc import MPCController

    kwargs = {
        k: env_settings[k]
        for k in ("cameras", "image_height", "image_width", "camera_hfov_deg", "preset")
        if env_settings.get(k) is not None
    }
    env = gym.make(
        f"lerobot_rowturn:{ENV_ID}",
        disable_env_checker=True,
        direction="left",
        rows_to_skip=1,
        initial_condition="in_row",
        state_features=tuple(env_settings.get("state_features") or ("velocity",)),
        **kwargs,
    )
    try:
        obs, info = env.reset(seed=seed)
        frames = [(MOMENTS[0], obs)]
        controller = MPCController()
        controller.reset(env.unwrapped)
        for _ in range(env.spec.max_episode_steps or 300):
            decision = controller.act(obs, info)
            if decision is None:
                break
            obs, _, terminated, truncated, info = env.step(decision.action)
            if info["phase"] != "start_row":
                frames.append((MOMENTS[1], obs))
                break
            if terminated or truncated:
                break
    finally:
        env.close()
    if len(frames) < 2:
        raise RuntimeError(f"the MPC did not reach the row end on seed {seed}; try another --seed")
    return frames


def look(policy_path: Path, seed: int, device: str = "cpu") -> list[Look]:
    """The checkpoint's keypoints and saliency at the start of the row and at the row end."""
    import torch
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy, SpatialSoftmax
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.constants import OBS_IMAGES, OBS_STATE

    policy = DiffusionPolicy.from_pretrained(str(policy_path))
    policy.to(device).eval()
    config = policy.config
    cameras = [key.removeprefix(f"{OBS_IMAGES}.") for key in config.image_features]
    if not cameras:
        raise ValueError(f"{policy_path} takes no camera images: nothing to look at")
    pre, post = make_pre_post_processors(config, pretrained_path=str(policy_path))
    pools = [m for m in policy.diffusion.modules() if isinstance(m, SpatialSoftmax)]
    captured: list[tuple[torch.Tensor, tuple[int, int]]] = []
    hooks = [
        pool.register_forward_hook(lambda m, i, o: captured.append((o.detach(), tuple(i[0].shape[-2:]))))
        for pool in pools
    ]
    looks = []
    try:
        for moment, obs in mpc_frames(_train_env(policy_path), seed):
            batched = {
                "pixels": {cam: image[None] for cam, image in obs["pixels"].items()},
                **{k: v[None] for k, v in obs.items() if k != "pixels"},
            }
            batch = pre({**preprocess_observation(batched), "task": [""]})
            images = torch.stack([batch[key] for key in config.image_features], dim=-4)  # (1, n, C, H, W)
            images = images.unsqueeze(1).repeat(1, config.n_obs_steps, 1, 1, 1, 1).requires_grad_(True)
            state = batch[OBS_STATE].unsqueeze(1).repeat(1, config.n_obs_steps, 1)
            captured.clear()
            generator = torch.Generator(device=device).manual_seed(0)
            noise = torch.randn(
                (1, config.horizon, config.action_feature.shape[0]), generator=generator, device=device
            )
            actions = policy.diffusion.generate_actions({OBS_STATE: state, OBS_IMAGES: images}, noise=noise)
            actions[0, 0, 1].backward()
            omega = float(post(actions[:, 0].detach())[0, 1])
            grad = images.grad[0].abs().sum(dim=(0, 2)).cpu().numpy()  # (n_cameras, H, W)
            grad = grad / max(float(grad.max()), 1e-12)
            keypoints, (fh, fw) = captured[0][0], captured[0][1]
            keypoints = keypoints.reshape(config.n_obs_steps, len(cameras), -1, 2)[-1].cpu().numpy()
            height, width = images.shape[-2:]
            # SpatialSoftmax places its grid at the feature cells' centres, from -1 to 1.
            px = ((keypoints[..., 0] + 1) / 2 * (fw - 1) + 0.5) / fw * width
            py = ((keypoints[..., 1] + 1) / 2 * (fh - 1) + 0.5) / fh * height
            looks.append(
                Look(
                    moment=moment,
                    images={cam: obs["pixels"][cam] for cam in cameras},
                    keypoints={cam: np.stack([px[i], py[i]], axis=-1) for i, cam in enumerate(cameras)},
                    saliency={cam: grad[i] for i, cam in enumerate(cameras)},
                    omega=omega,
                )
            )
    finally:
        for hook in hooks:
            hook.remove()
    return looks


def attention_figure(looks: list[Look], path: Path, title: str = "") -> Path:
    """One row per moment, one column per camera (as a person looks through them): the image, its
    saliency as a heat overlay and the keypoints as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cameras = [c for c in VIEW_ORDER if c in looks[0].images] + [
        c for c in looks[0].images if c not in VIEW_ORDER
    ]
    fig, axes = plt.subplots(
        len(looks), len(cameras), figsize=(3.2 * len(cameras), 2.7 * len(looks)), squeeze=False
    )
    for row, view in zip(axes, looks, strict=True):
        share = view.saliency_share()
        for ax, cam in zip(row, cameras, strict=True):
            image = view.images[cam]
            ax.imshow(image, interpolation="nearest")
            heat = plt.get_cmap("inferno")(view.saliency[cam])
            heat[..., 3] = 0.85 * np.sqrt(view.saliency[cam])  # transparent where the command ignores it
            ax.imshow(heat, interpolation="bilinear")
            kp = view.keypoints[cam]
            ax.scatter(
                kp[:, 0] - 0.5, kp[:, 1] - 0.5, s=14, c=np.arange(len(kp)), cmap="tab20", edgecolors="w"
            )
            ax.set_xlim(-0.5, image.shape[1] - 0.5)
            ax.set_ylim(image.shape[0] - 0.5, -0.5)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{cam}: {share[cam]:.0%} of saliency", fontsize=9)
        row[0].set_ylabel(f"{view.moment}\nomega {view.omega:+.2f} rad/s", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
