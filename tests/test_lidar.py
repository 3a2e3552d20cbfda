"""The 2-D lidar: its scan against ray-cylinder geometry done by hand, and the state it gives."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from lerobot_rowturn.constants import (
    LIDAR_FEATURES,
    LIDAR_FOV_DEG,
    LIDAR_GRID_SHAPE,
    LIDAR_RANGE,
    LIDAR_SECTORS,
    STATE_FEATURES,
)
from lerobot_rowturn.data.bags import lidar_features
from lerobot_rowturn.lidar_grid import occupancy_grid
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.lidar import (
    BEAM_ANGLES,
    BEAMS_PER_SECTOR,
    DEFAULT_LIDAR_CLUTTER,
    DROPPED,
    LEAF,
    LIDAR_BEAMS,
    LIDAR_CLUTTER,
    LIDAR_NOISE,
    SPURIOUS,
    Lidar,
    LidarClutter,
    reduce_scan,
)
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
    """`data.bags.lidar_features` (a ROS ``LaserScan``) bins beams by angle; the simulator's beams per sector
    must give the same sectors, and the same grid."""
    angles = BEAM_ANGLES
    ranges = np.random.default_rng(0).uniform(0.1, 12.0, LIDAR_BEAMS)
    valid = np.random.default_rng(1).uniform(size=LIDAR_BEAMS) > 0.2
    valid[: 2 * BEAMS_PER_SECTOR] = False  # the two rightmost sectors return nothing
    ranges[5 * BEAMS_PER_SECTOR : 6 * BEAMS_PER_SECTOR] = 1.0  # some returns inside the grid
    # The simulator's beams: a beam without a return reads LIDAR_RANGE.
    sim_beams = np.where(valid, np.minimum(ranges, LIDAR_RANGE), LIDAR_RANGE)
    reduced = lidar_features(angles, ranges, valid)
    assert list(reduced) == list(LIDAR_FEATURES)
    for feature, reduction in LIDAR_FEATURES.items():
        real = reduced[feature]
        np.testing.assert_allclose(real, reduce_scan(sim_beams, feature), rtol=1e-12)
        if reduction != "grid":
            assert np.all(real[:2] == LIDAR_RANGE)
        assert real.shape == (len(STATE_FEATURES[feature]),)
    assert reduce_scan(sim_beams, "lidar_grid").max() > 0
    nearest, median = (reduce_scan(sim_beams, f) for f in ("lidar", "lidar_median"))
    assert np.all(nearest <= median) and np.any(nearest < median)


def test_the_median_and_grid_read_the_same_scan_and_the_median_shrugs_off_a_leaf() -> None:
    """``lidar_median`` and ``lidar_grid`` come from the scan ``lidar`` does, so asking for them draws
    nothing more from the env's generator; a few short returns in a sector (a leaf, a weed) set its
    nearest return, not its median; in a lane the grid sees both rows."""
    kwargs = {"cameras": "none", "initial_condition": "in_row", "lidar_clutter": "realistic"}
    every = CornRowTurnEnv(state_features=("velocity", "lidar", "lidar_median", "lidar_grid"), **kwargs)
    nearest_only = CornRowTurnEnv(state_features=("velocity", "lidar"), **kwargs)
    grid_names = list(STATE_FEATURES["lidar_grid"])
    assert every.state_names[2 + LIDAR_SECTORS : 2 + 2 * LIDAR_SECTORS] == list(
        STATE_FEATURES["lidar_median"]
    )
    assert every.state_names[2 + 2 * LIDAR_SECTORS :] == grid_names
    assert every.observation_space["agent_pos"].shape == (2 + 2 * LIDAR_SECTORS + len(grid_names),)
    states = []
    for env in (every, nearest_only):
        env.reset(seed=11)
        states.append(np.stack([env.step([0.4, 0.1])[0]["agent_pos"] for _ in range(30)]))
    lidar, median = (
        states[0][:, 2 : 2 + LIDAR_SECTORS],
        states[0][:, 2 + LIDAR_SECTORS : 2 + 2 * LIDAR_SECTORS],
    )
    np.testing.assert_array_equal(lidar, states[1][:, 2:])
    assert np.all(lidar <= median) and np.all((median >= 0) & (median <= LIDAR_RANGE))
    degrees = np.expm1(states[0][:, 2 + 2 * LIDAR_SECTORS :].astype(np.float64)).reshape(
        30, *LIDAR_GRID_SHAPE
    )
    assert np.all(degrees.sum(axis=(1, 2)) <= LIDAR_BEAMS + 1e-3)  # a beam returns once at most
    ahead = degrees[:, 2:8]  # 0-3 m ahead
    assert np.all(ahead[:, :, :5].sum(axis=(1, 2)) > 10) and np.all(ahead[:, :, 5:].sum(axis=(1, 2)) > 10)
    beams = np.full(LIDAR_BEAMS, 2.0)
    beams[3:6] = 0.3  # three of a sector's 15 beams meet a leaf
    assert reduce_scan(beams, "lidar")[0] == 0.3 and reduce_scan(beams, "lidar_median")[0] == 2.0


def test_the_grid_counts_each_return_in_its_cell() -> None:
    """By hand: returns at known places, on the grid of `LIDAR_GRID_X` x `LIDAR_GRID_Y` (0.5 x 0.4 m cells
    from x = -1, y = -2), each weighing its scan's step in degrees; what falls outside is not counted."""
    assert LIDAR_GRID_SHAPE == (10, 10) and len(STATE_FEATURES["lidar_grid"]) == 100
    points = [(1.2, 0.01), (1.2, 0.01), (0.0, 1.0), (0.0, -0.3), (3.0, 1.0), (5.0, 0.0), (0.0, -2.5)]
    x, y = np.array(points).T
    angles, ranges = np.arctan2(y, x), np.hypot(x, y)
    valid = np.ones(len(points), bool)
    grid = occupancy_grid(angles, ranges, valid, step_deg=0.5)
    expected = np.zeros(100)
    expected[[4 * 10 + 5, 2 * 10 + 7, 2 * 10 + 4, 8 * 10 + 7]] = [1.0, 0.5, 0.5, 0.5]  # two returns in 45
    np.testing.assert_allclose(grid, np.log1p(expected))
    valid[0] = False  # an invalid return is not counted
    assert np.expm1(occupancy_grid(angles, ranges, valid, 0.5))[45] == pytest.approx(0.5)
    batch = occupancy_grid(angles, np.stack([ranges, ranges * 10]), np.stack([valid, valid]), 0.5)
    assert batch.shape == (2, 100) and batch[1].sum() == 0  # scans stack, each its own grid


def test_the_grid_does_not_depend_on_the_scans_resolution() -> None:
    """A wall 1.2 m ahead, seen by the simulated lidar (1 degree) and by a real one at 0.25 degrees: in each
    cell the degrees of scan differ by at most one of the coarser step."""
    fine = np.deg2rad(np.arange(-134.875, 135, 0.25))
    wall = lambda a: np.where(np.abs(a) < np.deg2rad(70), 1.2 / np.cos(a), LIDAR_RANGE)  # noqa: E731
    coarse_grid = reduce_scan(wall(BEAM_ANGLES), "lidar_grid")
    fine_grid = lidar_features(fine, wall(fine), wall(fine) < LIDAR_RANGE, ["lidar_grid"])["lidar_grid"]
    assert np.abs(np.expm1(coarse_grid) - np.expm1(fine_grid)).max() <= 1.0 + 1e-9
    assert np.expm1(coarse_grid).sum() > 50  # the wall is seen


# -- levels of realism (`lidar.LIDAR_CLUTTER`, docs/lidar.md) -------------------------------------------


def _bare(seed: int, init: str = "in_row", clutter="clean", **kwargs) -> CornRowTurnEnv:
    env = CornRowTurnEnv(
        state_features=("velocity", "lidar"),
        initial_condition=init,
        cameras="none",
        lidar_clutter=clutter,
        **kwargs,
    )
    env.reset(seed=seed)
    return env


def _binomial_ok(count: int, n: int, p: float) -> bool:
    """Whether ``count`` of ``n`` lies within 4 standard deviations of a binomial(n, p)."""
    return abs(count - n * p) <= 4 * np.sqrt(n * p * (1 - p)) + 1


def _old_sectors(lidar: Lidar, model, data, rng: np.random.Generator) -> np.ndarray:
    """The sectors as `Lidar.sectors` made them before the levels existed."""
    ranges = lidar.scan(model, data)
    hit = ranges < LIDAR_RANGE
    noisy = np.where(hit, ranges + rng.normal(0.0, LIDAR_NOISE, LIDAR_BEAMS), LIDAR_RANGE)
    return np.clip(noisy, 0.0, LIDAR_RANGE).reshape(LIDAR_SECTORS, BEAMS_PER_SECTOR).min(axis=1)


def test_the_clean_level_is_the_default_and_unchanged() -> None:
    assert DEFAULT_LIDAR_CLUTTER == "clean" and LIDAR_CLUTTER["clean"].clean
    assert not LIDAR_CLUTTER["realistic"].clean
    default, clean = _bare(4), _bare(4, clutter="clean")
    assert default.lidar.clutter == clean.lidar.clutter == LIDAR_CLUTTER["clean"]
    assert len(default.lidar.weeds) == 0
    for k in range(15):
        a, b = default.step([0.5, 0.3]), clean.step([0.5, 0.3])
        np.testing.assert_array_equal(a[0]["agent_pos"], b[0]["agent_pos"])
        if k % 5 == 0:  # the same numbers, and as many draws, as the sectors before the levels
            model, data = default.world.model, default.data
            r1, r2 = np.random.default_rng(k), np.random.default_rng(k)
            np.testing.assert_array_equal(
                default.lidar.features(model, data, r1, ("lidar",))["lidar"],
                _old_sectors(default.lidar, model, data, r2),
            )
            assert r1.bit_generator.state == r2.bit_generator.state


def test_a_level_changes_nothing_but_the_scan() -> None:
    """The weeds are drawn last at reset, so a field, its start and the robot's path stay the seed's."""
    clean, real = _bare(6), _bare(6, clutter="realistic")
    np.testing.assert_array_equal(clean.field.plants.xy, real.field.plants.xy)
    np.testing.assert_array_equal(clean.initial_pose, real.initial_pose)
    for _ in range(10):
        a, b = clean.step([0.5, 0.5]), real.step([0.5, 0.5])
        np.testing.assert_array_equal(a[4]["pose"], b[4]["pose"])


def test_the_realistic_scan_is_deterministic_per_seed() -> None:
    runs = []
    for seed in (2, 2, 3):
        env = _bare(seed, clutter="realistic")
        obs = [env.step([0.5, 0.2])[0]["agent_pos"] for _ in range(8)]
        runs.append((env.lidar.weeds.copy(), np.stack(obs)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][1], runs[2][1])


def test_unknown_or_invalid_levels_raise() -> None:
    with pytest.raises(ValueError, match="unknown lidar_clutter"):
        CornRowTurnEnv(lidar_clutter="foggy")
    for bad in ({"dropout": 1.5}, {"leaf_return": -0.1}, {"weed_density": -1.0}, {"weed_height": (0.5, 0.1)}):
        with pytest.raises(ValueError):
            LidarClutter(**bad)


def _scans(env: CornRowTurnEnv, clutter: LidarClutter, n: int, seed: int = 0):
    """``n`` measured scans from the env's pose at ``clutter``: (ranges, sources), each (n, beams)."""
    lidar = Lidar(env.world.model, clutter)
    lidar.weeds = env.lidar.weeds
    rng = np.random.default_rng(seed)
    out = [(lidar.measure(env.world.model, env.data, rng), lidar.sources.copy()) for _ in range(n)]
    return lidar, np.stack([r for r, _ in out]), np.stack([s for _, s in out])


def test_dropout_and_spurious_returns_match_their_rates() -> None:
    env = _bare(1, "row_end")  # returns near (stalks) and none (the open headland)
    truth = env.lidar.scan(env.world.model, env.data)
    hit = truth < LIDAR_RANGE
    assert 0 < hit.sum() < LIDAR_BEAMS
    realistic = LIDAR_CLUTTER["realistic"]
    n = 300
    # Dropout alone: returns read none at its rate; beams without a return stay so.
    c = replace(LIDAR_CLUTTER["clean"], dropout=realistic.dropout)
    _, ranges, sources = _scans(env, c, n)
    dropped = sources[:, hit] == DROPPED
    assert _binomial_ok(int(dropped.sum()), dropped.size, c.dropout)
    assert np.all(ranges[:, hit][dropped] == LIDAR_RANGE)
    assert np.all(ranges[:, ~hit] == LIDAR_RANGE)
    # Spurious returns alone: a beam without a return reads one at the rate, within the range; where a
    # true return is nearer than the spurious range (read short), it keeps its return.
    c = replace(LIDAR_CLUTTER["clean"], spurious=0.02)
    _, ranges, sources = _scans(env, c, n)
    spurious = sources[:, ~hit] == SPURIOUS
    assert _binomial_ok(int(spurious.sum()), spurious.size, c.spurious)
    lo, hi = c.spurious_range
    assert np.all((ranges[:, ~hit][spurious] >= lo) & (ranges[:, ~hit][spurious] <= hi))
    assert np.all(ranges[:, ~hit][~spurious] == LIDAR_RANGE)
    near = truth < lo - 5 * LIDAR_NOISE
    assert not np.any(sources[:, near] == SPURIOUS)
    assert np.all(ranges <= np.maximum(truth + 5 * LIDAR_NOISE, 0) + (truth == LIDAR_RANGE) * LIDAR_RANGE)


@pytest.mark.parametrize(("seed", "init"), [(1, "in_row"), (3, "row_end")])
def test_leaves_only_shorten_near_plants_at_their_rate(seed: int, init: str) -> None:
    env = _bare(seed, init)
    for _ in range(5):
        env.step([0.4, 0.2])
    model, data = env.world.model, env.data
    c = replace(LIDAR_CLUTTER["clean"], leaf_return=LIDAR_CLUTTER["realistic"].leaf_return)
    lidar, ranges, sources = _scans(env, c, 200)
    truth = lidar.scan(model, data)
    leaves = lidar.leaf_scan(model, data)
    seen = (leaves < truth) & (leaves > lidar._leaf_clear)
    assert seen.sum() > 10  # the corn's leaves cross the scan plane here
    leafy = sources == LEAF
    assert not np.any(leafy[:, ~seen])
    assert _binomial_ok(int(leafy.sum()), int(seen.sum()) * len(ranges), c.leaf_return)
    # Leaf returns are the leaves' ranges (with the range noise), shorter than the stalks behind them.
    err = (ranges - leaves[None])[leafy]
    assert np.abs(err).max() < 6 * LIDAR_NOISE
    assert np.all(ranges <= truth[None] + 6 * LIDAR_NOISE)
    # ...and lie within a leaf's reach of a plant.
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    dirs = lidar._local @ data.site_xmat[site].reshape(3, 3).T
    points = data.site_xpos[site][:2] + dirs[seen, :2] * leaves[seen, None]
    gap = np.linalg.norm(points[:, None] - env.field.plants.xy[None], axis=2).min(axis=1)
    assert gap.max() < 0.9


def test_weeds_stand_in_the_lanes_and_shorten_the_beams_they_meet() -> None:
    env = _bare(5, clutter="realistic")
    f, c, weeds = env.field, env.lidar.clutter, env.lidar.weeds
    counts = []
    for s in range(40):
        lidar = Lidar(env.world.model, c)
        lidar.place_weeds(f, np.random.default_rng(s))
        counts.append(len(lidar.weeds))
    width = np.diff(f.row_y) - 2 * c.weed_row_margin
    area = float(sum(width[j] * f.lane_end_x(j) for j in range(f.num_lanes)))
    assert abs(np.mean(counts) - c.weed_density * area) < 4 * np.sqrt(c.weed_density * area / 40)
    x, y, r, h = weeds.T
    assert len(weeds) and np.all(np.abs(y[:, None] - f.row_y[None]).min(1) >= c.weed_row_margin)
    lanes = np.array([f.lane_of(v) for v in y])
    assert np.all((x >= 0) & (x <= [f.lane_end_x(j) for j in lanes]))
    assert np.all((r >= c.weed_radius[0]) & (r <= c.weed_radius[1]))
    assert np.all((h >= c.weed_height[0]) & (h <= c.weed_height[1]))
    # A tall weed 1 m ahead of the lidar is met at 1 m less its radius; a short one is under the scan.
    model, data, lidar = env.world.model, env.data, env.lidar
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    ahead = data.site_xpos[site][:2] + data.site_xmat[site].reshape(3, 3)[:2, 0]
    mid = LIDAR_BEAMS // 2
    lidar.weeds = np.array([[*ahead, 0.03, 0.5]])
    scan = lidar.weed_scan(data)
    assert abs(min(scan[mid - 1], scan[mid]) - 0.97) < 0.01
    assert np.all(scan[: mid - 20] == LIDAR_RANGE)
    lidar.weeds = np.array([[*ahead, 0.03, 0.1]])
    assert np.all(lidar.weed_scan(data) == LIDAR_RANGE)


def test_the_env_config_passes_the_level_on() -> None:
    pytest.importorskip("lerobot")
    from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig

    assert CornRowTurnEnvConfig().gym_kwargs["lidar_clutter"] == "clean"
    cfg = CornRowTurnEnvConfig(
        cameras="none", state_features=["velocity", "lidar"], lidar_clutter="realistic"
    )
    assert cfg.gym_kwargs["lidar_clutter"] == "realistic"
    with pytest.raises(ValueError, match="unknown lidar_clutter"):
        CornRowTurnEnvConfig(lidar_clutter="foggy")


# -- the level from the `rowturn` stages (`--lidar-clutter`) -------------------------------------------


def test_rowturn_collect_collects_at_the_level_and_records_it(tmp_path) -> None:
    from lerobot_rowturn.cli import main
    from lerobot_rowturn.data.episodes import read_episode

    episodes = {}
    for level in ("clean", "realistic"):
        argv = ["collect", "--expert", "mpc", "--episodes", "1", "--max-steps", "3", "--workers", "1"]
        argv += ["--cameras", "none", "--state-features", "velocity,lidar", "--seed", "7"]
        assert main([*argv, "--lidar-clutter", level, "--out", str(tmp_path / level)]) == 0
        (path,) = (tmp_path / level).iterdir()
        episodes[level] = read_episode(path)
    assert {k: e.meta["lidar_clutter"] for k, e in episodes.items()} == {
        "clean": "clean",
        "realistic": "realistic",
    }
    clean, realistic = (episodes[k].steps["state"][:, 2:] for k in ("clean", "realistic"))
    assert clean.shape == realistic.shape == (3, LIDAR_SECTORS)
    assert not np.array_equal(clean, realistic)  # the same seed, another scan


def test_the_stages_take_the_level(tmp_path) -> None:
    pytest.importorskip("lerobot")
    from lerobot_rowturn.cli import build_parser
    from lerobot_rowturn.cli.evaluate import _env_config
    from lerobot_rowturn.cli.options import env_kwargs
    from lerobot_rowturn.cli.recipe import _check, collect_argvs, eval_argv, recipe_config, train_flags

    parse = build_parser().parse_args
    assert env_kwargs(parse(["collect", "--out", str(tmp_path)]))["lidar_clutter"] == DEFAULT_LIDAR_CLUTTER
    args = parse(["collect", "--out", str(tmp_path), "--lidar-clutter", "realistic"])
    assert env_kwargs(args)["lidar_clutter"] == "realistic"
    with pytest.raises(SystemExit):
        parse(["collect", "--out", str(tmp_path), "--lidar-clutter", "foggy"])

    assert _env_config(parse(["eval", "--expert=mpc", f"--out={tmp_path}"]), None).lidar_clutter == "clean"
    args = parse(["eval", "--expert=mpc", f"--out={tmp_path}", "--lidar-clutter", "realistic"])
    cfg = _env_config(args, None)
    assert cfg.lidar_clutter == "realistic" and cfg.gym_kwargs["lidar_clutter"] == "realistic"
    # A policy's default: its training env's level.
    (tmp_path / "config.json").write_text(
        '{"type": "diffusion", "input_features": {"observation.state": {"type": "STATE", "shape": [2]}}}'
    )
    (tmp_path / "train_config.json").write_text('{"env": {"lidar_clutter": "realistic"}}')
    args = parse(["eval", f"--policy.path={tmp_path}", f"--out={tmp_path / 'out'}"])
    assert _env_config(args, None).lidar_clutter == "realistic"
    args.lidar_clutter = "clean"
    assert _env_config(args, None).lidar_clutter == "clean"

    config = recipe_config(parse(["recipe", "--out", str(tmp_path)]))
    for given, level in ((None, config["env"].get("lidar_clutter", "clean")), ("realistic", "realistic")):
        argv = ["recipe", "--config", "cpu-turn", "--out", str(tmp_path / "recipe")]
        args = parse(argv if given is None else [*argv, "--lidar-clutter", given])
        _check(args)
        collects = collect_argvs(args, config)
        assert list(collects) == ["mpc", "dart", "starts"]
        for collect in collects.values():
            assert collect[collect.index("--lidar-clutter") + 1] == level
            assert parse(["collect", *collect]).lidar_clutter == level
        assert f"--env.lidar_clutter={level}" in train_flags(args, config, "local/x", tmp_path)
        evaluate = eval_argv(args, config)
        assert parse(["eval", "--expert=mpc", *evaluate, "--out", str(tmp_path)]).lidar_clutter == level


def test_the_recipe_swaps_its_lidar_feature(tmp_path) -> None:
    pytest.importorskip("lerobot")
    from lerobot_rowturn.cli import build_parser
    from lerobot_rowturn.cli.recipe import _check, collect_argvs, recipe_config, train_flags

    parse = build_parser().parse_args
    args = parse(["recipe", "--out", str(tmp_path), "--lidar-feature", "lidar_median"])
    _check(args)
    config = recipe_config(args)
    assert config["env"]["state_features"] == ["velocity", "heading", "displacement", "lidar_median"]
    assert config["env"]["environment_state_features"] == ["lidar_median"]
    for collect in collect_argvs(args, config).values():
        assert collect[collect.index("--state-features") + 1] == "velocity,heading,displacement,lidar_median"
    # lerobot-train reads the recipe's own copy of the config (`run` writes it), not the bundled one.
    flags = train_flags(args, config, "local/x", tmp_path)
    assert f"--config_path={tmp_path / 'policy_config.json'}" in flags
    assert config["policy"]["input_features"]["observation.environment_state"]["shape"] == [LIDAR_SECTORS]
    grid = recipe_config(parse(["recipe", "--out", str(tmp_path), "--lidar-feature", "lidar_grid"]))
    inputs = grid["policy"]["input_features"]
    assert inputs["observation.environment_state"]["shape"] == [len(STATE_FEATURES["lidar_grid"])]
    assert inputs["observation.state"]["shape"] == [5] and grid["env"]["environment_state_features"] == [
        "lidar_grid"
    ]
    default = parse(["recipe", "--out", str(tmp_path)])
    flags = train_flags(default, recipe_config(default), "x", tmp_path)
    assert not any(f.startswith("--seed") for f in flags) and "policy_configs/cpu-turn.json" in flags[0]
    seeded = parse(["recipe", "--out", str(tmp_path), "--train-seed", "7"])
    assert "--seed=7" in train_flags(seeded, recipe_config(seeded), "x", tmp_path)
    with pytest.raises(ValueError, match="holds no lidar"):
        recipe_config(
            parse(["recipe", "--out", str(tmp_path), "--config", "cpu-vision", "--lidar-feature", "lidar"])
        )
