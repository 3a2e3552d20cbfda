"""Training throughput of each bundled diffusion preset: samples/s of LeRobot's diffusion update on the CPU.

Builds the stock `DiffusionPolicy` from each preset's policy section (its ``input_features`` where it names
them, else three 96x128 cameras and the preset's state), with normalisation stats of a plausible range, and
times ``--steps`` optimizer updates on random batches of the preset's batch size after one warm-up update,
side by side in one process. Data loading is left out (``lerobot-train`` measured it at under 0.1 s a step).
The ``paper`` preset is a GPU recipe; on the CPU it is timed at batch 8 so the run stays short, and its
figure says so.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from lerobot_rowturn.plugin.config import POLICY_CONFIGS, CornRowTurnEnvConfig, policy_config
from lerobot_rowturn.sim.env import state_names

CPU_BATCH_CAP = {"paper": 8}


def _policy(preset: str):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    config = policy_config(preset)
    fields = {k: v for k, v in config["policy"].items() if k not in ("type", "device", "use_amp")}
    for key in ("resize_shape", "crop_shape"):
        if fields.get(key) is not None:
            fields[key] = tuple(fields[key])
    fields.pop("input_features", None)
    if named := config["policy"].get("input_features"):
        inputs = {
            k: PolicyFeature(type=FeatureType[f["type"]], shape=tuple(f["shape"])) for k, f in named.items()
        }
    else:
        env = CornRowTurnEnvConfig(state_features=config["env"].get("state_features", ["velocity"]))
        image = env.features["observation.images.front"].shape
        visual = PolicyFeature(type=FeatureType.VISUAL, shape=(3, image[0], image[1]))
        inputs = {k: visual for k in env.features if k.startswith("observation.images.")}
        n_state = len(state_names(env.state_features))
        inputs["observation.state"] = PolicyFeature(type=FeatureType.STATE, shape=(n_state,))
    outputs = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))}
    cfg = DiffusionConfig(**fields, device="cpu", input_features=inputs, output_features=outputs)
    return DiffusionPolicy(cfg), config["batch_size"], inputs


def bench_preset(preset: str, steps: int) -> dict:
    policy, batch_size, inputs = _policy(preset)
    cfg = policy.config
    batch_size = min(batch_size, CPU_BATCH_CAP.get(preset, batch_size))
    n_obs, horizon = cfg.n_obs_steps, cfg.horizon
    batch = {  # images in [0, 1], states standard normal
        k: (torch.rand if k.startswith("observation.images.") else torch.randn)(batch_size, n_obs, *f.shape)
        for k, f in inputs.items()
    }
    batch["action"] = torch.randn(batch_size, horizon, 2)
    batch["action_is_pad"] = torch.zeros(batch_size, horizon, dtype=torch.bool)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
    policy.train()

    def update() -> None:
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    update()  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        update()
    seconds = (time.perf_counter() - start) / steps
    return {
        "batch_size": batch_size,
        "s_per_step": round(seconds, 3),
        "samples_per_s": round(batch_size / seconds, 1),
        "params_m": round(sum(p.numel() for p in policy.parameters()) / 1e6, 1),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=3, help="timed updates per preset")
    parser.add_argument("--presets", nargs="+", default=list(POLICY_CONFIGS), choices=POLICY_CONFIGS)
    args = parser.parse_args(argv)
    figures = {"torch_threads": torch.get_num_threads()}
    for preset in args.presets:
        figures[preset] = bench_preset(preset, args.steps)
        print(f"   {preset}: {figures[preset]}", flush=True)
    if {"cpu-tiny", "cpu-turn"} <= set(figures):
        tiny, turn = figures["cpu-tiny"]["samples_per_s"], figures["cpu-turn"]["samples_per_s"]
        figures["cpu_turn_over_cpu_tiny_samples_per_s"] = round(turn / tiny, 2)
    return figures


if __name__ == "__main__":
    print(json.dumps(main()))
