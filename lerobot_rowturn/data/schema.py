"""What a converted dataset holds: its LeRobot features, the per-frame extras taken from the raw episodes,
and the per-episode sidecar file. Shared by the converter, the dataset card and the evaluation plots."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lerobot_rowturn.constants import CAMERAS, SEGMENTS
from lerobot_rowturn.data.episodes import PAPER_STATE_NAMES

SIDECAR = "meta/rowturn_episodes.jsonl"
CARD = "README.md"
"""The dataset card (`data.cards`), at the dataset's root as on the Hub."""
ROBOT_TYPE = "skid_steer"
VIDEO_NAMES = ["height", "width", "channels"]
VW = ["v", "omega"]

EXTRAS: dict[str, tuple[str, str, int, list[str] | None, str]] = {
    # raw field: (feature, dtype, size, names, unit and meaning)
    "command": (
        "info.command",
        "float32",
        2,
        VW,
        "m/s, rad/s; the executed command (differs under perturbation)",
    ),
    "velocity": ("info.velocity", "float32", 2, VW, "m/s, rad/s; true body velocity"),
    "pose": ("info.pose", "float32", 3, ["x", "y", "yaw"], "m, m, rad; privileged world pose"),
    "timestamp": (
        "info.time",
        "float32",
        1,
        None,
        "s since reset in the raw episode (gaps mark dropped frames)",
    ),
    "phase": ("info.phase", "int8", 1, None, "0 start_row, 1 headland_turn, 2 target_row"),
    "lane": ("info.lane", "int8", 1, None, "lane holding the robot, -1 in the headland"),
    "contacts": ("info.contacts", "int32", 1, None, "stalk contact onsets so far"),
    "in_contact": ("info.in_contact", "bool", 1, None, "touching a stalk now"),
    "perturbed": ("info.perturbed", "bool", 1, None, "the executed command was perturbed (DART-style)"),
    "segment": ("info.segment", "int8", 1, None, ", ".join(f"{v} {k}" for k, v in SEGMENTS.items())),
}
"""Per-frame extras taken from the raw ``steps.npz``."""
MAIN_FEATURES = {
    "observation.images.<camera>": "uint8 RGB 0-255, (H, W, 3)",
    "observation.state": "the env's agent_pos: measured [v, omega] and more (see Sensors)",
    "observation.environment_state": "state entries set apart for a policy's environment input (see Sensors)",
    "action": "m/s, rad/s; the source's intended command [v, omega], what a policy learns",
}


STORAGES = ("video", "image")
"""How a dataset stores camera frames: MP4 videos (small; decoded per training sample) or PNG images in
its parquet files (larger; decoded in well under a millisecond, the CPU training choice)."""


def features_for(
    image_shape: Sequence[int],
    state: Sequence[str] = PAPER_STATE_NAMES,
    environment_state: Sequence[str] = (),
    cameras: Sequence[str] = CAMERAS,
    extras: bool = True,
    storage: str = "video",
) -> dict[str, dict[str, Any]]:
    """The LeRobot feature spec for the ``cameras``' images of ``image_shape`` (H, W, 3), in that order,
    stored as ``storage`` (`STORAGES`), a state named ``state``, if any an environment state named
    ``environment_state``, and with ``extras`` the `EXTRAS`."""
    if storage not in STORAGES:
        raise ValueError(f"unknown image storage {storage!r}; choose one of {list(STORAGES)}")
    shape = tuple(int(s) for s in image_shape)
    feats: dict[str, dict[str, Any]] = {
        f"observation.images.{cam}": {"dtype": storage, "shape": shape, "names": VIDEO_NAMES}
        for cam in cameras
    }
    feats["observation.state"] = {"dtype": "float32", "shape": (len(state),), "names": list(state)}
    if environment_state:
        feats["observation.environment_state"] = {
            "dtype": "float32",
            "shape": (len(environment_state),),
            "names": list(environment_state),
        }
    feats["action"] = {"dtype": "float32", "shape": (2,), "names": VW}
    for name, dtype, size, names, _ in EXTRAS.values() if extras else ():
        feats[name] = {"dtype": dtype, "shape": (size,), "names": names}
    return feats


def dataset_cameras(features: dict[str, Any]) -> list[str]:
    """The cameras whose frames a dataset with these ``features`` holds, in their order."""
    prefix = "observation.images."
    return [key.removeprefix(prefix) for key in features if key.startswith(prefix)]


def dataset_storage(features: dict[str, Any]) -> str:
    """How a dataset with these ``features`` stores its camera frames (`STORAGES`; video if it has none)."""
    cameras = dataset_cameras(features)
    return features[f"observation.images.{cameras[0]}"]["dtype"] if cameras else "video"
