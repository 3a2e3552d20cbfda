"""Import teleop logs of a real robot from ROS bags as raw episodes (source ``teleop_real``).

Reads ROS 1 ``.bag`` files and ROS 2 bag folders (``.db3`` or ``.mcap``) with `rosbags`, no ROS install
needed (``pip install lerobot_env_rowturn[ros]``). A mapping file names the camera, command, odometry and
IMU topics and how episodes are cut (a marker topic or time ranges); see ``bag_mappings/terrasentia.toml``
and `lerobot_rowturn.data.bags`. Images and odometry are resampled to the control rate by nearest
timestamp, the command by hold-last; dropped ticks and late messages are reported. An error names the bag,
topic and time, and leaves no episode of the run behind.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "bags", nargs="+", metavar="BAG", type=Path, help="ROS 1 .bag files or ROS 2 bag folders"
    )
    parser.add_argument(
        "--mapping",
        required=True,
        help="mapping file (TOML) naming topics and episode cuts, or a shipped one by name (terrasentia)",
    )
    parser.add_argument("--out", required=True, type=Path, help="folder the raw episodes are written to")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if importlib.util.find_spec("rosbags") is None:
        raise ValueError("reading ROS bags needs rosbags: pip install 'lerobot_env_rowturn[ros]'")
    from lerobot_rowturn.data.bags import BagMapping, import_bags

    mapping = BagMapping.load(args.mapping)
    report = import_bags(args.bags, mapping, args.out, progress=not args.no_progress)
    return {
        "out": str(args.out),
        "bags": len(args.bags),
        "episodes": len(report.episodes),
        "frames": report.frames,
        "ticks": report.ticks,
        "dropped_ticks": report.dropped,
        "late_messages": report.late,
        "open_at_end": report.open_at_end,
    }
