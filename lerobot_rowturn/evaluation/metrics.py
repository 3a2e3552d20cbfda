"""Row-skip metrics: per episode from a trajectory, aggregated with breakdowns, as JSON and Markdown.

The same `episode_metrics` runs in `EpisodeMetricsLogger` (the wrapper `CornRowTurnEnvConfig.create_envs`
puts on every env, so stock ``lerobot-eval`` and the eval inside ``lerobot-train`` write it) and in
``rowturn eval``. Phases are recomputed from the poses with the env's own `RowTurnRules`.

Cross-track and heading errors are measured against the lane centre line in the start and target rows,
and in the turn against the paper's reference (`planner.ellipse_path`): straight out of the start lane,
a half-ellipse 0.4 m deep beyond the longest row end between the two lanes, straight into the target
lane. It depends only on the rows' geometry, not on the plants or on the expert being evaluated.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from lerobot_rowturn.constants import CONTROL_HZ
from lerobot_rowturn.experts.planner import ellipse_path
from lerobot_rowturn.sim.field import Field, FieldConfig, Plants
from lerobot_rowturn.sim.require import require
from lerobot_rowturn.sim.task import WRONG_LANE_DEPTH, Phase, RowTurnRules, Task, wrap_angle

if TYPE_CHECKING:
    from lerobot_rowturn.sim.env import CornRowTurnEnv

Z95 = 1.959963984540054
TRACKING_PHASES = ("start_row", "turn", "target_row")
"""The parts of an episode whose tracking errors are reported (the task phases, the turn named short)."""
BREAKDOWNS = ("initial_condition", "direction", "rows_to_skip")


# -- geometry -----------------------------------------------------------------------------------------


def distance_to_path(xy: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point (N, 2) to a polyline (M, 2), and the heading of the nearest segment."""
    a, b = path[:-1], path[1:]
    ab = b - a
    keep = np.linalg.norm(ab, axis=1) > 1e-9
    a, ab = a[keep], ab[keep]
    t = np.einsum("nmk,mk->nm", xy[:, None] - a[None], ab) / np.einsum("mk,mk->m", ab, ab)
    nearest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    d = np.linalg.norm(xy[:, None] - nearest, axis=2)
    j = np.argmin(d, axis=1)
    return d[np.arange(len(xy)), j], np.arctan2(ab[j, 1], ab[j, 0])


def replay_phases(trajectory: np.ndarray, field: Field, task: Task) -> np.ndarray:
    """The rules' phase at every pose; pose 0 is the reset pose."""
    rules = RowTurnRules(field, task, control_dt=1.0 / CONTROL_HZ)  # dt only sizes the stuck window
    rules.reset(*trajectory[0, :2])
    return np.array([Phase.START_ROW] + [rules.update(*p).phase for p in trajectory[1:]], dtype=np.int8)


# -- one episode --------------------------------------------------------------------------------------


def _errors(xte: np.ndarray, heading: np.ndarray) -> dict[str, float | None]:
    if not len(xte):
        return {"xte_mean_m": None, "xte_max_m": None, "heading_err_mean_deg": None}
    return {
        "xte_mean_m": float(np.mean(np.abs(xte))),
        "xte_max_m": float(np.max(np.abs(xte))),
        "heading_err_mean_deg": float(np.rad2deg(np.mean(np.abs(heading)))),
    }


def episode_metrics(
    trajectory: np.ndarray,
    field: Field,
    task: Task,
    info: dict[str, Any],
    *,
    control_dt: float,
    initial_condition: str,
    seed: int | None = None,
) -> dict[str, Any]:
    """Per-episode metrics from the (T, 3) poses, the field, the task and the final step's ``info``.

    ``info`` needs ``is_success``, ``termination``, ``contacts`` and ``plants_hit``; an empty
    ``termination`` means the episode was cut by the time limit.
    """
    traj = np.asarray(trajectory, dtype=np.float64)
    xy, yaw = traj[:, :2], traj[:, 2]
    phases = replay_phases(traj, field, task)
    rules = RowTurnRules(field, task, control_dt)
    success = bool(info["is_success"])
    termination = "success" if success else (info.get("termination") or "time_limit")

    end_lane = rules.lane_at(*xy[-1])
    left_start = bool(np.any(phases != Phase.START_ROW))
    rows_skipped = task.turn_sign * (end_lane - task.start_lane) - 1 if end_lane >= 0 and left_start else None
    deep = [rules.lane_at(x, y, WRONG_LANE_DEPTH) for x, y in xy[phases != Phase.START_ROW]]
    wrong_lane = not success and any(lane not in (-1, task.target_lane) for lane in deep)

    in_start, in_turn, in_target = (phases == p for p in Phase)
    path = ellipse_path(field, task, float(traj[0, 0])).xy
    turn_xte, turn_path_heading = distance_to_path(xy[in_turn], path) if in_turn.any() else ([], 0.0)
    segments = {
        "start_row": _errors(xy[in_start, 1] - field.lane_y[task.start_lane], wrap_angle(yaw[in_start])),
        "turn": _errors(np.asarray(turn_xte), wrap_angle(yaw[in_turn] - turn_path_heading)),
        "target_row": _errors(
            xy[in_target, 1] - field.lane_y[task.target_lane], wrap_angle(yaw[in_target] - np.pi)
        ),
    }
    out: dict[str, Any] = {
        "seed": seed,
        "start_lane": task.start_lane,
        "target_lane": task.target_lane,
        "direction": task.direction,
        "rows_to_skip": task.rows_to_skip,
        "initial_condition": initial_condition,
        "success": success,
        "termination": termination,
        "steps": len(traj) - 1,
        "duration_s": (len(traj) - 1) * control_dt,
        "end_lane": int(end_lane),
        "rows_skipped": rows_skipped,
        "wrong_lane": wrong_lane,
        "stuck": termination == "stuck",
        "out_of_field": termination == "out_of_field",
        "time_limit": termination == "time_limit",
        "contacts": int(info["contacts"]),
        "plants_hit": int(info["plants_hit"]),
        "turn_time_s": float(in_turn.sum() * control_dt) if left_start else None,
        "headland_depth_used_m": max(0.0, float(xy[:, 0].max()) - field.lane_end_x(task.start_lane)),
        "path_length_m": float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()),
    }
    for name, errors in segments.items():
        out.update({f"{name}_{k}": v for k, v in errors.items()})
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


# -- aggregation --------------------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval for a binomial proportion (95% by default); None when ``n == 0``."""
    if n == 0:
        return None
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4))


def difference_interval(k1: int, n1: int, k2: int, n2: int, z: float = Z95) -> tuple[float, float]:
    """Interval (95% by default) for the difference of two independent proportions ``k2/n2 - k1/n1``:
    Newcombe's hybrid score interval, built from the two Wilson intervals (Newcombe 1998, method 10)."""
    if n1 == 0 or n2 == 0:
        raise ValueError("both proportions need at least one trial")
    (l1, u1), (l2, u2) = wilson_interval(k1, n1, z), wilson_interval(k2, n2, z)  # type: ignore[misc]
    p1, p2 = k1 / n1, k2 / n2
    lower = p2 - p1 - math.sqrt((p2 - l2) ** 2 + (u1 - p1) ** 2)
    upper = p2 - p1 + math.sqrt((u2 - p2) ** 2 + (p1 - l1) ** 2)
    return (round(max(-1.0, lower), 4), round(min(1.0, upper), 4))


def _mean(values: Iterable[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return round(float(np.mean(v)), 4) if v else None


MEANS = (
    "contacts",
    "plants_hit",
    "turn_time_s",
    "headland_depth_used_m",
    "path_length_m",
    *(f"{s}_{k}" for s in TRACKING_PHASES for k in ("xte_mean_m", "xte_max_m", "heading_err_mean_deg")),
)


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rates, the success rate's Wilson 95% interval, rows-skipped and termination counts, per-episode means.

    Means skip episodes where a value is undefined (e.g. no target-row error before reaching it).
    """
    n = len(episodes)
    k = sum(bool(e["success"]) for e in episodes)
    hist: dict[str, int] = {}
    for e in episodes:
        key = "none" if e["rows_skipped"] is None else str(e["rows_skipped"])
        hist[key] = hist.get(key, 0) + 1
    out: dict[str, Any] = {
        "episodes": n,
        "successes": k,
        "success_rate": round(k / n, 4) if n else None,
        "success_ci95": wilson_interval(k, n),
    }
    for flag in ("wrong_lane", "stuck", "out_of_field", "time_limit"):
        out[f"{flag}_rate"] = round(sum(bool(e[flag]) for e in episodes) / n, 4) if n else None
    out["rows_skipped_hist"] = dict(sorted(hist.items()))
    out["terminations"] = dict(sorted(Counter(e["termination"] for e in episodes).items()))
    out.update({f"{m}_mean": _mean(e.get(m) for e in episodes) for m in MEANS})
    return out


def aggregate(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Overall summary plus one summary per initial condition, direction and rows to skip."""
    by: dict[str, dict[str, Any]] = {}
    for key in BREAKDOWNS:
        groups: dict[str, list[dict[str, Any]]] = {}
        for e in episodes:
            groups.setdefault(str(e[key]), []).append(e)
        by[key] = {g: summarize(groups[g]) for g in sorted(groups)}
    return {"overall": summarize(episodes), "by": by}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _num(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _row(label: str, s: dict[str, Any]) -> str:
    ci = s["success_ci95"]
    success = _pct(s["success_rate"]) + (f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]" if ci else "")
    hist = ", ".join(f"{k}: {v}" for k, v in s["rows_skipped_hist"].items())
    cells = [
        label,
        str(s["episodes"]),
        success,
        _pct(s["wrong_lane_rate"]),
        _pct(s["stuck_rate"]),
        _pct(s["out_of_field_rate"]),
        _pct(s["time_limit_rate"]),
        hist,
        _num(s["contacts_mean"]),
        _num(s["plants_hit_mean"]),
        _num(s["turn_time_s_mean"], 1),
        _num(s["headland_depth_used_m_mean"]),
        _num(s["path_length_m_mean"]),
        *(_num(s[f"{seg}_xte_mean_m_mean"], 3) for seg in TRACKING_PHASES),
        *(_num(s[f"{seg}_heading_err_mean_deg_mean"], 1) for seg in TRACKING_PHASES),
    ]
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| group | n | success [95% CI] | wrong lane | stuck | out of field | time limit | rows skipped "
    "| contacts/ep | plants hit/ep | turn time (s) | headland depth (m) | path (m) "
    "| XTE start (m) | XTE turn (m) | XTE target (m) | heading err start (deg) | heading err turn (deg) "
    "| heading err target (deg) |"
)


def markdown_table(metrics: dict[str, Any], title: str = "Row-turn evaluation") -> str:
    """The aggregate as one Markdown table: the overall row, then one row per breakdown group."""
    lines = [f"## {title}", "", HEADER, "|" + "---|" * HEADER.count(" | ") + "---|"]
    lines.append(_row("**all**", metrics["overall"]))
    for key, groups in metrics["by"].items():
        lines += [_row(f"{key} = {g}", s) for g, s in groups.items()]
    lines += [
        "",
        "Rows skipped counts episodes by the lane they ended in, in the task's direction "
        "(-1: back in the start lane, none: in no lane). XTE: mean absolute cross-track error; "
        "the turn's is measured against the paper's half-ellipse reference"
        " (`lerobot_rowturn.experts.planner`).",
    ]
    return "\n".join(lines) + "\n"


# -- JSON lines and the env wrapper ---------------------------------------------------------------------


def field_record(field: Field) -> dict[str, Any]:
    """What `field_from_record` needs to rebuild a field's geometry (no plants): the summary plus x's."""
    return {**field.summary(), "headland_x": field.headland_x, "far_x": round(field.far_x, 4)}


def field_from_record(record: dict[str, Any], row_length: float | None = None) -> Field:
    """Rebuild a plant-less `Field` from `field_record` or a raw episode's ``meta["field"]`` summary.

    A summary lacks ``headland_x``; pass the field's ``row_length`` (``meta["field_params"]``) for it.
    """
    headland_x = float(record.get("headland_x", row_length if row_length is not None else 0.0))
    far_x = float(record.get("far_x", headland_x + record["headland_depth"]))
    config = replace(
        FieldConfig(), num_rows=int(record["num_rows"]), row_spacing=float(record["row_spacing"])
    )
    empty = np.empty((0,))
    return Field(
        config=config,
        row_y=np.arange(config.num_rows) * config.row_spacing,
        row_end_x=np.asarray(record["row_end_x"], dtype=np.float64),
        cross_row_x=np.asarray(record["cross_row_x"], dtype=np.float64),
        headland_x=headland_x,
        far_x=far_x,
        variety=str(record.get("variety", "")),
        plants=Plants(np.empty((0, 2)), empty, empty, empty, np.empty((0,), np.int32)),
    )


def append_jsonl(path: str | os.PathLike, record: dict[str, Any]) -> None:
    """Append one JSON line under an exclusive lock (vector-env workers share the file)."""
    line = json.dumps(record, sort_keys=True) + "\n"
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        f.write(line)
        f.flush()
        fcntl.flock(f, fcntl.LOCK_UN)


def read_jsonl(
    path: str | os.PathLike,
    *,
    start_seed: int | None = None,
    n_episodes: int | None = None,
    run_id: str | None = "last",
) -> list[dict[str, Any]]:
    """Episodes from a metrics JSONL, sorted by seed.

    ``run_id="last"`` keeps the last run only (each `create_envs` call is one run: one ``lerobot-eval``
    or one in-training eval); None keeps all. With ``start_seed`` and ``n_episodes``, episodes with
    ``seed >= start_seed + n_episodes`` (the discarded tail of lerobot-eval's last batch) are dropped.
    """
    records = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    if run_id == "last" and records:
        run_id = records[-1].get("run_id")
    if run_id is not None:
        records = [r for r in records if r.get("run_id") == run_id]
    if start_seed is not None and n_episodes is not None:
        records = [r for r in records if r["seed"] is None or r["seed"] < start_seed + n_episodes]
    return sorted(records, key=lambda r: (r["seed"] is None, r["seed"] or 0))


class EpisodeMetricsLogger(gym.Wrapper):
    """Appends one JSON line per finished episode to ``path``: `episode_metrics`, the poses and the field.

    With ``path=None`` nothing is written.
    """

    def __init__(self, env: gym.Env, path: str | os.PathLike | None, run_id: str = "") -> None:
        super().__init__(env)
        self.path, self.run_id = path, run_id
        self._seed: int | None = None
        self._open = False
        self.last_record: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._seed, self._open = seed, True
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and self._open:
            self.finish(info)
        return obs, reward, terminated, truncated, info

    def finish(self, info: dict[str, Any]) -> dict[str, Any]:
        """Close the episode (called on termination, or by a caller that stops early) and log it."""
        env = cast("CornRowTurnEnv", self.env.unwrapped)  # the wrapper is put on CornRowTurnEnv only
        record = episode_metrics(
            env.trajectory,
            env.field,
            require(env.task, "env.task"),
            info,
            control_dt=env.control_dt,
            initial_condition=env.initial_condition,
            seed=self._seed,
        )
        record = {
            **record,
            "run_id": self.run_id,
            "field_preset": env.preset,
            "field": field_record(env.field),
            "trajectory": np.round(env.trajectory, 3).tolist(),
        }
        self._open, self.last_record = False, record
        if self.path is not None:
            append_jsonl(self.path, record)
        return record
