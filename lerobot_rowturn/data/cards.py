"""The dataset card (``README.md``) of a converted dataset, filled from its data with a Jinja2 template.

The robot's parameters come from the episodes' metadata (`lerobot_rowturn.data.recording.episode_meta`);
camera poses, sensor noise and model gains are read from the sources that define them (the robot's MJCF,
the constants of `lerobot_rowturn.sim.env` and `lerobot_rowturn.experts.mpc`) without importing those
modules, so that writing a card never loads the simulator.
"""

from __future__ import annotations

import ast
import importlib.util
import itertools
import json
from collections import Counter
from functools import cache
from pathlib import Path
from typing import Any

import jinja2

from lerobot_rowturn.constants import (
    LIDAR_FEATURES,
    LIDAR_FOV_DEG,
    LIDAR_GRID_X,
    LIDAR_GRID_Y,
    LIDAR_RANGE,
    LIDAR_SECTORS,
    OBS_ENV_STATE,
    OBS_IMAGES,
    OBS_STATE,
)
from lerobot_rowturn.data.episodes import UNKNOWN_INT
from lerobot_rowturn.data.schema import (
    CARD,
    EPISODE,
    EXTRAS,
    MAIN_FEATURES,
    SIDECAR,
    dataset_cameras,
    episode_rows,
    write_sidecar,
)
from lerobot_rowturn.datasets_cards import CARDS_DIR
from lerobot_rowturn.envs.cameras import CameraSpec, load_rig

TEMPLATE = CARDS_DIR / "cornrowturn.md"
TAGS = [
    "LeRobot",
    "rowturn",
    "agriculture",
    "under-canopy",
    "row-turning",
    "mujoco",
    "simulation",
    "synthetic",
]
_DOCS = {name: doc for name, _, _, _, doc in EXTRAS.values()}


@cache
def source_values(module: str, cls: str | None = None) -> dict[str, Any]:
    """The literal values in ``module``'s source, read without importing it: its module-level constants,
    or with ``cls`` the literal keyword defaults of ``cls.__init__``."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(f"no source file for module {module!r}", name=module)
    tree = ast.parse(Path(spec.origin).read_text())
    pairs: list[tuple[str, ast.expr]]
    if cls is None:
        assigned = [
            (node.targets[0] if isinstance(node, ast.Assign) else node.target, node.value)
            for node in tree.body
            if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None
        ]
        pairs = [(target.id, value) for target, value in assigned if isinstance(target, ast.Name)]
    else:
        body = next(node.body for node in tree.body if isinstance(node, ast.ClassDef) and node.name == cls)
        init = next(f for f in body if isinstance(f, ast.FunctionDef) and f.name == "__init__").args
        pairs = [(a.arg, d) for a, d in zip(init.kwonlyargs, init.kw_defaults, strict=True) if d is not None]
    values: dict[str, Any] = {}
    for name, node in pairs:
        try:
            values[name] = ast.literal_eval(node)
        except ValueError:  # not a literal (a call, a name)
            continue
    return values


def state_docs() -> dict[str, tuple[str, str]]:
    """Unit and meaning of every ``observation.state`` entry (`constants.STATE_FEATURES`) the env records."""
    env, lidar = source_values("lerobot_rowturn.sim.env"), source_values("lerobot_rowturn.sim.lidar")
    width = LIDAR_FOV_DEG / LIDAR_SECTORS
    v_std, omega_std = source_values("lerobot_rowturn.sim.env", "CornRowTurnEnv")["odometry_noise"]
    return {
        "v": ("m/s", f"measured forward speed: wheel odometry, white noise of std {v_std} m/s"),
        "omega": ("rad/s", f"measured yaw rate: wheel odometry, white noise of std {omega_std} rad/s"),
        "heading": (
            "rad",
            "IMU heading relative to the start row, unwrapped: the measured yaw rate integrated, with a"
            f" per-episode gyro bias of std {env['GYRO_BIAS']} rad/s",
        ),
        "dx": (
            "m",
            "odometry displacement along the start row since reset, from the measured speed and heading"
            f" with a per-episode scale error of std {100 * env['ODOMETRY_SCALE_ERROR']:g} %",
        ),
        "dy": ("m", "the same across the start row, positive to the left"),
        **{
            f"{feature}{i}": (
                "m",
                f"2-D lidar: {reduction} return between {i * width - LIDAR_FOV_DEG / 2:g} and"
                f" {(i + 1) * width - LIDAR_FOV_DEG / 2:g} deg (0 ahead, positive to the left), range noise"
                f" of std {lidar['LIDAR_NOISE']} m, {LIDAR_RANGE:g} m without a return",
            )
            for feature, reduction in LIDAR_FEATURES.items()
            if reduction != "grid"
            for i in range(LIDAR_SECTORS)
        },
        **{
            f"lidar_grid{i}": (
                "log(1 + deg)",
                f"2-D lidar's bird's-eye grid: log(1 + the degrees of scan returning) from {x0:g} to {x1:g} m"
                f" ahead of the lidar, {y0:g} to {y1:g} m to its left (negative: right)",
            )
            for i, ((x0, x1), (y0, y1)) in enumerate(
                itertools.product(itertools.pairwise(LIDAR_GRID_X), itertools.pairwise(LIDAR_GRID_Y))
            )
        },
        "turn_sign": ("-", "the task: +1 turn left, -1 turn right"),
        "rows_to_skip": ("-", "the task: rows to skip"),
        "goal_dy": (
            "m",
            "the target lane's centre across the rows (turn_sign * (rows_to_skip + 1) * row spacing) less"
            " dy: the goal in the robot's odometry",
        ),
    }


def camera_poses(rig: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Each camera of a recorded ``camera_rig`` (None: the default rig, for episodes recorded before
    rigs were): its position and viewing direction in the robot frame, and a recorded rig's horizontal
    field of view."""
    cameras = [CameraSpec(**c) for c in rig] if rig is not None else load_rig()
    return [
        {
            "name": c.name,
            "pos": ", ".join(f"{v:g}" for v in c.pos),
            "yaw": f"{c.yaw_deg:g}",
            "pitch": f"{c.pitch_deg:g}",
            "hfov": f"{c.hfov_deg:g}" if rig else None,
        }
        for c in cameras
    ]


def _ranges(seeds: list[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2, 5"``."""
    if not seeds:
        return "-"
    seeds, spans = sorted(set(seeds)), []
    start = prev = seeds[0]
    for s in [*seeds[1:], None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        spans.append(f"{start}-{prev}" if prev > start else str(start))
        if s is not None:
            start = prev = s
    return ", ".join(spans)


def _size_category(frames: int) -> str:
    for limit, name in (
        (1_000, "n<1K"),
        (10_000, "1K<n<10K"),
        (100_000, "10K<n<100K"),
        (1_000_000, "100K<n<1M"),
    ):
        if frames < limit:
            return name
    return "1M<n<10M"


def _param(value: Any) -> str:
    return " – ".join(map(str, value)) if isinstance(value, list) and len(value) == 2 else str(value)


def card_context(root: Path, repo_id: str) -> dict[str, Any]:
    """What the template needs, read from ``meta/info.json`` and the sidecar at ``root``."""
    info = json.loads((root / "meta" / "info.json").read_text())
    rows = [json.loads(line) for line in (root / SIDECAR).read_text().splitlines()]
    raw = {(r["raw_path"], r["raw_episode"]): r for r in rows}.values()  # one per raw episode
    sources = []
    for name in sorted({r["source"] for r in rows}):
        mine = [r for r in rows if r["source"] == name]
        mine_raw = [r for r in raw if r["source"] == name]
        sources.append(
            {
                "name": name,
                "raw": len(mine_raw),
                "episodes": len(mine),
                "frames": sum(r["raw_frames"][1] - r["raw_frames"][0] for r in mine),
                "success": _success_rate(mine_raw),
                "seeds": _ranges([r["seed"] for r in mine_raw if r["seed"] is not None]),
            }
        )
    real = [r for r in raw if r.get("unknown")]
    presets = []
    for name, n in Counter(r["field_preset"] for r in raw if r["field_preset"] is not None).most_common():
        params = next(r["field_params"] for r in raw if r["field_preset"] == name) or {}
        presets.append({"name": name, "episodes": n, "params": [(k, _param(v)) for k, v in params.items()]})
    features = []
    for name, ft in info["features"].items():
        if name.startswith(f"{OBS_IMAGES}."):
            doc = MAIN_FEATURES[f"{OBS_IMAGES}.<camera>"]
        else:
            doc = MAIN_FEATURES.get(name) or _DOCS.get(name) or "LeRobot bookkeeping"
        names = ", ".join(ft["names"]) if isinstance(ft.get("names"), list) else "-"
        features.append(
            {"name": name, "dtype": ft["dtype"], "shape": tuple(ft["shape"]), "names": names, "doc": doc}
        )
    stored = dataset_cameras(info["features"])
    video = info["features"][f"{OBS_IMAGES}.{stored[0]}"] if stored else {}
    docs, mpc = state_docs(), source_values("lerobot_rowturn.experts.mpc")
    state = [
        (key, name, *docs[name])
        for key in (OBS_STATE, OBS_ENV_STATE)
        for name in info["features"].get(key, {}).get("names", [])
    ]
    return {
        "pretty_name": f"CornRowTurn demonstrations ({repo_id})",
        "tags": TAGS,
        "size_category": _size_category(info["total_frames"]),
        "info": info,
        "raw_total": len(raw),
        "tasks": Counter(r["task_string"] for r in rows).most_common(),
        "sources": sources,
        "initial_conditions": sorted(Counter(r["initial_condition"] or "unknown" for r in raw).items()),
        "terminations": sorted(Counter(r["outcome"]["termination"] for r in raw).items()),
        "split_episodes": sum(1 for r in raw if r["part"][1] > 1),
        "presets": presets,
        "robot_type": info.get("robot_type"),
        "robot": next((r["robot"] for r in raw if r.get("robot")), None),
        "cameras": camera_poses(
            next((r["camera_rig"] for r in raw if r.get("camera_rig") is not None), None)
        ),
        "stored_cameras": stored,
        "image_shape": video.get("shape") or rows[0]["image_shape"],
        "hfov": ", ".join(sorted({f"{r['camera_hfov_deg']:g}" for r in raw if r.get("camera_hfov_deg")}))
        or "-",
        "vcodec": (video.get("info") or {}).get("video.codec", "-"),
        "features": features,
        "state": state,
        "environment_state": OBS_ENV_STATE in info["features"],
        "identity": EPISODE in info["features"],
        "odometry_noise": source_values("lerobot_rowturn.sim.env", "CornRowTurnEnv")["odometry_noise"],
        "gains": {"mu": mpc["MU"], "nu": mpc["NU"]},
        "commands": list(dict.fromkeys(r["converted_by"] for r in rows)),
        "real": {
            "episodes": len(real),
            "bags": sorted({r["bag"] for r in real}),
            "unknown": [EXTRAS[f][0] for f in dict.fromkeys(f for r in real for f in r["unknown"])],
            "resampling": next((r["resampling"] for r in real), None),
            "unknown_int": UNKNOWN_INT,
        },
    }


def _success_rate(rows: list[dict[str, Any]]) -> float | None:
    """Share of successes among the episodes whose success is known (None: none is)."""
    known = [r["outcome"]["success"] for r in rows if r["outcome"]["success"] is not None]
    return sum(known) / len(known) if known else None


def render_card(root: Path, repo_id: str) -> str:
    """The card text for the dataset at ``root``."""
    template = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return template.from_string(TEMPLATE.read_text()).render(**card_context(Path(root), repo_id))


def write_card(root: Path, repo_id: str) -> Path:
    """Write the card as ``README.md`` at ``root`` and return its path."""
    path = Path(root) / CARD
    path.write_text(render_card(root, repo_id))
    return path


def restore_card(root: Path, repo_id: str) -> bool:
    """Write the sidecar and the card of a converted dataset that LeRobot's dataset tools left without
    its card, from its `EPISODE` column; False (nothing written) for a dataset with a card or without
    that column.

    Raises:
        ValueError: the column does not give one row per episode (`schema.episode_rows`).
    """
    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    if (root / CARD).exists() or EPISODE not in info["features"]:
        return False
    write_sidecar(root, episode_rows(root))
    write_card(root, repo_id)
    return True
