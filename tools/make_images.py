"""Writes the docs' pictures into docs/: ``camera_views`` (the README's: the three camera views and a
bird's-eye view, in three fields), ``corn_lod`` (full-detail corn against the distance level of detail,
the same seeds and poses, with the pixel differences; prints the difference figures over a dozen fields)
``env_speed`` (the cameras now against an earlier version's, whose views ``frames`` saved), ``lidar``
(docs/lidar.md: the clean and the realistic lidar from the same poses) and ``lidar_grid`` (the state's
bird's-eye grid of those scans).

    python tools/make_images.py [camera_views] [corn_lod] [lidar] [lidar_grid]
    PYTHONPATH=EARLIER_CHECKOUT python tools/make_images.py frames before.npz
    python tools/make_images.py env_speed before.npz
"""

import json
import sys
from pathlib import Path

import cv2
import mujoco
import numpy as np

from lerobot_rowturn.constants import VIEW_ORDER
from lerobot_rowturn.sim.env import CornRowTurnEnv

OUT = Path(__file__).resolve().parent.parent / "docs"  # the pictures live beside the pages that show them


def camera_views() -> None:
    rows = []
    for preset, seed, init in (("default", 3, "row_end"), ("default", 8, "in_row"), ("paper", 5, "row_end")):
        env = CornRowTurnEnv(
            preset, image_height=192, image_width=256, camera_noise=False, render_mode="rgb_array"
        )
        obs, _ = env.reset(seed=seed, options={"initial_condition": init})
        cams = [obs["pixels"][c] for c in VIEW_ORDER]
        view = np.concatenate([*cams, env.birdseye(192)], axis=1)
        label = f"{preset} preset, {env.task_description}, {init}: left | front | right | bird's-eye"
        cv2.putText(view, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(view)
        env.close()
    cv2.imwrite(str(OUT / "camera_views.png"), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))


def _views(obs: dict) -> np.ndarray:
    return np.concatenate([obs["pixels"][c] for c in VIEW_ORDER], axis=1)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    cv2.putText(img, text, (6, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _drive(env: CornRowTurnEnv, seed: int, steps: int) -> tuple[np.ndarray, float]:
    """The views of ``steps`` fixed commands (0.45 m/s and a slow sine of yaw rate; ``row_end`` on odd
    seeds) from the reset of ``seed``: (steps + 1, H, 3 W, 3) int16, and the corn triangles drawn a step."""
    commands = np.column_stack([np.full(steps, 0.45), 0.6 * np.sin(np.arange(steps) / 12)])
    obs, _ = env.reset(seed=seed, options={"initial_condition": "row_end" if seed % 2 else "in_row"})
    frames, drawn = [_views(obs)], []
    for command in commands:
        obs, *_ = env.step(command)
        frames.append(_views(obs))
        corn = getattr(env.world, "corn", None)  # `frames` also runs on versions before `world.CornPieces`
        drawn.append(corn.triangles(env.world.model) if corn else env.world.model.mesh_facenum.sum())
    return np.stack(frames).astype(np.int16), float(np.mean(drawn))


def corn_lod(distances: tuple[float, ...] = (4.0, 3.0, 2.0, 1.5), fields: int = 12, steps: int = 60) -> dict:
    """Full-detail corn against `world.CornPieces`' level of detail at each of ``distances``, on the same
    seeds and commands (the detail changes no physics, so all envs drive the same path); camera noise off
    so that only the corn differs. The picture shows the first three fields at the third distance."""
    full = CornRowTurnEnv(camera_noise=False)
    lods = {d: CornRowTurnEnv(camera_noise=False, corn_lod_distance=d) for d in distances}
    diffs: dict[float, list[np.ndarray]] = {d: [] for d in distances}
    triangles: dict[float, list[float]] = {d: [] for d in distances}
    rows = []
    for seed in range(fields):
        reference, all_triangles = _drive(full, seed, steps)
        for d, env in lods.items():
            frames, drawn = _drive(env, seed, steps)
            diffs[d].append(np.abs(frames - reference))
            triangles[d].append(drawn / all_triangles)
            if d == distances[2] and seed < 3:
                k = [0, steps // 2, steps][seed]
                diff = np.clip(4 * diffs[d][-1][k], 0, 255).astype(np.uint8)
                row = [
                    _label(reference[k].astype(np.uint8), f"seed {seed}, step {k}: full detail"),
                    _label(frames[k].astype(np.uint8), f"level of detail beyond {d:g} m"),
                    _label(diff, "|difference| x 4"),
                ]
                rows.append(np.concatenate(row, axis=1))
    for env in (full, *lods.values()):
        env.close()
    figures = {}
    for d in distances:
        diff = np.stack(diffs[d])
        mse = float(np.mean(diff.astype(np.float64) ** 2))
        figures[f"{d:g} m"] = {
            "triangles_drawn_share": round(float(np.mean(triangles[d])), 3),
            "mean_abs_difference": round(float(diff.mean()), 3),
            "pixels_differing_by_more_than_8_pct": round(100 * float((diff.max(-1) > 8).mean()), 3),
            "pixels_differing_by_more_than_32_pct": round(100 * float((diff.max(-1) > 32).mean()), 3),
            "psnr_db": round(10 * np.log10(255**2 / mse), 1),
        }
    picture = np.concatenate(rows, axis=0)
    picture = cv2.resize(picture, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(OUT / "corn_lod.png"), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    print(json.dumps({"fields": fields, "frames_per_field": steps + 1, **figures}))
    return figures


def frames(path: str, fields: int = 12, steps: int = 60) -> None:
    """Save the views of `_drive` on ``fields`` seeds (camera noise off) to ``path`` (.npz), for
    `env_speed` to compare with: run it on an earlier checkout to keep that version's images."""
    env = CornRowTurnEnv(camera_noise=False)
    np.savez_compressed(path, frames=np.stack([_drive(env, seed, steps)[0] for seed in range(fields)]))
    env.close()


def env_speed(before: str, fields: int = 12, steps: int = 60) -> dict:
    """The cameras with the frustum culling on against off (the same seeds and commands), and against an
    earlier version's `frames` in ``before``; the picture shows the earlier version, this one and their
    difference on the first three fields."""
    earlier = np.load(before)["frames"].astype(np.int16)
    culled, unculled = (
        CornRowTurnEnv(camera_noise=False),
        CornRowTurnEnv(camera_noise=False, frustum_culling=False),
    )
    now = np.stack([_drive(culled, seed, steps)[0] for seed in range(fields)])
    without = np.stack([_drive(unculled, seed, steps)[0] for seed in range(fields)])
    culled.close()
    unculled.close()
    rows = []
    for seed in range(3):
        k = [0, steps // 2, steps][seed]
        diff = np.clip(4 * np.abs(now[seed, k] - earlier[seed, k]), 0, 255).astype(np.uint8)
        row = [
            _label(earlier[seed, k].astype(np.uint8), f"seed {seed}, step {k}: before"),
            _label(now[seed, k].astype(np.uint8), "now (culled pieces)"),
            _label(diff, "|difference| x 4"),
        ]
        rows.append(np.concatenate(row, axis=1))
    picture = cv2.resize(np.concatenate(rows, axis=0), None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(OUT / "env_speed.png"), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    changed = np.abs(now - earlier).max(-1)
    figures = {
        "frames": int(now.shape[0] * now.shape[1]),
        "culled_vs_unculled_pixels_differing": int((now != without).any(-1).sum()),
        "vs_before_pixels_differing_pct": round(100 * float((changed > 0).mean()), 4),
        "vs_before_pixels_differing_by_more_than_8_pct": round(100 * float((changed > 8).mean()), 4),
        "vs_before_most_pixels_differing_in_a_frame": int((changed > 0).sum(axis=(2, 3)).max()),
        "vs_before_psnr_db": round(
            10 * np.log10(255**2 / float(np.mean((now - earlier).astype(float) ** 2))), 1
        ),
    }
    print(json.dumps(figures))
    return figures


def _lidar_poses(seed: int) -> tuple[CornRowTurnEnv, dict[str, tuple[float, float, float]]]:
    """A field with the realistic lidar and four poses in and beyond its lane 2: row start, mid row, row
    end, headland."""
    env = CornRowTurnEnv(state_features=("lidar",), cameras="none", lidar_clutter="realistic")
    env.reset(seed=seed, options={"initial_condition": "in_row", "start_lane": 2})
    f, lane = env.field, env.task.start_lane
    y, end = float(f.lane_y[lane]), f.lane_end_x(lane)
    turn = 1.0 if env.task.direction == "left" else -1.0
    return env, {
        "row start": (0.4, y, 0.0),
        "mid row": (end / 2, y, 0.0),
        "row end": (end - 0.3, y, 0.0),
        "headland": (end + 0.5, y + 0.2 * turn, turn * np.pi / 2),
    }


def lidar_grid(seed: int = 3) -> None:
    """The state feature ``lidar_grid`` of the clean and the realistic scan from `lidar`'s four poses: each
    cell's log(1 + degrees of scan returning), ahead up, left to the left, the robot at the white mark."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lerobot_rowturn.constants import LIDAR_GRID_SHAPE, LIDAR_GRID_X, LIDAR_GRID_Y
    from lerobot_rowturn.sim import lidar as lidar_module

    env, poses = _lidar_poses(seed)
    scans = {"clean": lidar_module.Lidar(env.world.model, "clean"), "realistic": env.lidar}
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(2, len(poses), figsize=(3.2 * len(poses), 7.4))
    extent = (LIDAR_GRID_Y[-1], LIDAR_GRID_Y[0], LIDAR_GRID_X[0], LIDAR_GRID_X[-1])  # left on the left
    for col, (name, pose) in enumerate(poses.items()):
        env._place_robot(*pose)
        for row, (level, scanner) in enumerate(scans.items()):
            beams = scanner.measure(env.world.model, env.data, rng)
            grid = lidar_module.reduce_scan(beams, "lidar_grid").reshape(LIDAR_GRID_SHAPE)
            ax = axes[row, col]
            image = ax.imshow(grid[::-1, ::-1], extent=extent, cmap="viridis", vmin=0, vmax=4)
            ax.plot(0, 0, marker="^", color="white", markersize=9)
            ax.set_title(f"{name}: {level}", fontsize=11)
            ax.set_xlabel("left (m)", fontsize=9)
            ax.set_ylabel("ahead (m)", fontsize=9)
            ax.tick_params(labelsize=8)
    fig.colorbar(image, ax=axes, shrink=0.6, label="log(1 + degrees of scan returning in the cell)")
    fig.suptitle(
        f"seed {seed}: the lidar_grid state feature, clean vs realistic lidar, same poses", fontsize=12
    )
    fig.savefig(OUT / "lidar_grid.png", dpi=80)
    plt.close(fig)
    env.close()


def lidar(seed: int = 3) -> None:
    """The clean and the realistic scan (`sim.lidar.LIDAR_CLUTTER`) from the same four poses of one field
    (row start, mid row, row end, headland): each beam's return on a bird's-eye map of the stalks and
    weeds, coloured by what gave it, and the 18 sectors the state holds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lerobot_rowturn.constants import LIDAR_FOV_DEG, LIDAR_RANGE, LIDAR_SECTORS
    from lerobot_rowturn.sim import lidar as lidar_module

    env, poses = _lidar_poses(seed)
    f, lane = env.field, env.task.start_lane
    clean = lidar_module.Lidar(env.world.model, "clean")
    colours = {
        lidar_module.STALK_OR_GROUND: ("tab:blue", "stalk / ground"),
        lidar_module.LEAF: ("limegreen", "leaf"),
        lidar_module.WEED: ("saddlebrown", "weed"),
        lidar_module.SPURIOUS: ("magenta", "spurious"),
        lidar_module.DROPPED: ("red", "dropped"),
    }
    half = np.deg2rad(LIDAR_FOV_DEG) / 2
    edges = np.rad2deg(np.linspace(-half, half, LIDAR_SECTORS + 1))
    fig, axes = plt.subplots(len(poses), 3, figsize=(15, 4.2 * len(poses)), width_ratios=[1, 1, 1.3])
    rng = np.random.default_rng(seed)
    for row, (name, pose) in zip(axes, poses.items(), strict=True):
        env._place_robot(*pose)
        model, data = env.world.model, env.data
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, lidar_module.SITE)
        origin = data.site_xpos[site][:2]
        dirs = (clean._local @ data.site_xmat[site].reshape(3, 3).T)[:, :2]
        scans = {"clean": clean, "realistic": env.lidar}
        sectors = {}
        for ax, (level, lidar) in zip(row[:2], scans.items(), strict=True):
            ranges = lidar.measure(model, data, rng)
            sectors[level] = ranges.reshape(LIDAR_SECTORS, -1).min(axis=1)
            px, py = env.data.qpos[0], env.data.qpos[1]
            near = np.linalg.norm(f.plants.xy - [px, py], axis=1) < 3.2
            ax.scatter(*f.plants.xy[near].T, s=12, c="0.15", marker="o", zorder=2, label="plant")
            if level == "realistic" and len(lidar.weeds):
                w = lidar.weeds[np.linalg.norm(lidar.weeds[:, :2] - [px, py], axis=1) < 3.2]
                ax.scatter(*w[:, :2].T, s=40, c="none", edgecolors="saddlebrown", marker="o", zorder=2)
            tips = origin + dirs * ranges[:, None]
            for source, (colour, label) in colours.items():
                m = (lidar.sources == source) & (ranges < LIDAR_RANGE)
                if source == lidar_module.DROPPED:
                    m = lidar.sources == source
                    tips_m = origin + dirs[m] * 0.5
                    for t in tips_m:
                        ax.plot([origin[0], t[0]], [origin[1], t[1]], c=colour, lw=0.6, alpha=0.7)
                    ax.plot([], [], c=colour, lw=0.8, label=label + " (no return)")
                    continue
                ax.scatter(*tips[m].T, s=7, c=colour, zorder=3, label=label)
                for t in tips[m][::3]:
                    ax.plot([origin[0], t[0]], [origin[1], t[1]], c=colour, lw=0.25, alpha=0.35, zorder=1)
            ax.add_patch(
                matplotlib.patches.Rectangle(
                    (px - 0.26, py - 0.11),
                    0.52,
                    0.22,
                    angle=np.rad2deg(pose[2]),
                    rotation_point=(px, py),
                    color="0.3",
                    zorder=4,
                )
            )
            ax.set_xlim(px - 3, px + 3)
            ax.set_ylim(py - 2.2, py + 2.2)
            ax.set_aspect("equal")
            ax.set_title(f"{name}: {level}", fontsize=11)
            ax.tick_params(labelsize=8)
            if name == "row start":
                ax.legend(fontsize=7, loc="lower left", ncol=2, framealpha=0.9)
        ax = row[2]
        centres = (edges[:-1] + edges[1:]) / 2
        ax.bar(centres - 3.5, sectors["clean"], width=7, color="tab:blue", label="clean")
        ax.bar(centres + 3.5, sectors["realistic"], width=7, color="darkorange", label="realistic")
        ax.set_ylim(0, LIDAR_RANGE + 0.3)
        ax.set_xticks(edges[::3])
        ax.set_xlabel("beam angle (deg, right -135 .. left +135)", fontsize=9)
        ax.set_ylabel("sector's nearest return (m)", fontsize=9)
        ax.set_title(f"{name}: the {LIDAR_SECTORS} sectors of the state", fontsize=11)
        ax.tick_params(labelsize=8)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"seed {seed}: {f.variety} corn, mean height {f.plants.height.mean():.2f} m, lane {lane}, "
        f"{len(env.lidar.weeds)} weeds in the field (brown rings); clean vs realistic lidar, same poses",
        fontsize=12,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    fig.savefig(OUT / "lidar.png", dpi=80)
    plt.close(fig)
    env.close()


if __name__ == "__main__":
    names = sys.argv[1:] or ["camera_views", "corn_lod"]
    if names[0] in ("frames", "env_speed"):  # these take a file: frames OUT.npz, env_speed BEFORE.npz
        {"frames": frames, "env_speed": env_speed}[names[0]](names[1])
    else:
        for name in names:
            pictures = {
                "camera_views": camera_views,
                "corn_lod": corn_lod,
                "lidar": lidar,
                "lidar_grid": lidar_grid,
            }
            pictures[name]()
