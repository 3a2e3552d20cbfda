"""Draw what a trained diffusion policy looks at (`lerobot_rowturn.evaluation.attention`).

The MPC drives one ``in_row`` episode (turn left, skip one row); at its start and at the row end the
checkpoint's spatial-softmax keypoints and the saliency of its yaw-rate command are drawn on each camera
image into ``--out`` (a PNG). Ends with one JSON line: the yaw-rate command and each camera's share of
the saliency at both moments.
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


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lerobot_rowturn.evaluation.attention import attention_figure, look

    if args.out.suffix.lower() != ".png":
        raise ValueError(f"--out must name a .png file, got {args.out}")
    looks = look(args.policy_path, args.seed, args.device)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    title = f"{args.policy_path} on seed {args.seed}: keypoints (dots) and yaw-rate saliency (heat)"
    attention_figure(looks, args.out, title)
    return {
        "figure": str(args.out),
        **{
            view.moment.replace(" ", "_"): {"omega": round(view.omega, 3), "saliency": view.saliency_share()}
            for view in looks
        },
    }
