"""The dataset card (``README.md``) of a converted dataset, filled from its data with a Jinja2 template."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import jinja2

from lerobot_rowturn import env
from lerobot_rowturn.convert import EXTRAS, MAIN_FEATURES, SIDECAR
from lerobot_rowturn.datasets_cards import CARDS_DIR
from lerobot_rowturn.episodes import CAMERAS

TEMPLATE = CARDS_DIR / "cornrowturn.md"
TAGS = ["LeRobot", "rowturn", "agriculture", "under-canopy", "row-turning", "mujoco", "simulation"]
_DOCS = {name: doc for name, _, _, _, doc in EXTRAS.values()}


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
                "success": sum(r["outcome"]["success"] for r in mine_raw) / len(mine_raw),
                "seeds": _ranges([r["seed"] for r in mine_raw if r["seed"] is not None]),
            }
        )
    presets = []
    for name, n in Counter(r["field_preset"] for r in raw).most_common():
        params = next(r["field_params"] for r in raw if r["field_preset"] == name) or {}
        presets.append({"name": name, "episodes": n, "params": [(k, _param(v)) for k, v in params.items()]})
    features = []
    for name, ft in info["features"].items():
        if name.startswith("observation.images."):
            doc = MAIN_FEATURES["observation.images.<camera>"]
        else:
            doc = MAIN_FEATURES.get(name) or _DOCS.get(name) or "LeRobot bookkeeping"
        names = ", ".join(ft["names"]) if isinstance(ft.get("names"), list) else "-"
        features.append(
            {"name": name, "dtype": ft["dtype"], "shape": tuple(ft["shape"]), "names": names, "doc": doc}
        )
    front = info["features"]["observation.images.front"]
    return {
        "pretty_name": f"CornRowTurn demonstrations ({repo_id})",
        "tags": TAGS,
        "size_category": _size_category(info["total_frames"]),
        "info": info,
        "raw_total": len(raw),
        "tasks": Counter(r["task_string"] for r in rows).most_common(),
        "sources": sources,
        "initial_conditions": sorted(Counter(r["initial_condition"] for r in raw).items()),
        "terminations": sorted(Counter(r["outcome"]["termination"] for r in raw).items()),
        "split_episodes": sum(1 for r in raw if r["part"][1] > 1),
        "presets": presets,
        "robot_type": info.get("robot_type"),
        "robot": {
            "wheel_radius": env.WHEEL_RADIUS,
            "track": env.TRACK,
            "v_max": env.V_MAX,
            "omega_max": env.OMEGA_MAX,
        },
        "cameras": list(CAMERAS),
        "image_shape": front["shape"],
        "hfov": ", ".join(sorted({f"{r['camera_hfov_deg']:g}" for r in raw if r.get("camera_hfov_deg")}))
        or "-",
        "vcodec": (front.get("info") or {}).get("video.codec", "-"),
        "features": features,
        "commands": list(dict.fromkeys(r["converted_by"] for r in rows)),
    }


def render_card(root: Path, repo_id: str) -> str:
    """The card text for the dataset at ``root``."""
    template = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return template.from_string(TEMPLATE.read_text()).render(**card_context(Path(root), repo_id))


def write_card(root: Path, repo_id: str) -> Path:
    """Write the card as ``README.md`` at ``root`` and return its path."""
    path = Path(root) / "README.md"
    path.write_text(render_card(root, repo_id))
    return path
