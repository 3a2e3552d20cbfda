"""Row-turning task rules: what the robot must do, and when an episode succeeds or fails.

Lanes are the gaps between rows. A task is (start lane, direction, rows to skip): skipping ``k`` rows
means entering the lane ``k + 1`` lanes over (FRE notation ``(k+1)L`` / ``(k+1)R``). Turning left
goes towards +y.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import overload

import numpy as np

from lerobot_rowturn.constants import ROWS_TO_SKIP
from lerobot_rowturn.sim.field import Field

SUCCESS_DEPTH = 2.0
"""How far (m) the robot's centre must be inside the target lane."""
SUCCESS_HEADING = np.deg2rad(30.0)
"""Largest heading error (rad) from the target lane's direction at success."""
WRONG_LANE_DEPTH = 0.5
"""How far (m) inside another lane counts as having entered it."""
STUCK_WINDOW_S = 2.0
STUCK_DISTANCE = 0.1
STUCK_COMMAND = 0.05
"""Stuck: for `STUCK_WINDOW_S` the commanded speed |v| stayed above this (m/s), yet the robot moved
less than `STUCK_DISTANCE` m. A robot that is not asked to move is idle, not stuck (the time limit ends
an idle episode)."""
FIELD_MARGIN = 1.0
"""How far (m) beyond the outer rows or behind the row starts the robot may go."""


class Phase(IntEnum):
    START_ROW = 0
    HEADLAND_TURN = 1
    TARGET_ROW = 2


PHASE_NAMES = {p: p.name.lower() for p in Phase}


@dataclass(frozen=True)
class Task:
    """Leave ``start_lane``, turn ``direction`` and enter the lane ``rows_to_skip + 1`` lanes over."""

    start_lane: int
    direction: str
    rows_to_skip: int

    def __post_init__(self) -> None:
        if self.direction not in ("left", "right"):
            raise ValueError(f"direction must be 'left' or 'right', got {self.direction!r}")
        fewest, most = ROWS_TO_SKIP[0], ROWS_TO_SKIP[-1]
        if not fewest <= self.rows_to_skip <= most:
            raise ValueError(f"rows_to_skip must be in {fewest}..{most}, got {self.rows_to_skip}")

    @property
    def turn_sign(self) -> int:
        """``+1`` for a left turn, ``-1`` for a right one: the sign of the lanes' ``y`` it heads for."""
        return 1 if self.direction == "left" else -1

    @property
    def target_lane(self) -> int:
        return self.start_lane + self.turn_sign * (self.rows_to_skip + 1)

    def target_offset(self, row_spacing: float) -> float:
        """The target lane's centre across the rows (m, left positive) from the start lane's."""
        return self.turn_sign * (self.rows_to_skip + 1) * row_spacing

    @property
    def fre_code(self) -> str:
        """Field Robot Event notation, e.g. ``2L`` for turn left, skip one row."""
        return f"{self.rows_to_skip + 1}{self.direction[0].upper()}"

    def describe(self) -> str:
        """Human-readable task string, e.g. ``"turn left, skip 1 row"``."""
        rows = "row" if self.rows_to_skip == 1 else "rows"
        return f"turn {self.direction}, skip {self.rows_to_skip} {rows}"

    def validate(self, num_lanes: int) -> None:
        for name, lane in (("start_lane", self.start_lane), ("target lane", self.target_lane)):
            if not 0 <= lane < num_lanes:
                where = f"{self.describe()} from lane {self.start_lane}"
                raise ValueError(f"{where}: {name} {lane} is outside 0..{num_lanes - 1}")

    def to_dict(self) -> dict[str, object]:
        return {
            "start_lane": self.start_lane,
            "direction": self.direction,
            "rows_to_skip": self.rows_to_skip,
            "target_lane": self.target_lane,
            "description": self.describe(),
        }


def valid_start_lanes(num_lanes: int, direction: str, rows_to_skip: int) -> list[int]:
    """Start lanes from which the task's target lane lies inside the field."""
    offset = rows_to_skip + 1
    return [j for j in range(num_lanes) if 0 <= j + (offset if direction == "left" else -offset) < num_lanes]


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...
def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped into [-pi, pi): a number for a number, an array for an array."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class Status:
    """The rules' verdict after one control step."""

    phase: Phase
    lane: int
    """Lane whose interior holds the robot's centre, or -1 (headland, outside)."""
    success: bool
    failure: str | None
    """``wrong_lane``, ``stuck`` or ``out_of_field``; None while the episode may go on."""


class RowTurnRules:
    """Judges a trajectory against a task in a field; call `reset` then `update` once per control step."""

    def __init__(self, field: Field, task: Task, control_dt: float) -> None:
        task.validate(field.num_lanes)
        self.field, self.task = field, task
        window = round(STUCK_WINDOW_S / control_dt) + 1
        self._history: deque[np.ndarray] = deque(maxlen=window)
        self._asked: deque[bool] = deque(maxlen=window - 1)
        self.phase = Phase.START_ROW

    def lane_at(self, x: float, y: float, depth: float = 0.0) -> int:
        """Lane whose interior (at least ``depth`` m in from its headland end) contains (x, y), else -1."""
        f = self.field
        if not f.row_y[0] < y < f.row_y[-1]:
            return -1
        lane = f.lane_of(y)
        return lane if -FIELD_MARGIN < x <= f.lane_end_x(lane) - depth else -1

    def reset(self, x: float, y: float) -> Status:
        self._history.clear()
        self._asked.clear()
        self._history.append(np.array([x, y]))
        self.phase = Phase.START_ROW
        return Status(self.phase, self.lane_at(x, y), False, None)

    def update(self, x: float, y: float, yaw: float, command_speed: float | None = None) -> Status:
        """The verdict after a step that ended at (x, y, yaw); ``command_speed`` is the step's commanded
        forward speed (m/s), None where unknown (replayed trajectories: then any slow window is stuck)."""
        f, task = self.field, self.task
        self._history.append(np.array([x, y]))
        self._asked.append(command_speed is None or abs(command_speed) > STUCK_COMMAND)
        lane = self.lane_at(x, y)
        if self.phase == Phase.START_ROW and lane != task.start_lane:
            self.phase = Phase.HEADLAND_TURN
        if self.phase == Phase.HEADLAND_TURN and lane == task.target_lane:
            self.phase = Phase.TARGET_ROW

        deep_lane = self.lane_at(x, y, WRONG_LANE_DEPTH)
        heading_error = abs(wrap_angle(yaw - np.pi))
        success = (
            self.lane_at(x, y, SUCCESS_DEPTH) == task.target_lane
            and abs(y - f.lane_y[task.target_lane]) < 0.5 * f.config.row_spacing
            and heading_error < SUCCESS_HEADING
        )
        failure = None
        if not success:
            if self.phase != Phase.START_ROW and deep_lane not in (-1, task.target_lane):
                failure = "wrong_lane"
            elif (
                x < -FIELD_MARGIN
                or x > f.far_x + 0.5
                or not f.row_y[0] - FIELD_MARGIN < y < f.row_y[-1] + FIELD_MARGIN
            ):
                failure = "out_of_field"
            elif (
                len(self._history) == self._history.maxlen
                and all(self._asked)
                and np.linalg.norm(self._history[-1] - self._history[0]) < STUCK_DISTANCE
            ):
                failure = "stuck"
        return Status(self.phase, lane, success, failure)
