"""Layer 0: the facts that several layers share, with no imports, so that every layer may use them."""

CAMERAS = ("front", "left", "right")
"""The paper's (and a real Terrasentia's) cameras: those of the default camera rig (`envs.cameras`), in
the order of the env's ``pixels`` and the raw episodes' videos."""
VIEW_ORDER = ("left", "front", "right")
"""The cameras side by side as a person looks through them (`env.render`, the teleop window, docs)."""
IMAGE_SIZE = (96, 128)
"""Default camera image (height, width) in pixels, in the env, the stages and the LeRobot config."""
IMAGE_SIZE_RANGE = (16, 1024)
"""The smallest and largest camera image height or width (pixels) the env renders."""
CAMERA_HFOV_DEG = 90.0
"""Default horizontal field of view (degrees) of a camera (63 in the paper's simulator)."""
DIRECTIONS = ("left", "right")
ROWS_TO_SKIP = (0, 1, 2, 3)
"""The rows a turn may skip: 0 (into the next lane) to 3."""
INITIAL_CONDITIONS = ("in_row", "row_end")
"""The paper's two start poses: 3.5-4 m inside the start row, or at its end (`sim.variation`)."""
CONTROL_HZ = 10
"""Default control rate (Hz): the env's steps, the raw episodes' and the datasets' frames."""
MAX_EPISODE_STEPS = 300
"""30 s at 10 Hz: a skip-one turn at 0.5 m/s takes about 20 s."""
RANDOM = "random"
"""The value of a direction or initial condition that draws one per episode (``both``: an older alias)."""
RANDOM_ALIASES = (RANDOM, "both")
ROW_SPACING = 0.76
"""Default distance (m) between two corn rows (30 in), the width of a lane: the generated fields' and a
real field's in the ``goal_offset`` state feature of its bags (`data.bags`)."""
LIDAR_FOV_DEG = 270
"""The 2-D lidar's field of view (degrees), centred on the robot's forward axis."""
LIDAR_SECTORS = 18
"""Equal sectors of the lidar scan, right to left, each reduced to one value of the state."""
LIDAR_RANGE = 10.0
"""The lidar's largest range (m, the UST-10LX's): a sector without a return reads this."""
LIDAR_GRID_X = tuple(round(-1.0 + 0.5 * i, 2) for i in range(11))
"""Edges (m) of the lidar grid's cells (``lidar_grid``) along the robot's forward axis, from the lidar."""
LIDAR_GRID_Y = tuple(round(-2.0 + 0.4 * i, 2) for i in range(11))
"""Edges (m) of the lidar grid's cells across it, right (negative) to left."""
LIDAR_GRID_SHAPE = (len(LIDAR_GRID_X) - 1, len(LIDAR_GRID_Y) - 1)
"""The lidar grid's cells along and across the robot's forward axis."""
STATE_FEATURES: dict[str, tuple[str, ...]] = {
    "velocity": ("v", "omega"),
    "heading": ("heading",),
    "displacement": ("dx", "dy"),
    "lidar": tuple(f"lidar{i}" for i in range(LIDAR_SECTORS)),
    "lidar_median": tuple(f"lidar_median{i}" for i in range(LIDAR_SECTORS)),
    "lidar_grid": tuple(f"lidar_grid{i}" for i in range(LIDAR_GRID_SHAPE[0] * LIDAR_GRID_SHAPE[1])),
    "goal": ("turn_sign", "rows_to_skip"),
    "goal_offset": ("goal_dy",),
}
"""What a robot's state (the env's ``agent_pos``, a dataset's ``observation.state``) can hold, in this
order, and the names of its entries: measured ``[v, omega]``, IMU heading relative to the start row,
odometry displacement in the start row's frame, the 2-D lidar's scan reduced (`LIDAR_FEATURES`), the task,
and the target lane's offset across the rows from the robot by odometry (`sim.env` says how the env
measures them, `data.bags` how a real robot's logs give them)."""
LIDAR_FEATURES = {"lidar": "nearest", "lidar_median": "median", "lidar_grid": "grid"}
"""The state features of the 2-D lidar's scan and how each reduces its beams: per sector, the nearest
return, the usual way to shrink a scan for a learner (a single beam sees through the gaps between stalks,
and one leaf or weed in a sector sets it), or the median return, robust to a few; or a bird's-eye grid
of `LIDAR_GRID_X` x `LIDAR_GRID_Y` cells about the lidar, each holding log(1 + the returns in it), as a
robot's local costmap bins a scan, x-major, each x row right to left (`lidar_grid`, docs/lidar.md)."""
PAPER_STATE = ("velocity",)
"""The paper's state, of `STATE_FEATURES`: the measured body ``[v, omega]``; the default everywhere."""
SOURCE_MPC = "mpc"
"""The MPC expert (``rowturn collect --expert=mpc``, with or without DART noise)."""
SOURCE_TELEOP = "teleop"
"""A person driving the simulated robot (``rowturn teleop``)."""
SOURCE_TELEOP_SYNTHETIC = "teleop_synthetic"
"""The synthetic operator (``rowturn collect --expert=synthetic-teleop``)."""
SOURCE_TELEOP_REAL = "teleop_real"
"""A person driving a real robot, imported from its ROS bags (``rowturn import-bag``)."""
SOURCE_DAGGER = "dagger"
"""A trained policy driving, the MPC's commands recorded as the actions (``rowturn dagger``)."""
SOURCES = (SOURCE_MPC, SOURCE_TELEOP, SOURCE_TELEOP_SYNTHETIC, SOURCE_TELEOP_REAL, SOURCE_DAGGER)
"""What recorded a raw episode: its metadata's ``source``, its folder's prefix and a dataset's
per-episode source. Written into episodes and datasets on disk, so these values stay as they are; which
expert records which is `experts.registry.EXPERTS`."""
OBS_STATE = "observation.state"
OBS_ENV_STATE = "observation.environment_state"
OBS_IMAGES = "observation.images"
"""A camera's key is ``f"{OBS_IMAGES}.{camera}"``."""
ACTION = "action"
"""A LeRobot dataset's and policy's feature keys: LeRobot's own (`lerobot.utils.constants`, which imports
torch; `tests/test_facts.py` ties the two), here so that layers without LeRobot use them too."""
SEGMENTS = {"normal": 0, "perturbation": 1, "crash": 2, "recovery": 3}
"""Per-step label of what a controller was doing (a `Decision`'s ``segment``), stored as its code."""
