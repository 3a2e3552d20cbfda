"""The 2-D lidar: its scan against ray-cylinder geometry done by hand, and the state it gives."""

import mujoco
import numpy as np
import pytest

from lerobot_rowturn.constants import LIDAR_FOV_DEG, LIDAR_RANGE, LIDAR_SECTORS, STATE_FEATURES
from lerobot_rowturn.data.bags import lidar_sectors
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.lidar import BEAMS_PER_SECTOR, LIDAR_BEAMS, LIDAR_NOISE
from lerobot_rowturn.sim.world import STALK_COLLIDER_HEIGHT

STALK_RADIUS = 0.02


def _env(init: str, seed: int) -> CornRowTurnEnv:
    env = CornRowTurnEnv(state_features=("velocity", "lidar"), initial_condition=init, camera_noise=False)
    env.reset(seed=seed)
    return env


def _brute_force_ranges(env: CornRowTurnEnv) -> np.ndarray:
    """Nearest stalk along each beam: a ray against every stalk's vertical cylinder, in numpy."""
    site = mujoco.mj_name2id(env.world.model, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    origin = env.data.site_xpos[site]
    rotation = env.data.site_xmat[site].reshape(3, 3)
    half = np.deg2rad(LIDAR_FOV_DEG) / 2
    angles = np.linspace(-half, half, LIDAR_BEAMS, endpoint=False) + half / LIDAR_BEAMS
    beams = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1) @ rotation.T
    plants = env.field.plants
    tops = np.minimum(STALK_COLLIDER_HEIGHT, 0.8 * plants.height)
    rel = plants.xy - origin[:2]  # (P, 2)
    d = beams[:, :2]  # (B, 2)
    a = np.sum(d**2, 1)[:, None]
    b = -2 * d @ rel.T
    c = np.sum(rel**2, 1)[None, :] - STALK_RADIUS**2
    disc = b**2 - 4 * a * c
    t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    z = origin[2] + t * beams[:, 2:3]
    t = np.where((t > 0) & (z >= 0) & (z <= tops[None, :]), t, np.inf)
    return np.minimum(t.min(axis=1), LIDAR_RANGE)


@pytest.mark.parametrize(("init", "seed"), [("in_row", 3), ("row_end", 11)])
def test_scan_matches_ray_cylinder_intersections(init: str, seed: int) -> None:
    env = _env(init, seed)
    ground = mujoco.mj_name2id(env.world.model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    for _ in range(5):  # also once the robot has moved and pitched on the bumps
        scan = env.lidar.scan(env.world.model, env.data)
        want = _brute_force_ranges(env)
        hit_ground = env.lidar.hit_geoms == ground
        assert (want < LIDAR_RANGE).sum() > LIDAR_BEAMS // 4  # the corn is in view
        np.testing.assert_allclose(scan[~hit_ground], want[~hit_ground], atol=1e-6)
        assert np.all(scan[hit_ground] <= want[hit_ground])
        env.step([0.5, 0.3])


def test_state_is_each_sectors_nearest_noisy_return() -> None:
    env = _env("in_row", 5)
    names = env.state_names
    assert names == ["v", "omega", *STATE_FEATURES["lidar"]] and len(names) == 2 + LIDAR_SECTORS
    errors = []
    for _ in range(20):
        obs, *_ = env.step([0.4, 0.0])
        true = env.lidar.scan(env.world.model, env.data).reshape(LIDAR_SECTORS, BEAMS_PER_SECTOR).min(1)
        sectors = obs["agent_pos"][2:]
        assert np.all((sectors >= 0) & (sectors <= LIDAR_RANGE))
        assert np.all(sectors[true == LIDAR_RANGE] == LIDAR_RANGE)
        errors.append((sectors - true)[true < LIDAR_RANGE])
    errors = np.concatenate(errors)
    # The minimum of 15 noisy returns reads short of the true nearest one, by at most a few sigma.
    assert -4 * LIDAR_NOISE < errors.mean() < 0.5 * LIDAR_NOISE
    assert np.abs(errors).max() < 6 * LIDAR_NOISE


def test_the_scan_tells_the_row_from_the_row_end() -> None:
    """Inside a row a beam 30 deg off the axis meets a row about 0.4 / sin(30 deg) = 0.8 m away; at the
    row's end the headland is open ahead, up to the corn across it."""
    ahead = list(range(LIDAR_SECTORS // 2 - 2, LIDAR_SECTORS // 2 + 2))  # -30..30 deg
    assert LIDAR_FOV_DEG / LIDAR_SECTORS == 15
    for seed in range(3):
        in_row = _env("in_row", seed)._observation()["agent_pos"][2:]
        row_end = _env("row_end", seed)._observation()["agent_pos"][2:]
        assert np.min(in_row[ahead]) < 1.0
        assert np.min(row_end[ahead]) > 1.5


def test_a_real_scans_reduction_matches_the_simulated_one() -> None:
    """`data.bags.lidar_sectors` (a ROS ``LaserScan``) bins beams by angle; the simulator's beams per sector
    must give the same sectors."""
    half = np.deg2rad(LIDAR_FOV_DEG) / 2
    angles = -half + (np.arange(LIDAR_BEAMS) + 0.5) * (2 * half / LIDAR_BEAMS)
    ranges = np.random.default_rng(0).uniform(0.1, 12.0, LIDAR_BEAMS)
    sim = np.minimum(ranges, LIDAR_RANGE).reshape(LIDAR_SECTORS, BEAMS_PER_SECTOR).min(axis=1)
    np.testing.assert_array_equal(lidar_sectors(angles, ranges, np.ones(LIDAR_BEAMS, bool)), sim)
