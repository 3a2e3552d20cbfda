"""The robot's 2-D lidar (a Hokuyo UST-10LX at the MJCF's ``lidar`` site, as on the paper's robot).

A scan is `LIDAR_BEAMS` horizontal rays in the robot's frame, cast with `mujoco.mj_multiRay` against the
collision geoms (group 3): the stalks, the ground (a pitched scan can hit a bump) and nothing of the robot
itself. The corn's leaves are drawn but not collided; at 0.24 m the scan plane is below most of them.
The state holds the nearest return of each of `constants.LIDAR_SECTORS` equal sectors, right to left:
the usual way to shrink a scan for a learner (a single beam sees through the gaps between stalks).
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_rowturn.constants import LIDAR_FOV_DEG, LIDAR_RANGE, LIDAR_SECTORS

SITE = "lidar"
LIDAR_NOISE = 0.02
"""Standard deviation (m) of each beam's range noise (the UST-10LX: +-40 mm accuracy)."""
BEAMS_PER_SECTOR = 15
LIDAR_BEAMS = LIDAR_SECTORS * BEAMS_PER_SECTOR
COLLISION_GROUP = 3


class Lidar:
    """Casts the scan of one model's lidar; `sectors` gives the state entries."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self._site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SITE)
        if self._site < 0:
            raise ValueError(f"the robot's MJCF has no site {SITE!r} for the lidar")
        self._body = int(model.site_bodyid[self._site])
        half = np.deg2rad(LIDAR_FOV_DEG) / 2
        # Beam centres of equal sectors, right (-half) to left (+half).
        angles = -half + (np.arange(LIDAR_BEAMS) + 0.5) * (2 * half / LIDAR_BEAMS)
        self._local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
        self._groups = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._groups[COLLISION_GROUP] = 1
        self.hit_geoms = np.zeros(LIDAR_BEAMS, np.int32)
        """The geom each beam of the last scan hit, -1 where none."""
        self._dist = np.zeros(LIDAR_BEAMS)

    def scan(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """True range (m) of every beam, right to left, `LIDAR_RANGE` where nothing is hit."""
        rotation = data.site_xmat[self._site].reshape(3, 3)
        directions = self._local @ rotation.T
        mujoco.mj_multiRay(
            model,
            data,
            data.site_xpos[self._site],
            directions.ravel(),
            self._groups,
            1,
            self._body,
            self.hit_geoms,
            self._dist,
            None,
            LIDAR_BEAMS,
            LIDAR_RANGE,
        )
        return np.where(self.hit_geoms >= 0, np.minimum(self._dist, LIDAR_RANGE), LIDAR_RANGE)

    def sectors(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> np.ndarray:
        """The measured scan (range noise on every return) reduced to each sector's nearest return."""
        ranges = self.scan(model, data)
        hit = ranges < LIDAR_RANGE
        noisy = np.where(hit, ranges + rng.normal(0.0, LIDAR_NOISE, LIDAR_BEAMS), LIDAR_RANGE)
        return np.clip(noisy, 0.0, LIDAR_RANGE).reshape(LIDAR_SECTORS, BEAMS_PER_SECTOR).min(axis=1)
