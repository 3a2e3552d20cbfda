"""CornRowTurn-v0: registration, gymnasium contract, determinism, task rules through the real simulator."""

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import teleport

import lerobot_rowturn
from lerobot_rowturn.constants import INITIAL_CONDITIONS
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.render import CORN_GROUP, in_view
from lerobot_rowturn.sim.variation import START_POSES

SMALL = {"image_height": 48, "image_width": 64}


@pytest.fixture
def env():
    e = CornRowTurnEnv(**SMALL)
    yield e
    e.close()


STOP = np.zeros(2, np.float32)


def test_registration_both_routes():
    e1 = gym.make("CornRowTurn-v0", **SMALL)
    e2 = gym.make("lerobot_rowturn:CornRowTurn-v0", **SMALL)
    assert isinstance(e1.unwrapped, CornRowTurnEnv) and isinstance(e2.unwrapped, CornRowTurnEnv)
    assert e1.spec.max_episode_steps == lerobot_rowturn.MAX_EPISODE_STEPS
    e1.close()
    e2.close()


def test_gymnasium_env_checker(env):
    check_env(env, skip_render_check=False)


def test_observation_layout_and_info(env):
    obs, info = env.reset(seed=3)
    assert set(obs) == {"pixels", "agent_pos"}
    assert set(obs["pixels"]) == {"front", "left", "right"}
    for img in obs["pixels"].values():
        assert img.dtype == np.uint8 and img.shape == (48, 64, 3)
        assert img.std() > 5, "camera image looks blank"
    assert obs["agent_pos"].dtype == np.float32 and obs["agent_pos"].shape == (2,)
    assert obs in env.observation_space
    assert info["is_success"] is False and info["phase"] == "start_row"
    assert info["lane"] == env.task.start_lane and info["contacts"] == 0
    assert env.task_description == "turn left, skip 1 row"
    assert env.metadata["render_fps"] == 10


def test_same_seed_same_episode():
    runs = []
    for _ in range(2):
        e = CornRowTurnEnv(**SMALL)
        obs, info = e.reset(seed=11)
        trace = [(obs, info)]
        for k in range(6):
            trace.append(e.step(np.array([0.4, 1.5 * np.sin(k)], np.float32)))
        runs.append(trace)
        e.close()
    for a, b in zip(*runs, strict=True):
        for x, y in zip(a, b, strict=True):
            if isinstance(x, dict):
                assert x.keys() == y.keys()
                for k in x:
                    if isinstance(x[k], dict):
                        for cam in x[k]:
                            np.testing.assert_array_equal(x[k][cam], y[k][cam])
                    else:
                        np.testing.assert_array_equal(x[k], y[k])
            else:
                assert x == y


@pytest.mark.parametrize("init", INITIAL_CONDITIONS)
def test_each_initial_condition_starts_within_its_ranges(init):
    e = CornRowTurnEnv(initial_condition=init, **SMALL)
    ranges = START_POSES[init]
    for seed in range(3):
        e.reset(seed=seed)
        x, y, yaw = e.initial_pose
        lane = e.task.start_lane
        assert ranges.back_from_row_end[0] <= e.field.lane_end_x(lane) - x <= ranges.back_from_row_end[1]
        assert abs(y - e.field.lane_y[lane]) <= ranges.lateral_half_width
        assert abs(np.rad2deg(yaw)) <= ranges.yaw_half_width_deg
    e.close()
    assert set(START_POSES) == set(INITIAL_CONDITIONS)


def test_different_seeds_different_fields(env):
    env.reset(seed=1)
    a = env.field.plants.xy.copy()
    env.reset(seed=2)
    assert a.shape != env.field.plants.xy.shape or not np.allclose(a, env.field.plants.xy)


@pytest.mark.parametrize("cross_row_prob, expected", [(1.0, "stuck"), (0.0, "out_of_field")])
def test_straight_driving_never_succeeds_and_ends(cross_row_prob, expected):
    e = CornRowTurnEnv(
        cross_row_prob=cross_row_prob, initial_condition="row_end", init_noise_scale=0.0, **SMALL
    )
    e.reset(seed=5)
    for _ in range(200):
        _, _, terminated, _, info = e.step(np.array([0.6, 0.0], np.float32))
        assert not info["is_success"]
        if terminated:
            break
    assert terminated and info["termination"] == expected
    e.close()


def _kinematic_turn(env: CornRowTurnEnv, target_lane: int):
    """Teleport along a U-turn from the start lane into ``target_lane`` and 2.6 m down it."""
    f, t = env.field, env.task
    y0, y1 = f.lane_y[t.start_lane], f.lane_y[target_lane]
    x_end = max(f.lane_end_x(t.start_lane), f.lane_end_x(target_lane)) + 0.4
    path = [(x, y0, 0.0) for x in np.arange(env.pose[0], x_end, 0.25)]
    for a in np.linspace(0, np.pi, 12):
        path.append((x_end + 0.3 * np.sin(a), y0 + (y1 - y0) * (1 - np.cos(a)) / 2, np.sign(y1 - y0) * a))
    path += [(x, y1, np.pi) for x in np.arange(x_end, f.lane_end_x(target_lane) - 2.6, -0.25)]
    for pose in path:
        teleport(env, *pose)
        _, reward, terminated, _, info = env.step(STOP)
        if terminated:
            return reward, info
    return reward, info


def test_kinematic_path_into_target_lane_succeeds(env):
    env.reset(seed=7, options={"start_lane": 1, "direction": "left", "rows_to_skip": 1})
    reward, info = _kinematic_turn(env, env.task.target_lane)
    assert info["is_success"] and info["termination"] == "success" and reward == 1.0
    assert info["phase"] == "target_row" and info["lane"] == 3


def test_kinematic_path_into_wrong_lane_fails(env):
    env.reset(seed=7, options={"start_lane": 1, "direction": "left", "rows_to_skip": 1})
    reward, info = _kinematic_turn(env, env.task.target_lane + 1)
    assert not info["is_success"] and info["termination"] == "wrong_lane" and reward == 0.0


def test_right_turn_task(env):
    env.reset(seed=8, options={"start_lane": 4, "direction": "right", "rows_to_skip": 2})
    assert env.task.target_lane == 1 and env.task_description == "turn right, skip 2 rows"
    _, info = _kinematic_turn(env, 1)
    assert info["is_success"]


def test_the_goal_offset_is_the_target_lane_less_the_odometry():
    env = CornRowTurnEnv(cameras="none", state_features=["displacement", "goal", "goal_offset"])
    obs, _ = env.reset(seed=8, options={"start_lane": 4, "direction": "right", "rows_to_skip": 2})
    assert env.state_names == ["dx", "dy", "turn_sign", "rows_to_skip", "goal_dy"]
    offset = -3 * env.field.config.row_spacing  # three lanes to the right
    np.testing.assert_allclose(obs["agent_pos"], [0, 0, -1, 2, offset], atol=1e-6)
    for _ in range(20):  # an arc to the right: dy falls, so does the offset left to go
        obs, *_ = env.step(np.array([0.5, -0.4], np.float32))
        dx, dy, _, _, goal_dy = obs["agent_pos"]
        assert goal_dy == pytest.approx(offset - dy, abs=1e-5)
    assert dy < -0.1
    env.close()


def test_crash_into_row_counts_contacts_and_robot_backs_out(env):
    env.reset(seed=2, options={"initial_condition": "in_row"})
    x, y = env.pose[0], env.field.lane_y[env.task.start_lane]
    start = np.array([x, y])
    teleport(env, x, y, np.deg2rad(35))  # veer towards the left row, 0.38 m away
    env.step(STOP)
    for _ in range(12):
        _, _, terminated, _, info = env.step(np.array([0.4, 0.0], np.float32))
        assert not terminated
    assert info["contacts"] >= 1 and info["plants_hit"] >= 1
    pushed = env.pose[1] - start[1]
    assert 0.05 < pushed < 0.6, f"robot moved {pushed:.2f} m towards the row"
    for _ in range(6):
        _, _, terminated, _, info = env.step(np.array([-0.4, 0.0], np.float32))
    assert not terminated
    assert env.pose[1] - start[1] < pushed - 0.1, "robot could not back out of the row"
    assert not info["in_contact"], "robot still touches the corn after backing out"


@pytest.mark.parametrize(
    "action, message",
    [
        ([np.nan, 0.0], "finite"),
        ([0.1, np.inf], "finite"),
        ([0.1, 0.2, 0.3], "shape"),
        ([[0.1, 0.2]], "shape"),
        ("fast", "numeric"),
    ],
)
def test_bad_actions_raise_and_change_nothing(env, action, message):
    env.reset(seed=4)
    qpos, time = env.data.qpos.copy(), env.data.time
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    assert env.data.time == time


def test_out_of_range_actions_are_clipped(env):
    env.reset(seed=4)
    _, _, _, _, info = env.step(np.array([5.0, -50.0], np.float32))
    np.testing.assert_allclose(info["command"], [1.0, -6.0])


def test_skid_steer_yaw_lags_command(env):
    env.reset(seed=6, options={"initial_condition": "row_end"})
    teleport(env, env.field.headland_x + 0.5, env.field.lane_y[2], 0.0)
    env.step(STOP)
    rates = [env.step(np.array([0.0, 3.0], np.float32))[4]["velocity"][1] for _ in range(8)]
    gain = np.mean(rates[3:]) / 3.0
    assert 0.1 < gain < 0.5, f"effective yaw-rate gain {gain:.2f}"


def test_render_returns_one_frame():
    e = CornRowTurnEnv(render_mode="rgb_array", **SMALL)
    e.reset(seed=0)
    frame = e.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[1] > 3 * frame.shape[0]  # three cameras side by side plus the bird's-eye view
    e.close()


def test_bad_kwargs_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown field preset"):
        CornRowTurnEnv(preset="nope")
    with pytest.raises(ValueError, match="unknown field parameter"):
        CornRowTurnEnv(row_spaceing=0.7)
    with pytest.raises(ValueError, match="direction"):
        CornRowTurnEnv(direction="up")
    with pytest.raises(ValueError, match="target lane"):
        CornRowTurnEnv(start_lane=5, **SMALL).reset(seed=0)


def test_async_vector_env_steps(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("lerobot_rowturn:CornRowTurn-v0", **SMALL)] * 2, context="forkserver"
    )
    obs, info = envs.reset(seed=[0, 1])
    assert obs["pixels"]["front"].shape == (2, 48, 64, 3)
    obs, reward, terminated, truncated, info = envs.step(np.array([[0.3, 0.0], [0.3, 1.0]], np.float32))
    assert obs["agent_pos"].shape == (2, 2) and info["is_success"].shape == (2,)
    envs.close()


def test_a_robot_told_to_stop_is_idle_not_stuck():
    e = CornRowTurnEnv(initial_condition="in_row", init_noise_scale=0.0, **SMALL)
    e.reset(seed=7350601)
    for _ in range(10):  # drive, then let go: the robot coasts to a stop and waits
        e.step(np.array([0.5, 0.0], np.float32))
    for _ in range(60):
        _, _, terminated, _, info = e.step(np.array([0.0, 0.0], np.float32))
        assert not terminated, info["termination"]
    e.close()


def test_a_robot_asked_to_move_that_does_not_is_stuck_even_after_a_pause():
    e = CornRowTurnEnv(cross_row_prob=1.0, initial_condition="row_end", init_noise_scale=0.0, **SMALL)
    e.reset(seed=5)
    for _ in range(30):  # idle first: not stuck
        _, _, terminated, _, _ = e.step(np.array([0.0, 0.0], np.float32))
        assert not terminated
    for _ in range(200):  # then straight into the cross row at the headland: wheels turn, the robot stays
        _, _, terminated, _, info = e.step(np.array([0.6, 0.0], np.float32))
        if terminated:
            break
    assert terminated and info["termination"] == "stuck"
    e.close()


@pytest.mark.parametrize("lane", [99, -1, 6, True, 1.5, [0, 7], []])
def test_start_lane_outside_the_field_is_rejected_up_front(lane):
    with pytest.raises(ValueError, match=r"start_lane must be a lane 0\.\.5 .*6 gaps.*7 rows"):
        CornRowTurnEnv(start_lane=lane, **SMALL)


def test_reset_option_start_lane_is_checked_and_a_list_is_drawn_from(env):
    with pytest.raises(ValueError, match=r"start_lane must be a lane 0\.\.5"):
        env.reset(seed=0, options={"start_lane": 99})
    lanes = set()
    for seed in range(8):
        env.reset(seed=seed, options={"start_lane": [0, 2]})
        lanes.add(env.task.start_lane)
    assert lanes == {0, 2}


@pytest.mark.parametrize("action", [[0.5 + 1j, 0.0], np.array([0.1, 0.2], np.complex64), [True, False]])
def test_complex_or_bool_actions_raise_and_change_nothing(env, action):
    env.reset(seed=4)
    qpos = env.data.qpos.copy()
    with pytest.raises(ValueError, match="real numeric"):
        env.step(action)
    np.testing.assert_array_equal(env.data.qpos, qpos)


def test_corn_level_of_detail_follows_the_robot_and_changes_no_physics():
    envs = [CornRowTurnEnv(camera_noise=False, corn_lod_distance=d) for d in (None, 2.0)]
    frames = []
    for env in envs:
        obs, _ = env.reset(seed=4)
        for _ in range(20):
            obs, *_ = env.step([0.5, 0.4])
        frames.append(np.stack(list(obs["pixels"].values())).astype(int))
    full, lod = envs
    np.testing.assert_array_equal(full.pose, lod.pose)  # drawing is all it changes
    assert full.world.corn.geoms.shape[1] == 1 and full.world.corn.lod_distance is None
    detail = lod.world.corn
    levels = detail.update(lod.world.model, lod.pose[:2])
    (x, y), b = lod.pose[:2], detail.boxes
    dx = np.maximum(np.maximum(b[:, 0] - x, x - b[:, 1]), 0)
    dy = np.maximum(np.maximum(b[:, 2] - y, y - b[:, 3]), 0)
    np.testing.assert_array_equal(levels, np.hypot(dx, dy) > 2.0)
    assert 0 < levels.sum() < len(levels)
    assert detail.triangles(lod.world.model) < full.world.model.mesh_facenum.sum()
    assert (np.abs(frames[0] - frames[1]).max(-1) > 8).mean() < 0.05  # a few leaves, far away
    for env in envs:
        env.close()
    with pytest.raises(ValueError, match="corn_lod_distance"):
        CornRowTurnEnv(corn_lod_distance=0.0)


def test_frustum_culling_changes_no_pixel_and_leaves_out_what_no_camera_sees():
    envs = [CornRowTurnEnv(camera_noise=False, frustum_culling=c) for c in (True, False)]
    for seed in (3, 8):
        observations = [env.reset(seed=seed)[0] for env in envs]
        for step in range(25):
            for a, b in zip(
                observations[0]["pixels"].values(), observations[1]["pixels"].values(), strict=True
            ):
                np.testing.assert_array_equal(a, b)
            observations = [env.step([0.5, 1.2 * np.sin(step / 5)])[0] for env in envs]
        culled, unculled = envs
        corn, model, data = culled.world.corn, culled.world.model, culled.data
        assert (model.geom_group[corn.geoms.ravel()] == CORN_GROUP).all()  # culling leaves no trace
        seen = [
            in_view(corn.corners, data.cam_xpos[k], data.cam_xmat[k].reshape(3, 3), model.cam_fovy[k], 4 / 3)
            for k in range(model.ncam)
        ]
        assert 0 < sum(s.sum() for s in seen) < 0.8 * len(seen) * len(corn.corners)
    for env in envs:
        env.close()


def test_in_view_culls_only_boxes_wholly_outside_the_view():
    def box(x, y, z, half=0.1):
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return np.array([x, y, z]) + half * corners

    # A camera at the origin looking along world +x (its right: -y, up: +z, backwards: -x), 90 x 74 deg.
    mat = np.column_stack([[0, -1, 0], [0, 0, 1], [-1, 0, 0]]).astype(float)
    boxes = np.stack(
        [
            box(3, 0, 0),  # ahead
            box(-3, 0, 0),  # behind
            box(3, 4, 0),  # left of the view
            box(3, 3.05, 0),  # across its left edge (half-width 3 m at 3 m)
            box(3, 0, 3),  # above
            box(0, 0, 0, half=1.0),  # around the camera
        ]
    )
    fovy = np.rad2deg(2 * np.arctan(np.tan(np.pi / 4) * 3 / 4))
    seen = in_view(boxes, np.zeros(3), mat, fovy, 4 / 3)
    np.testing.assert_array_equal(seen, [True, False, False, True, False, True])


@pytest.mark.parametrize(("preset", "expected"), [(None, "0"), ("2", "2")])
def test_llvmpipe_rasterises_in_the_calling_thread_unless_told_otherwise(preset, expected):
    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    if preset is not None:
        env["LP_NUM_THREADS"] = preset
    code = "import os, lerobot_rowturn; print(os.environ['LP_NUM_THREADS'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == expected


def test_the_env_without_cameras_steps_the_same_episode_without_rendering(monkeypatch):
    """No ``pixels``, no GL (`CameraRig` is never built), and the same seed gives the same episode as
    the default rig at the same image size: the camera noise is drawn all the same."""
    from lerobot_rowturn.sim import env as env_module

    plain = CornRowTurnEnv(
        cameras="none", state_features=["velocity", "lidar"], render_mode="rgb_array", **SMALL
    )
    seen = CornRowTurnEnv(state_features=["velocity", "lidar"], **SMALL)
    runs = []
    for e in (plain, seen):
        obs, _ = e.reset(seed=5)
        states, poses = [obs["agent_pos"]], []
        for _ in range(6):
            obs, _, _, _, info = e.step([0.5, 0.4])
            states.append(obs["agent_pos"])
            poses.append(info["pose"])
        runs.append((np.array(states), np.array(poses), obs))
        if e is seen:
            continue
        monkeypatch.setattr(env_module, "CameraRig", None)  # rendering now would fail
        assert set(obs) == {"agent_pos"} and set(e.observation_space.spaces) == {"agent_pos"}
        assert obs in e.observation_space and e.image_size == (0, 0)
        frame = e.render()  # the bird's-eye map, drawn without GL
        assert frame.shape == (192, 192, 3) and frame.std() > 5 and e._rig is None
        monkeypatch.undo()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    for e in (plain, seen):
        e.close()


def test_the_cameraless_birdseye_draws_its_map_once_an_episode_and_anew_after_reset():
    """The map under the robot is kept between frames: each frame equals a fresh env's at the same
    state, the trajectory grows on it, and a reset onto another field draws that field."""
    kept, fresh = (CornRowTurnEnv(cameras="none", render_mode="rgb_array") for _ in range(2))
    for seed in (3, 4):
        kept.reset(seed=seed)
        first = kept.render()
        for _ in range(5):
            kept.step([0.6, 0.0])
        fresh.reset(seed=seed)
        for _ in range(5):
            fresh.step([0.6, 0.0])
        assert kept._birdseye_plan is not None
        np.testing.assert_array_equal(kept.render(), fresh.render())
        assert (kept.render() != first).any()  # the trajectory moved on
    kept.close()
    fresh.close()
