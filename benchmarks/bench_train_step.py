"""Where a training step of a camera preset (default ``cpu-vision``) goes, and what each option buys.

Data loading: the same recorded frames at the preset's image size as a LeRobotDataset of videos (what
`rowturn convert` writes; decoded by PyAV here) and of images (PNG in the parquet files, LeRobot's
``use_videos=False``); ms per training sample with the preset's delta timestamps (every camera at every
observation step, the action chunk). Model, on random batches of the preset's batch size: the shared
ResNet-18 over every camera image (forward and backward), the U-Net on its conditioning (forward and
backward), the optimizer step, and a whole update; then the whole update with 96x128 and with 36x48
images, with batch 32, with two observation steps and with one encoder per camera, each a single change
from the preset. One process, side by side; torch uses the threads it is given (``OMP_NUM_THREADS``).

    MUJOCO_GL=egl HF_HUB_OFFLINE=1 python -m benchmarks.bench_train_step [--preset cpu-vision]
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmarks.bench_convert import record
from lerobot_rowturn.plugin.config import policy_config

REPEATS = 3


def _best(work: Any, repeats: int = REPEATS) -> float:
    """Seconds of the fastest of ``repeats`` calls of ``work`` after one warm-up call."""
    work()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times)


def _policy(config: dict[str, Any]) -> Any:
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    fields = {k: v for k, v in config["policy"].items() if k not in ("type", "device", "input_features")}
    inputs = {
        k: PolicyFeature(type=FeatureType[f["type"]], shape=tuple(f["shape"]))
        for k, f in config["policy"]["input_features"].items()
    }
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))}
    return DiffusionPolicy(
        DiffusionConfig(**fields, device="cpu", input_features=inputs, output_features=outputs)
    )


def _batch(policy: Any, batch_size: int) -> dict[str, torch.Tensor]:
    cfg = policy.config
    batch = {
        k: (torch.rand if k.startswith("observation.images.") else torch.randn)(
            batch_size, cfg.n_obs_steps, *f.shape
        )
        for k, f in cfg.input_features.items()
    }
    batch["action"] = torch.randn(batch_size, cfg.horizon, 2)
    batch["action_is_pad"] = torch.zeros(batch_size, cfg.horizon, dtype=torch.bool)
    return batch


def model_parts(config: dict[str, Any]) -> dict[str, float]:
    """Seconds of each part of one update of ``config``'s policy, and of the whole update."""
    policy = _policy(config)
    policy.train()
    cfg, model = policy.config, policy.diffusion
    batch_size = config["batch_size"]
    batch = _batch(policy, batch_size)
    n_cams = len(cfg.image_features)
    images = torch.rand(batch_size * cfg.n_obs_steps * n_cams, *next(iter(cfg.image_features.values())).shape)
    encoders = model.rgb_encoder if cfg.use_separate_rgb_encoder_per_camera else [model.rgb_encoder]

    def encoder() -> None:
        chunks = images.chunk(len(encoders))
        sum(enc(x).sum() for enc, x in zip(encoders, chunks, strict=True)).backward()

    cond = torch.randn(batch_size, _cond_dim(policy))
    trajectory = torch.randn(batch_size, cfg.horizon, 2)
    steps = torch.randint(0, cfg.num_train_timesteps, (batch_size,))

    def unet() -> None:
        model.unet(trajectory, steps, global_cond=cond).sum().backward()

    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)

    def update() -> None:
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    parts = {"resnet_s": _best(encoder), "unet_s": _best(unet)}
    update()  # every parameter has a gradient now
    parts["optimizer_s"] = _best(optimizer.step)
    parts["update_s"] = _best(update)
    return {k: round(v, 4) for k, v in parts.items()}


def _cond_dim(policy: Any) -> int:
    cfg = policy.config
    per_step = (
        cfg.robot_state_feature.shape[0] + len(cfg.image_features) * cfg.spatial_softmax_num_keypoints * 2
    )
    return per_step * cfg.n_obs_steps


def _image_dataset(video_root: Path, root: Path) -> Path:
    """The video dataset's frames rewritten as a LeRobotDataset of PNG images (``use_videos=False``)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source = LeRobotDataset("bench/video", root=video_root, video_backend="pyav")
    features = {
        k: ({**v, "dtype": "image"} if v["dtype"] == "video" else v)
        for k, v in source.meta.features.items()
        if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")
    }
    out = LeRobotDataset.create("bench/image", source.fps, features, root=root, use_videos=False)
    for i in range(len(source)):
        item = source[i]
        frame = {  # images as HWC arrays, tensors as arrays, strings (the episode identity) as they are
            k: (
                item[k].permute(1, 2, 0).numpy()
                if features[k]["dtype"] == "image"
                else item[k].numpy()
                if features[k]["dtype"] != "string"
                else item[k]
            )
            for k in features
        }
        out.add_frame({**frame, "task": item["task"]})
        if i + 1 == len(source) or int(source[i + 1]["episode_index"]) != int(item["episode_index"]):
            out.save_episode()
    out.finalize()
    return root


def loading(config: dict[str, Any], tmp: Path, episodes: int, frames: int) -> dict[str, float]:
    """ms per training sample from a video dataset and from an image dataset of the same frames."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_rowturn.data.convert import convert

    env = config["env"]
    cameras = [
        k.removeprefix("observation.images.") for k in config["policy"]["input_features"] if "images" in k
    ]
    raw = record(tmp / "raw", episodes, frames, env["image_height"], env["image_width"])
    video = tmp / "video"
    convert([raw], "bench/video", video, cameras=cameras, extras=False, progress=False)
    image = _image_dataset(video, tmp / "image")
    policy = _policy(config).config
    out = {}
    for name, root in (("video", video), ("image", image)):
        meta = LeRobotDatasetMetadata(f"bench/{name}", root=root)
        deltas = resolve_delta_timestamps(policy, meta)
        ds = LeRobotDataset(f"bench/{name}", root=root, delta_timestamps=deltas, video_backend="pyav")
        order = np.random.default_rng(0).permutation(len(ds))[:100]
        ds[int(order[0])]  # warm-up: open files
        start = time.perf_counter()
        for i in order:
            ds[int(i)]
        out[f"{name}_ms_per_sample"] = round(1000 * (time.perf_counter() - start) / len(order), 2)
    out["video_over_image"] = round(out["video_ms_per_sample"] / out["image_ms_per_sample"], 2)
    return out


def _variant(config: dict[str, Any], **change: Any) -> dict[str, Any]:
    """``config`` with one change: ``image_size`` (all cameras), ``batch_size``, or policy fields."""
    out = copy.deepcopy(config)
    if batch_size := change.pop("batch_size", None):
        out["batch_size"] = batch_size
    if size := change.pop("image_size", None):
        for f in out["policy"]["input_features"].values():
            if f["type"] == "VISUAL":
                f["shape"] = [3, *size]
    out["policy"].update(change)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu-vision", help="a bundled camera preset")
    parser.add_argument("--episodes", type=int, default=3, help="recorded episodes for the loading figures")
    parser.add_argument("--frames", type=int, default=40, help="steps per recorded episode")
    args = parser.parse_args(argv)
    config = policy_config(args.preset)
    if not any(f["type"] == "VISUAL" for f in config["policy"].get("input_features", {}).values()):
        raise ValueError(f"{args.preset} names no camera inputs: nothing to load or encode")
    figures: dict[str, Any] = {"preset": args.preset, "torch_threads": torch.get_num_threads()}
    figures["batch_size"] = config["batch_size"]
    tmp = Path(tempfile.mkdtemp(prefix="bench_train_step-"))
    try:
        figures["loading"] = loading(config, tmp, args.episodes, args.frames)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    figures["parts"] = model_parts(config)
    update = figures["parts"]["update_s"]
    # A loader worker decodes beside the update: the step waits only for what the worker cannot hide.
    figures["loading_s_per_step_video"] = round(
        figures["loading"]["video_ms_per_sample"] * config["batch_size"] / 1000, 3
    )
    variants = {
        "images_96x128": {"image_size": (96, 128)},
        "images_36x48": {"image_size": (36, 48)},
        "batch_32": {"batch_size": 32},
        "two_observation_steps": {"n_obs_steps": 2, "drop_n_last_frames": 7},
        "encoder_per_camera": {"use_separate_rgb_encoder_per_camera": True},
    }
    figures["update_over_preset"] = {
        name: round(model_parts(_variant(config, **change))["update_s"] / update, 2)
        for name, change in variants.items()
    }
    print(json.dumps(figures, sort_keys=True))
    return figures


if __name__ == "__main__":
    main()
