import numpy as np
import pytest

from lerobot_rowturn.experts.planner import (
    CROSS_ROW_CLEARANCE,
    KINDS,
    SAMPLE_SPACING,
    footprint_clearance,
    min_turn_radius,
    plan_turn,
)
from lerobot_rowturn.sim.field import generate_field, make_field_config
from lerobot_rowturn.sim.task import Task, valid_start_lanes

MARGIN = 0.03
"""Smallest gap (m) any path keeps between the robot's footprint and any stalk."""


def _fields():
    for preset in ("default", "paper"):
        for seed in range(3):
            yield preset, generate_field(make_field_config(preset), np.random.default_rng(seed))


@pytest.mark.parametrize("kind", KINDS)
def test_paths_stay_clear_of_stalks_and_inside_the_field(kind):
    for preset, field in _fields():
        for direction in ("left", "right"):
            for skip in range(4):
                for lane in valid_start_lanes(field.num_lanes, direction, skip)[:2]:
                    task = Task(lane, direction, skip)
                    path = plan_turn(field, task, 2.0, kind=kind)
                    where = f"{preset} {task.describe()} from lane {lane}"
                    assert footprint_clearance(path.poses, field.plants.xy).min() > MARGIN, where
                    assert path.xy[:, 0].max() <= field.far_x - CROSS_ROW_CLEARANCE + 1e-6, where
                    assert field.row_y[0] < path.xy[:, 1].min() and path.xy[:, 1].max() < field.row_y[-1], (
                        where
                    )
                    assert (
                        np.allclose(np.diff(path.s), np.diff(path.s)[0])
                        and np.diff(path.s)[0] <= SAMPLE_SPACING
                    )
                    start, end = path.xy[0], path.xy[-1]
                    assert start[1] == pytest.approx(field.lane_y[lane])
                    assert end[1] == pytest.approx(field.lane_y[task.target_lane])
                    assert end[0] == pytest.approx(field.lane_end_x(task.target_lane) - 2.5, abs=1e-6)
                    assert np.cos(path.heading[-1]) == pytest.approx(-1.0)


def test_smooth_turn_respects_the_robot_turning_radius():
    field = generate_field(make_field_config("default"), np.random.default_rng(0))
    radius = min_turn_radius(0.168, 0.25, 0.962)
    for skip in range(4):
        path = plan_turn(field, Task(1, "left", skip), 2.0, min_radius=radius)
        assert path.radius >= min(radius, 0.38) - 1e-9
        assert np.abs(path.curvature).max() <= 1.0 / path.radius + 0.5  # arcs' ends smear over a sample


def test_nearest_searches_forward_only():
    field = generate_field(make_field_config("default"), np.random.default_rng(0))
    path = plan_turn(field, Task(1, "left", 0), 2.0)
    back = path.xy[-1]  # the target lane runs parallel to the start lane, 0.76 m away
    assert path.nearest(back, 0, window=1.0) < len(path) // 4
    assert path.nearest(path.xy[50], 40) == 50
    assert path.cross_track(path.xy[10] + [0.0, 0.1], 10) == pytest.approx(0.1)
