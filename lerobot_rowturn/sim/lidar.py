"""The robot's 2-D lidar (a Hokuyo UST-10LX at the MJCF's ``lidar`` site, as on the paper's robot).

A scan is `LIDAR_BEAMS` horizontal rays in the robot's frame, cast with `mujoco.mj_multiRay` against the
collision geoms (group 3): the stalks, the ground (the site moves with the chassis, so a pitched or rolled
scan can hit a bump) and nothing of the robot itself.
The state holds each of `constants.LIDAR_SECTORS` equal sectors, right to left, reduced to one value:
its nearest return (``lidar``) or its median one (``lidar_median``), or the scan's bird's-eye grid
(``lidar_grid``, `lidar_grid.occupancy_grid`), `constants.LIDAR_FEATURES`.

How much else the scan meets is a named level of `LIDAR_CLUTTER` (docs/lidar.md). ``clean``, the env's
default, sees stalks and ground only, with range noise, as before the levels existed. ``realistic`` also
sees what a real under-canopy scan at 0.24 m meets: the corn's drawn leaves where they cross the scan
plane (rays cast against the visual leaf meshes, which do not collide), sparse weeds in the lanes, beams
that return nothing and spurious short returns (dust, insects, mixed pixels).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from lerobot_rowturn.constants import LIDAR_FEATURES, LIDAR_FOV_DEG, LIDAR_RANGE, LIDAR_SECTORS
from lerobot_rowturn.lidar_grid import occupancy_grid
from lerobot_rowturn.sim.field import Field
from lerobot_rowturn.sim.render import CORN_GROUP

SITE = "lidar"
LIDAR_NOISE = 0.02
"""Standard deviation (m) of each beam's range noise (the UST-10LX: +-40 mm accuracy)."""
BEAMS_PER_SECTOR = 15
LIDAR_BEAMS = LIDAR_SECTORS * BEAMS_PER_SECTOR
_HALF_FOV = np.deg2rad(LIDAR_FOV_DEG) / 2
BEAM_ANGLES = -_HALF_FOV + (np.arange(LIDAR_BEAMS) + 0.5) * (2 * _HALF_FOV / LIDAR_BEAMS)
"""Each beam's angle (rad, 0 ahead, positive to the left): the centres of equal steps, right to left."""
COLLISION_GROUP = 3
LEAF_CLEARANCE = (0.30, 0.20)
"""Half length and half width (m) of the box about the robot's centre, in its frame, in which it has
pushed the leaves aside (its bumper is 0.26 x 0.11 m, its wheels reach out to 0.16 m): the drawn leaves do
not bend, so a leaf hit inside it is not seen."""

Range = tuple[float, float]


@dataclass(frozen=True)
class LidarClutter:
    """One level of the scan's realism: what it meets besides the stalks and ground, and how it errs.

    All zero is the clean scan. Probabilities are per beam and per scan.
    """

    leaf_return: float = 0.0
    """Probability that a beam meeting a leaf (the corn's drawn leaf meshes, `corn`) returns from it; it
    otherwise passes on to what lies behind (a leaf edge-on, fluttering or translucent). 0: leaves unseen."""
    weed_density: float = 0.0
    """Weeds per m^2 of lane, placed per field (Poisson), each an upright cylinder."""
    weed_radius: Range = (0.01, 0.04)
    """Radius (m) of a weed's cylinder, uniform."""
    weed_height: Range = (0.1, 0.6)
    """Height (m) of a weed, uniform: those below the scan plane are not seen."""
    weed_row_margin: float = 0.08
    """Weeds stand at least this far (m) from a row's line (the rows are cultivated and sprayed)."""
    dropout: float = 0.0
    """Probability that a beam with a return reads none (``LIDAR_RANGE``): grazing incidence, dark or wet
    surfaces, sunlight."""
    spurious: float = 0.0
    """Probability that a beam reads a spurious return at a uniform range in `spurious_range` (or its
    true one, where that is nearer): dust, insects, pollen, mixed pixels at edges."""
    spurious_range: Range = (0.06, 1.5)
    """The UST-10LX's ranges start at 0.06 m."""

    def __post_init__(self) -> None:
        for name in ("leaf_return", "dropout", "spurious"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"LidarClutter.{name} must be a probability in [0, 1]")
        if not self.weed_density >= 0 or not self.weed_row_margin >= 0:
            raise ValueError("LidarClutter.weed_density and weed_row_margin must be >= 0")
        for name in ("weed_radius", "weed_height", "spurious_range"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"LidarClutter.{name} must be an increasing (low, high) pair >= 0")

    @property
    def clean(self) -> bool:
        """Whether this level adds nothing to the stalks, the ground and the range noise."""
        return self.leaf_return == 0 and self.weed_density == 0 and self.dropout == 0 and self.spurious == 0


LIDAR_CLUTTER: dict[str, LidarClutter] = {
    "clean": LidarClutter(),
    # Rates: docs/lidar.md says which come from the papers and which are engineering estimates.
    "realistic": LidarClutter(
        leaf_return=0.8,
        weed_density=0.3,
        dropout=0.03,
        spurious=0.005,
    ),
}
"""The named levels of `LidarClutter`, the one home of their parameters."""
DEFAULT_LIDAR_CLUTTER = "clean"
"""The env's level: ``clean`` keeps every existing recipe's scans as they were; recipes opt in."""

# What gave each beam's measured range (`Lidar.sources`).
NO_RETURN, STALK_OR_GROUND, LEAF, WEED, SPURIOUS, DROPPED = range(6)


def reduce_scan(beams: np.ndarray, feature: str) -> np.ndarray:
    """A scan's ranges (..., `LIDAR_BEAMS`), right to left, reduced to the lidar ``feature``
    (`constants.LIDAR_FEATURES`): each sector's value (..., `LIDAR_SECTORS`) or the grid's cells."""
    reduction = LIDAR_FEATURES[feature]
    if reduction == "grid":
        return occupancy_grid(
            BEAM_ANGLES, beams, np.asarray(beams) < LIDAR_RANGE, LIDAR_FOV_DEG / LIDAR_BEAMS
        )
    sectors = np.asarray(beams).reshape(*np.shape(beams)[:-1], LIDAR_SECTORS, BEAMS_PER_SECTOR)
    return sectors.min(axis=-1) if reduction == "nearest" else np.median(sectors, axis=-1)


def lidar_clutter(level: str | LidarClutter) -> LidarClutter:
    """The `LidarClutter` of a level's name (or the level itself); an unknown name raises `ValueError`."""
    if isinstance(level, LidarClutter):
        return level
    if level not in LIDAR_CLUTTER:
        raise ValueError(f"unknown lidar_clutter {level!r}; choose one of {sorted(LIDAR_CLUTTER)}")
    return LIDAR_CLUTTER[level]


def lidar_clutter_record(clutter: LidarClutter) -> str | dict[str, Any]:
    """How a raw episode records its lidar's level: the name of a `LIDAR_CLUTTER` level, else its
    parameters."""
    names = [name for name, level in LIDAR_CLUTTER.items() if level == clutter]
    return names[0] if names else asdict(clutter)


class Lidar:
    """Casts the scan of one model's lidar; `features` gives the state's lidar features."""

    def __init__(self, model: mujoco.MjModel, clutter: str | LidarClutter = DEFAULT_LIDAR_CLUTTER) -> None:
        self._site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SITE)
        if self._site < 0:
            raise ValueError(f"the robot's MJCF has no site {SITE!r} for the lidar")
        self._body = int(model.site_bodyid[self._site])
        self.clutter = lidar_clutter(clutter)
        self._local = np.stack([np.cos(BEAM_ANGLES), np.sin(BEAM_ANGLES), np.zeros(LIDAR_BEAMS)], axis=1)
        # Where a beam leaves `LEAF_CLEARANCE` (its range there), from the site's place in its body.
        offset, half_extent = model.site_pos[self._site][:2], np.array(LEAF_CLEARANCE)
        with np.errstate(divide="ignore"):
            exits = (np.sign(self._local[:, :2]) * half_extent - offset) / self._local[:, :2]
        self._leaf_clear = np.min(np.where(exits > 0, exits, np.inf), axis=1)
        self._groups = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._groups[COLLISION_GROUP] = 1
        self._leaf_groups = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._leaf_groups[CORN_GROUP] = 1
        self.hit_geoms = np.zeros(LIDAR_BEAMS, np.int32)
        """The geom each beam of the last scan hit, -1 where none."""
        self._dist = np.zeros(LIDAR_BEAMS)
        self.weeds = np.zeros((0, 4))
        """(n, 4) x, y, radius, height of this field's weeds (`place_weeds`)."""
        self.sources: np.ndarray = np.zeros(LIDAR_BEAMS, np.int8)
        """What gave each beam of the last measured scan its range: `NO_RETURN`, `STALK_OR_GROUND`,
        `LEAF`, `WEED`, `SPURIOUS` or `DROPPED`."""

    def place_weeds(self, field: Field, rng: np.random.Generator) -> None:
        """Draw this field's weeds from ``rng``, uniformly over its lanes (each lane up to where it opens
        onto the headland, `weed_row_margin` clear of its rows); a level without weeds draws nothing."""
        c = self.clutter
        if c.weed_density == 0:
            self.weeds = np.zeros((0, 4))
            return
        width = np.diff(field.row_y) - 2 * c.weed_row_margin
        length = np.array([field.lane_end_x(j) for j in range(field.num_lanes)])
        area = np.maximum(width, 0) * length
        n = int(rng.poisson(c.weed_density * area.sum()))
        lane = rng.choice(field.num_lanes, size=n, p=area / area.sum())
        x = rng.uniform(0.0, 1.0, n) * length[lane]
        y = field.row_y[lane] + c.weed_row_margin + rng.uniform(0.0, 1.0, n) * width[lane]
        self.weeds = np.column_stack([x, y, rng.uniform(*c.weed_radius, n), rng.uniform(*c.weed_height, n)])

    def _directions(self, data: mujoco.MjData) -> np.ndarray:
        return self._local @ data.site_xmat[self._site].reshape(3, 3).T

    def _cast(self, model: mujoco.MjModel, data: mujoco.MjData, groups: np.ndarray) -> np.ndarray:
        mujoco.mj_multiRay(
            model,
            data,
            data.site_xpos[self._site],
            self._directions(data).ravel(),
            groups,
            1,
            self._body,
            self.hit_geoms,
            self._dist,
            None,
            LIDAR_BEAMS,
            LIDAR_RANGE,
        )
        return np.where(self.hit_geoms >= 0, np.minimum(self._dist, LIDAR_RANGE), LIDAR_RANGE)

    def scan(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """True range (m) of every beam to the stalks and ground, right to left, `LIDAR_RANGE` where
        nothing is hit."""
        return self._cast(model, data, self._groups)

    def leaf_scan(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """True range (m) of every beam to the corn's drawn meshes (its leaves, where they cross the scan
        plane: the drawn stalks lie inside the colliders), `LIDAR_RANGE` where none is met. Leaves
        `hit_geoms` holding the corn pieces hit."""
        return self._cast(model, data, self._leaf_groups)

    def weed_scan(self, data: mujoco.MjData) -> np.ndarray:
        """True range (m) of every beam to this field's weeds (`place_weeds`), `LIDAR_RANGE` where none
        is met: a ray against each weed's upright cylinder, between the ground and its top."""
        if not len(self.weeds):
            return np.full(LIDAR_BEAMS, LIDAR_RANGE)
        origin, beams = data.site_xpos[self._site], self._directions(data)
        rel = self.weeds[:, :2] - origin[:2]  # (W, 2)
        d = beams[:, :2]  # (B, 2)
        a = np.sum(d**2, 1)[:, None]
        b = -2 * d @ rel.T
        c = np.sum(rel**2, 1)[None, :] - self.weeds[:, 2] ** 2
        disc = b**2 - 4 * a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        z = origin[2] + t * beams[:, 2:3]
        t = np.where((t > 0) & (z >= 0) & (z <= self.weeds[:, 3][None, :]), t, np.inf)
        return np.minimum(t.min(axis=1), LIDAR_RANGE)

    def measure(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> np.ndarray:
        """The measured range (m) of every beam at this `clutter` level, right to left, in [0,
        `LIDAR_RANGE`]; what gave each is in `sources`.

        Clean: the true ranges with `LIDAR_NOISE` on every return. Otherwise, in this order: a beam
        meeting a leaf before a stalk, outside `LEAF_CLEARANCE`, returns from it with probability
        `leaf_return`; weeds shorten what
        they stand in front of; a return drops out with probability `dropout`; the range noise; a
        spurious return, with probability `spurious`, reads short. A scan draws the same numbers from
        ``rng`` whatever it meets.
        """
        ranges = self.scan(model, data)
        hit = ranges < LIDAR_RANGE
        c = self.clutter
        if c.clean:
            self.sources = np.where(hit, STALK_OR_GROUND, NO_RETURN).astype(np.int8)
            noisy = np.where(hit, ranges + rng.normal(0.0, LIDAR_NOISE, LIDAR_BEAMS), LIDAR_RANGE)
            return np.clip(noisy, 0.0, LIDAR_RANGE)
        sources = np.where(hit, STALK_OR_GROUND, NO_RETURN)
        leaf_kept = rng.uniform(size=LIDAR_BEAMS) < c.leaf_return
        dropped = rng.uniform(size=LIDAR_BEAMS) < c.dropout
        noise = rng.normal(0.0, LIDAR_NOISE, LIDAR_BEAMS)
        spurious = rng.uniform(size=LIDAR_BEAMS) < c.spurious
        short = rng.uniform(*c.spurious_range, LIDAR_BEAMS)
        if c.leaf_return > 0:
            leaves = self.leaf_scan(model, data)
            use = leaf_kept & (leaves < ranges) & (leaves > self._leaf_clear)
            ranges, sources = np.where(use, leaves, ranges), np.where(use, LEAF, sources)
        weeds = self.weed_scan(data)
        use = weeds < ranges
        ranges, sources = np.where(use, weeds, ranges), np.where(use, WEED, sources)
        dropped &= ranges < LIDAR_RANGE
        hit = (ranges < LIDAR_RANGE) & ~dropped
        noisy = np.where(hit, ranges + noise, LIDAR_RANGE)
        spurious &= short < noisy
        noisy = np.where(spurious, short, noisy)
        sources = np.where(dropped, DROPPED, sources)
        self.sources = np.where(spurious, SPURIOUS, sources).astype(np.int8)
        return np.clip(noisy, 0.0, LIDAR_RANGE)

    def features(
        self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator, features: tuple[str, ...]
    ) -> dict[str, np.ndarray]:
        """One measured scan (`measure`) reduced to each of the lidar ``features`` (`reduce_scan`)."""
        beams = self.measure(model, data, rng)
        return {feature: reduce_scan(beams, feature) for feature in features}
