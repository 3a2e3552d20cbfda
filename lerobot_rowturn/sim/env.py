"""`CornRowTurn-v0`: a skid-steer robot leaves a corn row at the headland, turns and enters a target lane."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import cv2
import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from lerobot_rowturn.constants import (
    CONTROL_HZ,
    DIRECTIONS,
    INITIAL_CONDITIONS,
    LIDAR_FEATURES,
    PAPER_STATE,
    ROWS_TO_SKIP,
    STATE_FEATURES,
    VIEW_ORDER,
)
from lerobot_rowturn.envs.cameras import DEFAULT_RIG, CameraSpec, Rig, resolve_rig
from lerobot_rowturn.sim import lidar as lidar_levels
from lerobot_rowturn.sim.field import Field, generate_field, make_field_config
from lerobot_rowturn.sim.lidar import DEFAULT_LIDAR_CLUTTER, Lidar, LidarClutter
from lerobot_rowturn.sim.render import CameraRig
from lerobot_rowturn.sim.require import require
from lerobot_rowturn.sim.robot import OMEGA_MAX, V_MAX, velocity_indices, wheel_speeds
from lerobot_rowturn.sim.task import PHASE_NAMES, Phase, RowTurnRules, Task, valid_start_lanes
from lerobot_rowturn.sim.variation import APPEARANCE, MAX_LATERAL_OFFSET, START_POSES
from lerobot_rowturn.sim.world import World, build_world

SETTLE_S = 0.2
CONTACT_GAP_S = 0.5
"""A stalk touched again after this long without contact counts as a new contact."""
NOISE_BANK = 4
VIEW_HEIGHT = 192
"""Least height (pixels) of the views in `render`; the cameras' own height if larger."""
SOIL_RGB = (120, 95, 70)
"""The map's ground colour in `render` without cameras."""
# How the env measures each of `STATE_FEATURES` (what ``agent_pos`` can hold; the paper's state is
# `constants.PAPER_STATE`):
# ``velocity``: measured body ``[v, omega]`` (m/s, rad/s; wheel odometry with white noise), the paper's
# state. ``heading``: IMU heading (rad) relative to the start row, unwrapped (a left U-turn ends near
# +pi): the true initial heading seen with `HEADING_INIT_NOISE`, then the measured yaw rate integrated
# with a per-episode gyro bias (`GYRO_BIAS`). ``displacement``: wheel-odometry position (m) since reset in
# the start row's frame (x along the rows, y to the left), integrated from the measured speed with a
# per-episode scale error (`ODOMETRY_SCALE_ERROR`) and the IMU heading, so it drifts as a real one does.
# ``lidar``, ``lidar_median``: the 2-D lidar's nearest or median return (m) in each of its sectors, right
# to left; ``lidar_grid``: the scan's bird's-eye grid; all from the same scan (`sim.lidar`).
# ``goal``: the task, ``+1`` turn left / ``-1`` right, and the rows to skip. ``goal_offset``: the target
# lane's centre across the rows less the odometry displacement's ``dy`` (m), the goal in the robot's own
# odometry: ``turn_sign * (rows_to_skip + 1) * row_spacing - dy``, zero once odometry says it is there.
HEADING_INIT_NOISE = np.deg2rad(1.0)
GYRO_BIAS = 0.003
"""Standard deviation (rad/s) of the per-episode gyro bias: about 5 deg of drift over a 30 s episode."""
ODOMETRY_SCALE_ERROR = 0.03
"""Standard deviation of the per-episode wheel-odometry scale error (slip, tyre radius)."""


def _choices(name: str, value: Any, allowed: Sequence[Any]) -> tuple[Any, ...]:
    """A fixed value or a sequence of values to draw from, each checked against ``allowed``."""
    values = tuple(value) if isinstance(value, list | tuple) else (value,)
    bad = [v for v in values if v not in allowed]
    if not values or bad:
        raise ValueError(f"{name} must be one of {list(allowed)} or a list of them, got {value!r}")
    return values


def _start_lanes(value: Any, num_lanes: int) -> tuple[int, ...] | None:
    """None (any lane the task allows) or the start lanes to draw from, each one of the field's lanes."""
    if value is None:
        return None
    values = tuple(value) if isinstance(value, list | tuple) else (value,)
    bad = [v for v in values if isinstance(v, bool) or v not in range(num_lanes)]
    if not values or bad:
        raise ValueError(
            f"start_lane must be a lane 0..{num_lanes - 1} (the {num_lanes} gaps between the field's "
            f"{num_lanes + 1} rows), a list of them or None, got {value!r}"
        )
    return tuple(int(v) for v in values)


def _state_features(names: Sequence[str]) -> tuple[str, ...]:
    """``names`` checked against `STATE_FEATURES` and put in its order."""
    names = (names,) if isinstance(names, str) else tuple(names)
    bad = [n for n in names if n not in STATE_FEATURES]
    if not names or bad:
        raise ValueError(
            f"state_features must be a non-empty subset of {list(STATE_FEATURES)}, got {names!r}"
        )
    return tuple(f for f in STATE_FEATURES if f in names)


def state_names(features: Sequence[str]) -> list[str]:
    """The names of the ``agent_pos`` entries for ``features``."""
    return [n for f in _state_features(features) for n in STATE_FEATURES[f]]


class CornRowTurnEnv(gym.Env):
    """Leave a corn row, turn at the headland and enter the target lane, seen through RGB cameras.

    ## Action space
    ``Box([-1, -6], [1, 6], float32)``: commanded body twist ``[v (m/s), omega (rad/s)]``, sent at the control
    rate to four wheel-velocity actuators as skid-steer wheel speeds (`robot.wheel_speeds`).
    Out-of-range values are clipped; NaN, inf, complex or non-numeric values or a wrong shape raise
    ``ValueError`` and change nothing.
    Wheels slip, so the real yaw rate is a fraction of ``omega`` (see the README).

    ## Observation space
    ``{"pixels": {camera: uint8 (H, W, 3)}, "agent_pos": float32 (n,)}``: one image per camera of the
    rig (by default the paper's ``front``, ``left`` and ``right``, `envs.cameras`), and ``agent_pos``
    holds the ``state_features`` (`STATE_FEATURES`); the default is the paper's measured ``[v, omega]``
    with odometry noise, and ``state_names`` names each entry.

    ## Rewards, success and termination
    Reward is 1 on the step that succeeds, else 0. Success: the robot's centre is 2 m inside the target
    lane, heading along it. Failures: a wrong lane entered; stuck (for 2 s the commanded speed stayed
    above 0.05 m/s but the robot moved less than 0.1 m: a robot told to stop is idle, not stuck, and the
    time limit ends an idle episode); out of the field.
    ``terminated`` is true at success and at failure; the time limit is the registration's
    ``max_episode_steps``.

    ## Info
    ``is_success``, ``phase`` (``start_row`` / ``headland_turn`` / ``target_row``), ``lane``, ``pose``
    ``[x, y, yaw]``, ``velocity`` (true ``[v, omega]``), ``contacts`` (stalk contact onsets so far),
    ``plants_hit`` (distinct stalks touched), ``in_contact``, ``distance`` (m travelled), ``termination``
    (``""``, ``success``, ``wrong_lane``, ``stuck``, ``out_of_field``) and ``task``.

    ## Arguments
    ``preset`` (field preset, ``default`` or ``paper``) and any `FieldConfig` parameter as a keyword;
    ``direction``, ``rows_to_skip``, ``start_lane`` (None: any valid lane) and ``initial_condition``
    (``in_row``, ``row_end``), each a value or a list to draw from per reset; ``init_noise_scale``
    widens the initial lateral and yaw perturbations; ``control_hz``; ``cameras``, the camera rig (None:
    the paper's three; a bundled rig's name, a rig file's path or a sequence of `CameraSpec`; ``"none"``:
    no cameras, no ``pixels`` and no rendering, so the env steps at physics speed, and a seed gives the
    same episode as with the default rig at ``image_height`` x ``image_width``, whose camera noise it
    still draws);
    ``image_height``, ``image_width`` and ``camera_hfov_deg``, where given, for every camera of the rig;
    ``camera_noise``; ``state_features``; ``lidar_clutter``, the lidar's level of realism (a name of
    `lidar.LIDAR_CLUTTER`: ``clean``, the default, or ``realistic``: leaves, weeds, dropouts and spurious
    returns, docs/lidar.md; or a `lidar.LidarClutter`); ``render_birdseye``; ``corn_lod_distance``
    (m: draw the corn farther than this from the robot with coarser leaves, `world.CornPieces`; None, the
    default: full detail everywhere); ``frustum_culling`` (default True: each camera draws only the corn
    pieces that may be in its view, which changes no pixel and saves rendering time).
    ``reset(options=...)`` accepts ``direction``, ``rows_to_skip``, ``start_lane`` and
    ``initial_condition`` for that episode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        preset: str = "default",
        *,
        direction: str | Sequence[str] = "left",
        rows_to_skip: int | Sequence[int] = 1,
        start_lane: int | None = None,
        initial_condition: str | Sequence[str] = ("in_row", "row_end"),
        init_noise_scale: float = 1.0,
        control_hz: int = CONTROL_HZ,
        cameras: str | Sequence[CameraSpec | dict[str, Any]] | None = None,
        image_height: int | None = None,
        image_width: int | None = None,
        camera_hfov_deg: float | None = None,
        camera_noise: bool = True,
        odometry_noise: tuple[float, float] = (0.01, 0.03),
        state_features: Sequence[str] = PAPER_STATE,
        lidar_clutter: str | LidarClutter = DEFAULT_LIDAR_CLUTTER,
        render_mode: str | None = None,
        render_birdseye: bool = True,
        corn_lod_distance: float | None = None,
        frustum_culling: bool = True,
        **field_params: Any,
    ) -> None:
        self.field_config = make_field_config(preset, **field_params)
        self.preset = preset
        self._directions = _choices("direction", direction, DIRECTIONS)
        self._skips = _choices("rows_to_skip", rows_to_skip, ROWS_TO_SKIP)
        self._inits = _choices("initial_condition", initial_condition, INITIAL_CONDITIONS)
        self._start_lanes = _start_lanes(start_lane, self.field_config.num_rows - 1)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not 1 <= control_hz <= 50:
            raise ValueError(f"control_hz must be in 1..50, got {control_hz}")
        self.cameras: Rig = resolve_rig(
            cameras, height=image_height, width=image_width, hfov_deg=camera_hfov_deg
        )
        # Without cameras the random draws stay the default rig's, so that seeds keep their episodes.
        self._noise_rig = self.cameras or resolve_rig(DEFAULT_RIG, height=image_height, width=image_width)
        if not 0 <= init_noise_scale < np.inf:  # NaN fails both
            raise ValueError(f"init_noise_scale must be a finite number >= 0, got {init_noise_scale}")
        self.render_mode = render_mode
        self.init_noise_scale = float(init_noise_scale)
        self.control_dt = 1.0 / control_hz
        self.camera_noise = camera_noise
        self.odometry_noise = np.asarray(odometry_noise, dtype=np.float64)
        self.render_birdseye = render_birdseye
        if corn_lod_distance is not None and not corn_lod_distance > 0:
            raise ValueError(f"corn_lod_distance must be > 0 (m) or None, got {corn_lod_distance}")
        self.corn_lod_distance = corn_lod_distance
        self.frustum_culling = frustum_culling
        self.state_features = _state_features(state_features)
        self.state_names = state_names(self.state_features)
        self._lidar_features = tuple(f for f in self.state_features if f in LIDAR_FEATURES)
        self.lidar_clutter = lidar_levels.lidar_clutter(lidar_clutter)
        self.metadata = {**self.metadata, "render_fps": control_hz}

        pixels: dict[str, spaces.Space] = {
            c.name: spaces.Box(0, 255, (*c.shape, 3), np.uint8) for c in self.cameras
        }
        self.observation_space = spaces.Dict(
            {
                **({"pixels": spaces.Dict(pixels)} if pixels else {}),
                "agent_pos": spaces.Box(-np.inf, np.inf, (len(self.state_names),), np.float32),
            }
        )
        self.action_space: spaces.Box = spaces.Box(
            np.array([-V_MAX, -OMEGA_MAX], np.float32), np.array([V_MAX, OMEGA_MAX], np.float32)
        )
        self.world: World | None = None
        self.data: mujoco.MjData | None = None
        self.task: Task | None = None
        self.rules: RowTurnRules | None = None
        self._rig: CameraRig | None = None
        self.lidar: Lidar | None = None
        """The 2-D lidar, when the state holds it."""
        self._images: list[np.ndarray] = []
        self._birdseye_plan: np.ndarray | None = None
        """Without cameras, the episode's bird's-eye map before the robot: drawn once, copied per frame."""
        self.task_description = ""

    # -- gymnasium API ----------------------------------------------------------------------------------

    @property
    def field(self) -> Field:
        return self._world.field

    @property
    def _world(self) -> World:
        return require(self.world, "env.world")

    @property
    def _data(self) -> mujoco.MjData:
        return require(self.data, "env.data")

    @property
    def _task(self) -> Task:
        return require(self.task, "env.task")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        options = self._reset_options(options)
        direction, skip, init = self._draw_goal(options, rng)
        field = generate_field(self.field_config, rng)
        task = Task(self._draw_start_lane(options, field, direction, skip, rng), direction, skip)
        self.rules = RowTurnRules(field, task, self.control_dt)  # validates the task against the field
        self.task, self.task_description = task, task.describe()
        self.initial_condition = init
        self.world = build_world(
            field,
            rng,
            cameras=self.cameras,
            birdseye_size=2 * max((c.height for c in self.cameras), default=0),
            lod_distance=self.corn_lod_distance,
        )
        self.data = mujoco.MjData(self.world.model)
        self._birdseye_plan = None
        self._v_index, self._omega_index = velocity_indices(self.world.model)
        self.lidar = Lidar(self.world.model, self.lidar_clutter) if self._lidar_features else None
        self._randomise_appearance(self.world.model, rng)
        self._place_robot(*self._initial_pose(field, task, init, rng))
        self._substeps = max(1, round(self.control_dt / self.world.model.opt.timestep))
        self._last_touch = np.full(len(field.plants), -np.inf)
        self._contacts = 0
        self._distance = 0.0
        self._last_xy = self.data.qpos[:2].copy()
        self._trajectory = [self.pose]
        self._reset_proprioception(self.initial_pose[2], rng)
        if self.lidar is not None:
            self.lidar.place_weeds(field, rng)  # last, so a level changes nothing else of the episode
        status = self.rules.reset(*self.pose[:2])
        return self._observation(), self._info(status, in_contact=False)

    def step(self, action):
        command = self._validated(action)
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        model, data = self.world.model, self.data
        v, omega = command
        data.ctrl[:] = wheel_speeds(v, omega)
        in_contact = False
        for _ in range(self._substeps):
            mujoco.mj_step(model, data)
            in_contact |= self._update_contacts()
        self._dead_reckon(model.opt.timestep * self._substeps)
        pose = self.pose
        self._distance += float(np.linalg.norm(pose[:2] - self._last_xy))
        self._last_xy = pose[:2].copy()
        self._trajectory.append(pose)
        status = self.rules.update(*pose, command_speed=float(v))
        terminated = status.success or status.failure is not None
        reward = 1.0 if status.success else 0.0
        return self._observation(), reward, terminated, False, self._info(status, in_contact, command)

    def render(self) -> np.ndarray | None:
        """The cameras side by side (`VIEW_ORDER`'s left, front, right first, then the rig's others) at
        one height, with a bird's-eye view on the right; without cameras, the bird's-eye map alone,
        drawn without rendering."""
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        if not self.cameras:
            return self.birdseye(VIEW_HEIGHT)
        names = [c.name for c in self.cameras]
        order = [n for n in VIEW_ORDER if n in names] + [n for n in names if n not in VIEW_ORDER]
        images = [self._images[names.index(n)] for n in order]
        height = max(img.shape[0] for img in images)
        height *= max(1, VIEW_HEIGHT // height)
        cams = np.concatenate(
            [
                cv2.resize(
                    img,
                    (round(img.shape[1] * height / img.shape[0]), height),
                    interpolation=cv2.INTER_NEAREST,
                )
                for img in images
            ],
            axis=1,
        )
        if self.render_birdseye:
            cams = np.concatenate([cams, self.birdseye(height)], axis=1)
        return cams

    def close(self) -> None:
        if self._rig is not None:
            self._rig.close()
            self._rig = None

    @property
    def image_size(self) -> tuple[int, int]:
        """The (height, width) every camera shares ((0, 0) without cameras); ValueError if their sizes
        differ."""
        sizes = {c.shape for c in self.cameras} or {(0, 0)}
        if len(sizes) > 1:
            raise ValueError(
                f"the cameras' image sizes differ ({sorted(sizes)}); raw episodes and datasets hold one"
                " image size: give every camera the same height and width"
            )
        return sizes.pop()

    @property
    def camera_hfov_deg(self) -> float | None:
        """The horizontal field of view (degrees) every camera shares, or None if they differ."""
        fovs = {c.hfov_deg for c in self.cameras}
        return fovs.pop() if len(fovs) == 1 else None

    # -- privileged state ---------------------------------------------------------------------------------

    @property
    def pose(self) -> np.ndarray:
        """True ``[x, y, yaw]`` of the robot's base."""
        q = self._data.qpos
        yaw = np.arctan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
        return np.array([q[0], q[1], yaw])

    @property
    def velocity(self) -> np.ndarray:
        """True body-frame ``[v, omega]``."""
        sensors = self._data.sensordata
        return np.array([sensors[self._v_index], sensors[self._omega_index]])

    @property
    def trajectory(self) -> np.ndarray:
        """(T, 3) poses since reset."""
        return np.array(self._trajectory)

    def birdseye(self, size: int) -> np.ndarray:
        """A top-down view of the headland end of the field: plants as green dots, the target lane
        shaded, the robot rendered (without cameras: the ground plain and the robot's footprint drawn, no
        GL) and its trajectory in red."""
        f = self.field
        half = 0.5 * max(f.row_y[-1] - f.row_y[0] + 1.0, 5.0)
        centre = np.array([f.headland_x - half + 1.5, 0.5 * (f.row_y[0] + f.row_y[-1]), 0.0])
        scale = size / (2 * half)

        def px(xy: np.ndarray) -> np.ndarray:  # world (x, y) -> image (col, row); +x up, +y left
            return np.column_stack(
                [size / 2 - (xy[:, 1] - centre[1]) * scale, size / 2 - (xy[:, 0] - centre[0]) * scale]
            ).astype(np.int32)

        if self.cameras:
            fovy = self._world.model.vis.global_.fovy
            distance = half / np.tan(np.deg2rad(fovy) / 2)
            img = self._camera_rig().render_birdseye(self._world.model, self.data, centre, distance, size)
            if img.shape[0] != size:
                img = cv2.resize(img, (size, size), interpolation=cv2.INTER_LINEAR)
            img = self._draw_plan(img, px, scale)
        else:  # nothing under the robot moves: the map is drawn once an episode
            if self._birdseye_plan is None or self._birdseye_plan.shape[0] != size:
                soil = np.full((size, size, 3), SOIL_RGB, np.uint8)
                self._birdseye_plan = self._draw_plan(soil, px, scale)
            img = self._birdseye_plan.copy()
        cv2.polylines(img, [px(self.trajectory[:, :2])], False, (230, 40, 40), max(1, size // 200))
        if not self.cameras:  # the chassis box seen from above
            model, data = self._world.model, self._data
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
            corners = np.array([[1, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]]) * model.geom_size[g]
            corners = corners @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            cv2.fillPoly(img, [px(corners[:, :2])], (230, 230, 230))
        return img

    # -- internals ----------------------------------------------------------------------------------------

    def _draw_plan(self, img: np.ndarray, px: Callable[[np.ndarray], np.ndarray], scale: float) -> np.ndarray:
        """The target lane's end shaded and the plants as green dots on ``img`` (``px``: world (x, y) to
        pixels, ``scale`` pixels a metre)."""
        f, lane = self.field, self._task.target_lane
        x1 = f.lane_end_x(lane)
        corners = px(np.array([[x1 - 2.0, f.row_y[lane] + 0.1], [x1, f.row_y[lane + 1] - 0.1]]))
        overlay = img.copy()
        cv2.rectangle(overlay, tuple(corners[0]), tuple(corners[1]), (255, 200, 0), -1)
        img = cv2.addWeighted(overlay, 0.4, img, 0.6, 0)
        radius = max(1, round(0.03 * scale))
        for c, r in zip(
            px(f.plants.xy), np.clip(f.plants.height * 0.02 * scale, radius, 3 * radius), strict=True
        ):
            cv2.circle(img, tuple(c), int(r), (40, 150, 40), -1)
        return img

    def _validated(self, action) -> np.ndarray:
        try:
            a = np.asarray(action)
            real = a.dtype.kind in "iuf"  # complex would lose its imaginary part; bool and str are no speeds
        except ValueError:  # ragged nested lists
            real = False
        if not real:
            raise ValueError(f"action must be a real numeric array of shape (2,) [v, omega], got {action!r}")
        a = a.astype(np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) [v, omega], got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return np.clip(a, self.action_space.low, self.action_space.high)

    def _camera_rig(self) -> CameraRig:
        if self._rig is None:
            self._rig = CameraRig(self.cameras)
        return self._rig

    # -- reset, piece by piece (the draws stay in this order: a seed's episode depends on it) -----------

    @staticmethod
    def _reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
        # LeRobot's rollout passes its own options (``lerobot_new_rollout``); they are not ours.
        options = {k: v for k, v in (options or {}).items() if not k.startswith("lerobot_")}
        unknown = set(options) - {"direction", "rows_to_skip", "start_lane", "initial_condition"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}")
        return options

    def _draw_goal(self, options: dict[str, Any], rng: np.random.Generator) -> tuple[str, int, str]:
        """(direction, rows to skip, initial condition) drawn from the options' or the env's choices."""
        directions = _choices("direction", options.get("direction", self._directions), DIRECTIONS)
        skips = _choices("rows_to_skip", options.get("rows_to_skip", self._skips), ROWS_TO_SKIP)
        inits = _choices(
            "initial_condition", options.get("initial_condition", self._inits), INITIAL_CONDITIONS
        )
        direction = directions[int(rng.integers(len(directions)))]
        skip = int(skips[int(rng.integers(len(skips)))])
        return direction, skip, inits[int(rng.integers(len(inits)))]

    def _draw_start_lane(
        self, options: dict[str, Any], field: Field, direction: str, skip: int, rng: np.random.Generator
    ) -> int:
        lanes: Sequence[int] | None = (
            _start_lanes(options["start_lane"], field.num_lanes)
            if "start_lane" in options
            else self._start_lanes
        )
        if lanes is None:
            lanes = valid_start_lanes(field.num_lanes, direction, skip)
            if not lanes:
                raise ValueError(
                    f"no start lane allows turn {direction}, skip {skip} in {field.num_lanes} lanes"
                )
        return lanes[int(rng.integers(len(lanes)))]

    def _place_robot(self, x: float, y: float, yaw: float) -> None:
        """Put the robot at (x, y, yaw), let it settle on its wheels and restart the clock."""
        model = self._world.model
        self._data.qpos[:3] = [x, y, 0.01]
        self._data.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        mujoco.mj_forward(model, self.data)
        mujoco.mj_step(model, self.data, nstep=round(SETTLE_S / model.opt.timestep))
        self._data.time = 0.0
        self.initial_pose = np.array([x, y, yaw])

    def _reset_proprioception(self, yaw: float, rng: np.random.Generator) -> None:
        """This episode's IMU and odometry errors (see `STATE_FEATURES`)."""
        self._heading = yaw + rng.normal(0.0, HEADING_INIT_NOISE)
        self._gyro_bias = rng.normal(0.0, GYRO_BIAS)
        self._odometry_scale = 1.0 + rng.normal(0.0, ODOMETRY_SCALE_ERROR)
        self._odometry_xy = np.zeros(2)

    def _randomise_appearance(self, model: mujoco.MjModel, rng: np.random.Generator) -> None:
        a = APPEARANCE
        sun = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "sun")
        elevation = rng.uniform(*np.deg2rad(a.sun_elevation_deg))
        azimuth = rng.uniform(0, 2 * np.pi)
        model.light_dir[sun] = -np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        warmth = rng.uniform(*a.sun_warmth)
        model.light_diffuse[sun] = rng.uniform(*a.sun_intensity) * np.array([1.0 + warmth, 1.0, 1.0 - warmth])
        model.vis.headlight.ambient[:] = rng.uniform(*a.ambient)
        if self.camera_noise:  # exposure and white balance per episode, sensor noise per frame
            gain = rng.uniform(*a.exposure_gain) * rng.uniform(*a.white_balance_gain, 3)
            self._lut = np.clip(np.arange(256)[None, :, None] * gain, 0, 255).astype(np.uint8)  # (1, 256, 3)
            # One draw for all cameras, split per camera and bank entry (none kept without cameras).
            sizes = [c.height * c.width * 3 for c in self._noise_rig]
            noise = rng.standard_normal((NOISE_BANK, sum(sizes)), np.float32) * rng.uniform(
                *a.sensor_noise_std
            )
            parts = np.split(noise.astype(np.int16), np.cumsum(sizes)[:-1], axis=1)
            self._noise = [
                [p.reshape(*c.shape, 3) for p, c in zip(bank, self.cameras, strict=False)]
                for bank in zip(*parts, strict=True)
            ]

    def _initial_pose(
        self, field: Field, task: Task, init: str, rng: np.random.Generator
    ) -> tuple[float, ...]:
        pose, s = START_POSES[init], self.init_noise_scale
        back = rng.uniform(*pose.back_from_row_end)
        lateral = min(pose.lateral_half_width * s, MAX_LATERAL_OFFSET)
        yaw = np.deg2rad(pose.yaw_half_width_deg) * s
        return (
            float(field.lane_end_x(task.start_lane) - back),
            float(field.lane_y[task.start_lane] + rng.uniform(-lateral, lateral)),
            float(rng.uniform(-yaw, yaw)),
        )

    def _update_contacts(self) -> bool:
        """Track stalk contacts after one physics step; True if any stalk is touched."""
        d, n = self._data, len(self._last_touch)
        if not d.ncon:
            return False
        ids = d.contact.geom[: d.ncon].ravel() - self._world.plant_geom0
        ids = ids[(ids >= 0) & (ids < n)]
        if not len(ids):  # the usual case: only the wheels touch the ground
            return False
        touching = np.unique(ids)
        self._contacts += int(np.sum(d.time - self._last_touch[touching] > CONTACT_GAP_S))
        self._last_touch[touching] = d.time
        return bool(len(touching))

    def _observation(self) -> dict[str, Any]:
        images: list[np.ndarray] = []
        if self.cameras:
            corn = self._world.corn
            corn.update(self._world.model, self._data.qpos[:2])
            cullable = (corn.geoms.ravel(), corn.corners) if self.frustum_culling else None
            images = self._camera_rig().render(self._world.model, self.data, cullable)
        self._images = images
        rng = self.np_random
        if self.camera_noise:
            bank = self._noise[int(rng.integers(NOISE_BANK))]
            images = [
                np.clip(cv2.LUT(img, self._lut).astype(np.int16) + noise, 0, 255).astype(np.uint8)
                for img, noise in zip(images, bank, strict=True)
            ]
        self._measured = self.velocity + rng.normal(0.0, 1.0, 2) * self.odometry_noise
        target_dy = self._task.target_offset(self.field.config.row_spacing)
        parts = {
            "velocity": self._measured,
            "heading": [self._heading],
            "displacement": self._odometry_xy,
            "goal": [float(self._task.turn_sign), float(self._task.rows_to_skip)],
            "goal_offset": [target_dy - self._odometry_xy[1]],
        }
        if self.lidar is not None:
            parts.update(self.lidar.features(self._world.model, self.data, rng, self._lidar_features))
        state = np.concatenate([parts[f] for f in self.state_features]).astype(np.float32)
        if not self.cameras:
            return {"agent_pos": state}
        return {
            "pixels": {c.name: img for c, img in zip(self.cameras, images, strict=True)},
            "agent_pos": state,
        }

    def _dead_reckon(self, dt: float) -> None:
        """Advance the IMU heading and the odometry position by one control step of ``dt`` s."""
        v, omega = self._measured
        heading = self._heading + 0.5 * (omega + self._gyro_bias) * dt  # midpoint of the step
        self._odometry_xy = self._odometry_xy + self._odometry_scale * v * dt * np.array(
            [np.cos(heading), np.sin(heading)]
        )
        self._heading += (omega + self._gyro_bias) * dt

    def _info(self, status, in_contact: bool, command: np.ndarray | None = None) -> dict[str, Any]:
        termination = "success" if status.success else (status.failure or "")
        return {
            "is_success": bool(status.success),
            "phase": PHASE_NAMES[Phase(status.phase)],
            "lane": int(status.lane),
            "pose": self.pose,
            "velocity": self.velocity,
            "command": np.zeros(2) if command is None else command,
            "contacts": int(self._contacts),
            "plants_hit": int(np.isfinite(self._last_touch).sum()),
            "in_contact": bool(in_contact),
            "distance": float(self._distance),
            "termination": termination,
            "task": self.task_description,
        }
