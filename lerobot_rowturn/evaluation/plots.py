"""Bird's-eye views of turns, after the paper's Figure 2: demonstrations and rollouts side by side.

Rows of corn are green lines (travel rows from ``x = 0`` to their ends, cross rows across the headland),
the target lane is shaded, each trajectory has its own colour with a dot at its start and a cross at its
end (dashed when the episode failed). One panel per task (direction, rows skipped) and source; every
field differs, so a panel draws the field of its first episode and shifts the other trajectories
sideways by whole lanes so that they all start in that episode's start lane.

Also ``rowturn recipe``'s learning curve (`learning_curve_figure`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402

from lerobot_rowturn.data.episodes import list_episodes, read_steps  # noqa: E402
from lerobot_rowturn.data.schema import episode_rows  # noqa: E402
from lerobot_rowturn.evaluation.metrics import field_from_record  # noqa: E402
from lerobot_rowturn.sim.field import Field  # noqa: E402
from lerobot_rowturn.sim.task import Task  # noqa: E402

ROW_COLOUR = "#2e8b2e"
TARGET_COLOUR = "#ffd23f"


@dataclass(frozen=True)
class Track:
    """One trajectory to draw: (T, >=2) poses, its field and task, and whether it succeeded."""

    xy: np.ndarray
    field: Field
    task: Task
    success: bool | None = None


def _task(d: dict) -> Task:
    return Task(int(d["start_lane"]), str(d["direction"]), int(d["rows_to_skip"]))


def tracks_from_records(records: Sequence[dict]) -> list[Track]:
    """Tracks from metrics JSON lines (`metrics.EpisodeMetricsLogger`)."""
    return [
        Track(np.asarray(r["trajectory"])[:, :2], field_from_record(r["field"]), _task(r), bool(r["success"]))
        for r in records
    ]


def tracks_from_raw(root: str | Path) -> list[Track]:
    """Tracks from a folder of raw episodes (``meta.json`` and the ``pose`` of ``steps.npz``)."""
    tracks = []
    for path in list_episodes(Path(root)):
        meta, steps = read_steps(path, "pose")
        if meta["field"] is None:  # a real robot's episode: no field, no pose
            continue
        pose = steps["pose"]
        field = field_from_record(meta["field"], row_length=meta["field_params"]["row_length"])
        tracks.append(Track(pose[:, :2], field, _task(meta["task"]), bool(meta["outcome"]["success"])))
    return tracks


def tracks_from_dataset(root: str | Path) -> list[Track]:
    """Tracks from a converted LeRobotDataset: ``info.pose`` frames and the episodes' rows
    (`schema.episode_rows`, so also of a dataset edited with ``lerobot-edit-dataset``)."""
    import pyarrow.parquet as pq

    root = Path(root)
    rows = episode_rows(root)
    tables = [
        pq.read_table(p, columns=["episode_index", "info.pose"])
        for p in sorted(root.glob("data/*/*.parquet"))
    ]
    index = np.concatenate([t.column("episode_index").to_numpy() for t in tables])
    pose = np.concatenate([np.stack(t.column("info.pose").to_numpy(zero_copy_only=False)) for t in tables])
    tracks = []
    for row in rows:
        if row["field"] is None:  # a real robot's episode: no field, no pose
            continue
        field = field_from_record(row["field"], row_length=row["field_params"]["row_length"])
        xy = pose[index == row["episode_index"], :2]
        tracks.append(Track(xy, field, _task(row["task"]), bool(row["outcome"]["success"])))
    return tracks


def load_demonstrations(path: str | Path) -> list[Track]:
    """Tracks from either a LeRobotDataset root (has ``meta/info.json``) or a raw episode folder."""
    path = Path(path)
    return tracks_from_dataset(path) if (path / "meta/info.json").is_file() else tracks_from_raw(path)


def draw_field(ax: Axes, field: Field, task: Task) -> None:
    """Rows as green lines and the target lane shaded."""
    lane = task.target_lane
    x = [0.0, field.lane_end_x(lane)]
    ax.fill_between(x, field.row_y[lane], field.row_y[lane + 1], color=TARGET_COLOUR, alpha=0.35, lw=0)
    for y, x_end in zip(field.row_y, field.row_end_x, strict=True):
        ax.plot([0.0, x_end], [y, y], color=ROW_COLOUR, lw=2, solid_capstyle="butt")
    y0, y1 = field.row_y[0] - field.config.row_spacing, field.row_y[-1] + field.config.row_spacing
    for x in field.cross_row_x:
        ax.plot([x, x], [y0, y1], color=ROW_COLOUR, lw=2, solid_capstyle="butt")


def draw_tracks(ax: Axes, tracks: Sequence[Track], title: str) -> None:
    """A panel: the first track's field and every track shifted into its start lane."""
    ref = tracks[0]
    draw_field(ax, ref.field, ref.task)
    spacing = ref.field.config.row_spacing
    cmap = plt.get_cmap("tab10" if len(tracks) <= 10 else "turbo")
    colours = (
        [cmap(i) for i in range(len(tracks))] if len(tracks) <= 10 else cmap(np.linspace(0, 1, len(tracks)))
    )
    xs = []
    for track, colour in zip(tracks, colours, strict=False):
        xy = track.xy + [0.0, (ref.task.start_lane - track.task.start_lane) * spacing]
        style = "--" if track.success is False else "-"
        ax.plot(xy[:, 0], xy[:, 1], style, color=colour, lw=1.3)
        ax.plot(*xy[0], "o", color=colour, ms=5)
        ax.plot(*xy[-1], "x", color=colour, ms=7, mew=2)
        xs.append(xy[:, 0])
    x = np.concatenate(xs)
    far = ref.field.cross_row_x[0] if len(ref.field.cross_row_x) else ref.field.far_x
    ax.set_xlim(min(x.min(), ref.field.row_end_x.min()) - 0.5, max(x.max(), far) + 0.4)
    ax.set_ylim(ref.field.row_y[0] - 0.5 * spacing, ref.field.row_y[-1] + 0.5 * spacing)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    n_ok = sum(t.success is True for t in tracks)
    ax.set_title(f"{title}: {n_ok}/{len(tracks)} succeeded", fontsize=10)


def birdseye_figure(panels: Mapping[str, Sequence[Track]], path: str | Path, max_tracks: int = 20) -> Path:
    """One column per source (e.g. ``{"demonstrations": ..., "evaluation": ...}``), one row per task.

    Draws at most ``max_tracks`` trajectories per panel and writes a PNG to ``path``.
    """
    panels = {name: list(tracks) for name, tracks in panels.items() if tracks}
    if not panels:
        raise ValueError("nothing to plot: no trajectories")
    tasks = sorted({(t.task.direction, t.task.rows_to_skip) for ts in panels.values() for t in ts})
    fig, axes = plt.subplots(
        len(tasks), len(panels), figsize=(6.5 * len(panels), 4.2 * len(tasks)), squeeze=False
    )
    for j, (name, tracks) in enumerate(panels.items()):
        for i, (direction, skip) in enumerate(tasks):
            ax = axes[i, j]
            group = [t for t in tracks if (t.task.direction, t.task.rows_to_skip) == (direction, skip)]
            if not group:
                ax.set_axis_off()
                continue
            draw_tracks(ax, group[:max_tracks], f"{name}, turn {direction}, skip {skip}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def learning_curve_figure(curve: list[dict[str, Any]], final: dict[str, Any], path: Path) -> Path:
    """Success (95% Wilson interval) against training steps, overall and per task where the curve has
    several (``by_task``), else per initial condition (``by``), beside the final policy's per-phase
    cross-track errors against the MPC's (``rowturn recipe``'s figure)."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 2]})
    steps = np.array([c["step"] for c in curve])
    rate = np.array([c["overall"]["success_rate"] for c in curve])
    ci = np.array([c["overall"]["success_ci95"] for c in curve])
    ax.errorbar(steps, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="o-", capsize=4, label="overall")
    breakdown = "by_task" if len(curve[-1].get("by_task", {})) > 1 else "by"
    markers = "s^vDP*"
    for i, group in enumerate(sorted({g for c in curve for g in c[breakdown]})):
        points = [(c["step"], c[breakdown][group]["success_rate"]) for c in curve if group in c[breakdown]]
        ax.plot(*zip(*points, strict=True), f"{markers[i % len(markers)]}--", alpha=0.7, label=group)
    ax.set(xlabel="training steps", ylabel="success rate", ylim=(-0.03, 1.03), title="held-out success")
    ax.grid(alpha=0.3)
    ax.legend()
    phases = ("start_row", "turn", "target_row")
    x = np.arange(len(phases))
    for offset, (who, metrics) in zip((-0.2, 0.2), final.items(), strict=True):
        values = [metrics.get(f"{p}_xte_mean_m_mean") or 0.0 for p in phases]
        bx.bar(x + offset, values, 0.4, label=who)
    bx.set_xticks(x, phases)
    bx.set(ylabel="mean |cross-track error| (m)", title="per-phase error, final policy vs MPC")
    bx.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
