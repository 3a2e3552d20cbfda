"""How much of the robot's lateral offset in its start lane, and of its distance to the lane's end, the
lidar's state features tell, clean and realistic.

Drives ``in_row`` starts of seeded fields along the start row with a slow weave (so the offset varies), and
at every step casts the realistic scan and the clean one from the same pose. Each scan is reduced by the
state's lidar features (each sector's nearest return, ``lidar``, its median, ``lidar_median``, and the
bird's-eye grid, ``lidar_grid``) and by a low percentile of each sector's beams. A ridge regression from
the reduced scan (clipped at 3) to the true offset, and another to the true distance to the start lane's
end (where its nearer row ends; capped at `ROW_END_CAP`), each fitted on three quarters of the fields, is
scored by R^2 on the other quarter.

    python tools/lidar_information.py [--fields 24]
"""

import argparse
import json

import numpy as np

from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.lidar import BEAMS_PER_SECTOR, LIDAR_SECTORS, Lidar, reduce_scan

FIRST_SEED = 900_000
ROW_END_CAP = 3.0
"""The distance to the lane's end (m) is capped here: the turn needs it near, not far."""
REDUCTIONS = {
    "clean, nearest (lidar)": ("clean", lambda beams: reduce_scan(beams, "lidar")),
    "realistic, nearest (lidar)": ("realistic", lambda beams: reduce_scan(beams, "lidar")),
    "realistic, 25th percentile": (
        "realistic",
        lambda beams: np.percentile(beams.reshape(LIDAR_SECTORS, BEAMS_PER_SECTOR), 25, axis=1),
    ),
    "realistic, median (lidar_median)": ("realistic", lambda beams: reduce_scan(beams, "lidar_median")),
    "clean, grid (lidar_grid)": ("clean", lambda beams: reduce_scan(beams, "lidar_grid")),
    "realistic, grid (lidar_grid)": ("realistic", lambda beams: reduce_scan(beams, "lidar_grid")),
}


def _held_out_r2(x: np.ndarray, y: np.ndarray, test: np.ndarray) -> float:
    x = np.hstack([np.clip(x, 0.0, 3.0), np.ones((len(x), 1))])
    a = x[~test]
    w = np.linalg.solve(a.T @ a + 1e-2 * np.eye(a.shape[1]), a.T @ y[~test])
    residual = y[test] - x[test] @ w
    return float(1 - (residual**2).mean() / y[test].var())


def main(fields: int) -> dict[str, dict[str, float]]:
    reduced: dict[str, list[np.ndarray]] = {name: [] for name in REDUCTIONS}
    offsets, to_end, field_ids = [], [], []
    for k in range(fields):
        env = CornRowTurnEnv(
            cameras="none",
            state_features=("velocity", "lidar"),
            lidar_clutter="realistic",
            initial_condition="in_row",
            init_noise_scale=2.0,
        )
        _, info = env.reset(seed=FIRST_SEED + k)
        world, task = env.world, env.task
        assert world is not None and task is not None and env.data is not None  # set by reset
        model, data = world.model, env.data
        lidars = {"realistic": env.lidar, "clean": Lidar(model, "clean")}
        rng = np.random.default_rng(k)
        for t in range(200):
            if info["phase"] != "start_row":
                break
            beams = {
                level: lidar.measure(model, data, rng) for level, lidar in lidars.items() if lidar is not None
            }
            for name, (level, reduce) in REDUCTIONS.items():
                reduced[name].append(reduce(beams[level]))
            offsets.append(info["pose"][1] - env.field.lane_y[task.start_lane])
            to_end.append(min(env.field.lane_end_x(task.start_lane) - info["pose"][0], ROW_END_CAP))
            field_ids.append(k)
            _, _, terminated, truncated, info = env.step(np.array([0.5, 0.6 * np.sin(t / 6.0 + k)]))
            if terminated or truncated:
                break
        env.close()
    test = np.array(field_ids) % 4 == 0
    targets = {"lateral_offset": np.array(offsets), "distance_to_row_end": np.array(to_end)}
    result = {
        target: {name: round(_held_out_r2(np.array(x), y, test), 2) for name, x in reduced.items()}
        for target, y in targets.items()
    }
    spread = {target: round(float(y.std()), 3) for target, y in targets.items()}
    print(json.dumps({"samples": len(test), "std_m": spread, "held_out_r2": result}))
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--fields", type=int, default=24, help="seeded fields, one start-row drive each")
    main(parser.parse_args().fields)
