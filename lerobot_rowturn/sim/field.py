"""Procedural corn-field layout: rows, plants, headland and cross rows.

The field is pure geometry, drawn from the env's seeded generator; `world.py` turns it into MuJoCo.
Coordinates: rows run along +x from ``x = 0`` to their (staggered) ends; row ``i`` lies at
``y = i * row_spacing``; the headland is at ``x > row ends``; lanes are the gaps between rows, lane ``j``
between rows ``j`` and ``j + 1``. Turning left means towards +y.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from lerobot_rowturn.constants import ROW_SPACING
from lerobot_rowturn.sim.corn import VARIETIES

Range = tuple[float, float]


@dataclass(frozen=True)
class FieldConfig:
    """Parameters of the field generator. Ranges are ``(low, high)`` and drawn uniformly per field."""

    num_rows: int = 7
    row_spacing: float = ROW_SPACING
    row_length: float = 6.0
    """Nominal row length (m); each row is cut to U(row_length - row_end_stagger, row_length)."""
    row_end_stagger: float = 0.4
    plant_spacing: Range = (0.15, 0.19)
    """Mean in-row plant spacing (m) of the field; real stands are 0.15-0.19 m."""
    spacing_jitter: float = 0.2
    """Per-plant spacing variation, as a fraction of the mean (uniform +-)."""
    position_jitter: float = 0.02
    """Radius (m) of the disc in which each plant is displaced from its nominal spot."""
    emergence: Range = (0.85, 1.0)
    """Probability that a seed emerged; each plant is dropped with probability 1 - p."""
    headland_depth: Range = (1.2, 2.0)
    """Distance (m) from the nominal row end to the first cross row."""
    cross_row_prob: float = 0.8
    """Probability that the headland is closed by cross rows."""
    num_cross_rows: int = 3
    plant_height: Range = (0.5, 2.8)
    """Mean plant height (m) of the field, i.e. its growth stage: V6 is about 0.5 m, mature 2-3 m."""
    height_variation: float = 0.12
    """Per-plant height variation, as a fraction of the field mean (uniform +-)."""
    tint: Range = (0.0, 0.35)
    """Field-level leaf tint: 0 deep green .. 1 yellowed/dry."""
    varieties: tuple[str, ...] = tuple(v.name for v in VARIETIES)
    """Corn varieties (see `corn.VARIETIES`) a field picks from, one per field."""
    ground_roughness: float = 0.02
    """Peak height (m) of the ground's bumps."""

    def __post_init__(self) -> None:
        known = {v.name for v in VARIETIES}
        checks = {
            "num_rows must be >= 3": self.num_rows >= 3,
            "row_spacing must be > 0": self.row_spacing > 0,
            "row_end_stagger must be in [0, row_length)": 0 <= self.row_end_stagger < self.row_length,
            "row_length must be >= 3 m": self.row_length >= 3.0,
            "cross_row_prob must be in [0, 1]": 0.0 <= self.cross_row_prob <= 1.0,
            "position_jitter must be >= 0": self.position_jitter >= 0,
            "spacing_jitter must be in [0, 0.9]": 0 <= self.spacing_jitter <= 0.9,
            "ground_roughness must be >= 0": self.ground_roughness >= 0,
            f"varieties must be a non-empty subset of {sorted(known)}": bool(self.varieties)
            and set(self.varieties) <= known,
        }
        for name in ("plant_spacing", "emergence", "headland_depth", "plant_height", "tint"):
            lo, hi = getattr(self, name)
            checks[f"{name} must be an increasing (low, high) pair"] = lo <= hi
        checks["plant_spacing must be > 0.05 m"] = self.plant_spacing[0] > 0.05
        checks["emergence must lie in (0, 1]"] = self.emergence[0] > 0 and self.emergence[1] <= 1
        checks["headland_depth must be > 0"] = self.headland_depth[0] > 0
        failed = [msg for msg, ok in checks.items() if not ok]
        if failed:
            raise ValueError("invalid FieldConfig: " + "; ".join(failed))


PRESETS: dict[str, FieldConfig] = {
    "default": FieldConfig(),
    # The paper's Gazebo generator (terra_worlds/scripts/create_env_random_v2.py).
    "paper": FieldConfig(
        row_length=5.0,
        row_end_stagger=0.5,
        plant_spacing=(0.3048, 0.3048),
        spacing_jitter=0.0,
        position_jitter=0.02,
        emergence=(0.75, 1.0),
        headland_depth=(0.76, 0.76),
        cross_row_prob=0.9,
        plant_height=(2.0, 2.5),
        height_variation=0.05,
        tint=(0.0, 0.2),
        ground_roughness=0.01,
    ),
}


def make_field_config(preset: str = "default", **overrides: object) -> FieldConfig:
    """A preset with some parameters replaced; unknown presets or parameter names raise `ValueError`."""
    if preset not in PRESETS:
        raise ValueError(f"unknown field preset {preset!r}; choose one of {sorted(PRESETS)}")
    names = {f.name for f in fields(FieldConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown field parameter(s) {unknown}; valid: {sorted(names)}")
    coerced: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    return replace(PRESETS[preset], **coerced)


@dataclass(frozen=True)
class Plants:
    """Per-plant arrays, all of length ``n``."""

    xy: np.ndarray
    """(n, 2) float64 stalk base positions."""
    yaw: np.ndarray
    height: np.ndarray
    tint: np.ndarray
    row: np.ndarray
    """Row index: 0..num_rows-1 for travel rows, num_rows + k for cross row k."""

    def __len__(self) -> int:
        return len(self.xy)


@dataclass(frozen=True)
class Field:
    """One generated field: what the task rules, the experts and the plots need to know."""

    config: FieldConfig
    row_y: np.ndarray
    """(num_rows,) y of each travel row."""
    row_end_x: np.ndarray
    """(num_rows,) x of the last plant position of each travel row."""
    cross_row_x: np.ndarray
    """(k,) x of each cross row; empty when the headland is open."""
    headland_x: float
    """x of the nominal row end, from which headland depth is measured."""
    far_x: float
    """The field's far boundary: the first cross row, or the end of the open headland."""
    variety: str
    plants: Plants = field(repr=False)

    @property
    def num_lanes(self) -> int:
        return len(self.row_y) - 1

    @property
    def lane_y(self) -> np.ndarray:
        """(num_lanes,) y of each lane centre."""
        return 0.5 * (self.row_y[:-1] + self.row_y[1:])

    def lane_end_x(self, lane: int) -> float:
        """x where lane ``lane`` opens onto the headland (the shorter of its two rows)."""
        return float(min(self.row_end_x[lane], self.row_end_x[lane + 1]))

    def lane_of(self, y: float) -> int:
        """Index of the lane whose centre is nearest ``y`` (clipped to the field)."""
        j = np.floor((y - self.row_y[0]) / self.config.row_spacing)
        return int(np.clip(j, 0, self.num_lanes - 1))

    def summary(self) -> dict[str, object]:
        """JSON-friendly description, for episode metadata and dataset cards."""
        return {
            "num_rows": int(len(self.row_y)),
            "row_spacing": self.config.row_spacing,
            "row_end_x": [round(float(x), 4) for x in self.row_end_x],
            "cross_rows": bool(len(self.cross_row_x)),
            "cross_row_x": [round(float(x), 4) for x in self.cross_row_x],
            "headland_depth": round(float(self.far_x - self.headland_x), 4),
            "num_plants": len(self.plants),
            "mean_plant_height": round(float(self.plants.height.mean()), 3),
            "variety": self.variety,
        }


def _plants_along(
    start: np.ndarray, direction: np.ndarray, length: float, spacing: float, cfg: FieldConfig, rng
) -> np.ndarray:
    """Nominal positions of plants seeded every ``spacing`` (with jitter) along a line, then displaced."""
    n = int(length / spacing) + 2
    steps = spacing * (1.0 + rng.uniform(-cfg.spacing_jitter, cfg.spacing_jitter, n))
    s = np.concatenate([[0.0], np.cumsum(steps[:-1])])
    s = s[s <= length]
    xy = start[None, :] + s[:, None] * direction[None, :]
    r = cfg.position_jitter * np.sqrt(rng.uniform(0, 1, len(s)))
    phi = rng.uniform(0, 2 * np.pi, len(s))
    return xy + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)


def generate_field(cfg: FieldConfig, rng: np.random.Generator) -> Field:
    """Draw a field from ``cfg`` using only ``rng``."""
    spacing = rng.uniform(*cfg.plant_spacing)
    emergence = rng.uniform(*cfg.emergence)
    mean_height = rng.uniform(*cfg.plant_height)
    mean_tint = rng.uniform(*cfg.tint)
    variety = cfg.varieties[int(rng.integers(len(cfg.varieties)))]
    row_y = np.arange(cfg.num_rows) * cfg.row_spacing
    lengths = rng.uniform(cfg.row_length - cfg.row_end_stagger, cfg.row_length, cfg.num_rows)

    chunks: list[tuple[np.ndarray, int]] = []
    for i, (y, length) in enumerate(zip(row_y, lengths, strict=True)):
        xy = _plants_along(np.array([0.0, y]), np.array([1.0, 0.0]), length, spacing, cfg, rng)
        chunks.append((xy, i))

    headland_x = cfg.row_length
    depth = rng.uniform(*cfg.headland_depth)
    has_cross_rows = rng.uniform() < cfg.cross_row_prob
    if has_cross_rows:
        cross_row_x = headland_x + depth + np.arange(cfg.num_cross_rows) * cfg.row_spacing
        y0, y1 = row_y[0] - cfg.row_spacing, row_y[-1] + cfg.row_spacing
        for k, x in enumerate(cross_row_x):
            xy = _plants_along(np.array([x, y0]), np.array([0.0, 1.0]), y1 - y0, spacing, cfg, rng)
            chunks.append((xy, cfg.num_rows + k))
        far_x = float(cross_row_x[0])
    else:
        cross_row_x = np.empty(0)
        far_x = headland_x + max(depth, 2.5) + 1.0

    xy = np.concatenate([c for c, _ in chunks])
    row = np.concatenate([np.full(len(c), r, dtype=np.int32) for c, r in chunks])
    keep = rng.uniform(0, 1, len(xy)) < emergence
    # The last plant of each travel row always stands, so the row end is where its length says.
    for i in range(cfg.num_rows):
        keep[np.flatnonzero(row == i)[-1]] = True
    n = int(keep.sum())
    row_end_x = np.array([xy[(row == i)][-1, 0] for i in range(cfg.num_rows)])
    plants = Plants(
        xy=xy[keep],
        yaw=rng.uniform(0, 2 * np.pi, n),
        height=mean_height * (1.0 + rng.uniform(-cfg.height_variation, cfg.height_variation, n)),
        tint=np.clip(mean_tint + rng.uniform(-0.1, 0.1, n), 0.0, 1.0),
        row=row[keep],
    )
    return Field(
        config=cfg,
        row_y=row_y,
        row_end_x=row_end_x,
        cross_row_x=cross_row_x,
        headland_x=headland_x,
        far_x=far_x,
        variety=variety,
        plants=plants,
    )
