"""Draw what a trained diffusion policy looks at (`lerobot_rowturn.evaluation.attention`).

The MPC drives one ``in_row`` episode (turn left, skip one row); at its start and at the row end the
checkpoint's spatial-softmax keypoints and the saliency of its yaw-rate command are drawn on each camera
image into ``--out`` (a PNG). With ``--profile-episodes N`` it also drives N episodes (seeds from
``--seed``) and plots the policy's yaw-rate command on the MPC's frames against the MPC's, over the
distance to the row end, into ``<out>_profile.png``: where the policy's rises first, it would turn early.
Ends with one JSON line: the yaw-rate command and each camera's share of the saliency at both moments,
and the distance to the row end at which each command first exceeds 0.5 rad/s.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--policy.path",
        dest="policy_path",
        type=Path,
        required=True,
        help="a LeRobot pretrained_model folder",
    )
    parser.add_argument("--seed", type=int, default=0, help="the episode's seed (field and start pose)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--device", default="cpu", help="torch device for the policy")
    parser.add_argument(
        "--profile-episodes", type=int, default=0, help="episodes of the yaw-rate profile (0: none)"
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lerobot_rowturn.evaluation.attention import (
        attention_figure,
        first_turn,
        look,
        profile_figure,
        turn_profile,
    )

    if args.out.suffix.lower() != ".png":
        raise ValueError(f"--out must name a .png file, got {args.out}")
    if args.profile_episodes < 0:
        raise ValueError(f"--profile-episodes must be >= 0, got {args.profile_episodes}")
    looks = look(args.policy_path, args.seed, args.device)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    title = f"{args.policy_path} on seed {args.seed}: keypoints (dots) and yaw-rate saliency (heat)"
    attention_figure(looks, args.out, title)
    summary: dict[str, Any] = {
        "figure": str(args.out),
        **{
            view.moment.replace(" ", "_"): {"omega": round(view.omega, 3), "saliency": view.saliency_share()}
            for view in looks
        },
    }
    if args.profile_episodes:
        seeds = list(range(args.seed, args.seed + args.profile_episodes))
        profiles = turn_profile(args.policy_path, seeds, args.device)
        path = args.out.with_name(f"{args.out.stem}_profile.png")
        profile_figure(profiles, path)
        summary["profile"] = {
            "figure": str(path),
            **{
                f"{who}_turns_at_m": [round(first_turn(p, who), 2) for p in profiles]
                for who in ("mpc", "policy")
            },
        }
    return summary
