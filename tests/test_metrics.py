"""Row-skip metrics on synthetic trajectories in a hand-made field, with exact expected values."""

import json

import numpy as np
import pytest

from lerobot_rowturn.evaluation.metrics import (
    aggregate,
    difference_interval,
    episode_metrics,
    field_from_record,
    markdown_table,
    read_jsonl,
    wilson_interval,
)
from lerobot_rowturn.sim.task import Task

# Five rows 1 m apart ending at x = 5, one cross row at x = 7; lane centres at y = 0.5, 1.5, 2.5, 3.5.
FIELD = field_from_record(
    {"num_rows": 5, "row_spacing": 1.0, "row_end_x": [5.0] * 5, "cross_row_x": [7.0], "headland_depth": 2.0},
    row_length=5.0,
)
DT = 0.1


def straight(x0: float, x1: float, y: float, yaw: float, n: int) -> np.ndarray:
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, yaw)])


def half_ellipse(y0: float, y1: float, depth: float = 0.4, n: int = 40) -> np.ndarray:
    """The interior points (headland only) of a half-ellipse from (5, y0) to (5, y1), heading along it."""
    t = np.arange(1, n) * np.pi / n
    a = (y1 - y0) / 2
    x, y = 5.0 + depth * np.sin(t), y0 + a * (1 - np.cos(t))
    return np.column_stack([x, y, np.arctan2(a * np.sin(t), depth * np.cos(t))])


def info(success: bool, termination: str, contacts: int = 0, plants_hit: int = 0) -> dict:
    return {"is_success": success, "termination": termination, "contacts": contacts, "plants_hit": plants_hit}


def metrics(traj: np.ndarray, task: Task, inf: dict, seed: int = 0, init: str = "in_row") -> dict:
    return episode_metrics(traj, FIELD, task, inf, control_dt=DT, initial_condition=init, seed=seed)


SKIP_ONE = Task(start_lane=0, direction="left", rows_to_skip=1)
PERFECT = np.vstack(
    [straight(2.0, 5.0, 0.5, 0.0, 61), half_ellipse(0.5, 2.5), straight(5.0, 3.0, 2.5, np.pi, 41)]
)
WRONG = np.vstack(
    [straight(2.0, 5.0, 0.5, 0.0, 61), half_ellipse(0.5, 1.5), straight(5.0, 4.4, 1.5, np.pi, 13)]
)
STUCK = straight(3.0, 3.0, 0.6, np.deg2rad(10.0), 21)


def test_perfect_turn():
    m = metrics(PERFECT, SKIP_ONE, info(True, "success", contacts=1, plants_hit=1))
    assert m["success"] and m["termination"] == "success"
    assert (m["end_lane"], m["rows_skipped"], m["target_lane"]) == (2, 1, 2)
    assert not (m["wrong_lane"] or m["stuck"] or m["out_of_field"] or m["time_limit"])
    assert m["steps"] == 140 and m["duration_s"] == 14.0
    assert m["turn_time_s"] == 3.9  # the 39 headland poses
    assert m["headland_depth_used_m"] == 0.4
    arc = np.linalg.norm(np.diff(PERFECT[60:101, :2], axis=0), axis=1).sum()
    assert m["path_length_m"] == pytest.approx(3.0 + arc + 2.0, abs=1e-4)
    assert m["start_row_xte_mean_m"] == 0.0 and m["start_row_xte_max_m"] == 0.0
    assert m["start_row_heading_err_mean_deg"] == 0.0
    assert m["target_row_xte_max_m"] == 0.0 and m["target_row_heading_err_mean_deg"] == 0.0
    # The poses lie on the paper's half-ellipse, which the reference path samples every 5 cm.
    assert m["turn_xte_max_m"] < 2e-3 and m["turn_heading_err_mean_deg"] < 3.0
    assert (m["contacts"], m["plants_hit"]) == (1, 1)


def test_wrong_lane_turn():
    m = metrics(WRONG, SKIP_ONE, info(False, "wrong_lane"), seed=1, init="row_end")
    assert not m["success"] and m["termination"] == "wrong_lane" and m["wrong_lane"]
    assert (m["end_lane"], m["rows_skipped"]) == (1, 0)
    assert m["turn_time_s"] == 5.2  # 39 headland poses, then 13 in the wrong lane: the rules' turn phase
    assert m["target_row_xte_mean_m"] is None  # never reached the target row
    assert m["headland_depth_used_m"] == 0.4


def test_stuck_in_the_start_row():
    m = metrics(STUCK, SKIP_ONE, info(False, "stuck"), seed=2)
    assert m["stuck"] and not m["wrong_lane"] and m["termination"] == "stuck"
    assert m["rows_skipped"] is None and m["end_lane"] == 0 and m["turn_time_s"] is None
    assert m["path_length_m"] == 0.0 and m["headland_depth_used_m"] == 0.0
    assert m["start_row_xte_mean_m"] == 0.1 and m["start_row_heading_err_mean_deg"] == 10.0
    assert m["turn_xte_mean_m"] is None


def test_time_limit_when_no_termination():
    m = metrics(STUCK[:5], SKIP_ONE, info(False, ""))
    assert m["termination"] == "time_limit" and m["time_limit"]


def test_right_turn_rows_skipped_sign():
    mirror = PERFECT * [1.0, -1.0, -1.0] + [0.0, 3.0, 0.0]  # lane 2 -> lane 0, turning right
    m = metrics(mirror, Task(start_lane=2, direction="right", rows_to_skip=1), info(True, "success"))
    assert (m["end_lane"], m["rows_skipped"], m["turn_time_s"]) == (0, 1, 3.9)
    assert m["start_row_heading_err_mean_deg"] == 0.0 and m["target_row_heading_err_mean_deg"] == 0.0


def test_difference_interval_matches_newcombe():
    # Newcombe (1998), Stat. Med. 17: 873-890, table II, example (a), method 10: 56/70 - 48/80.
    assert difference_interval(48, 80, 56, 70) == (0.0524, 0.3339)
    assert difference_interval(0, 20, 0, 20) == (-0.1611, 0.1611)
    lo, hi = difference_interval(20, 20, 0, 20)
    assert lo == -1.0 and hi < -0.7
    with pytest.raises(ValueError, match="at least one trial"):
        difference_interval(0, 0, 1, 2)


def test_wilson_interval():
    assert wilson_interval(1, 3) == (0.0615, 0.7923)
    assert wilson_interval(0, 10) == (0.0, 0.2775)
    assert wilson_interval(10, 10) == (0.7225, 1.0)
    assert wilson_interval(0, 0) is None


def test_aggregate_and_markdown():
    episodes = [
        metrics(PERFECT, SKIP_ONE, info(True, "success", contacts=2, plants_hit=1), seed=0),
        metrics(WRONG, SKIP_ONE, info(False, "wrong_lane"), seed=1, init="row_end"),
        metrics(STUCK, SKIP_ONE, info(False, "stuck"), seed=2),
    ]
    agg = aggregate(episodes)
    o = agg["overall"]
    assert (o["episodes"], o["successes"], o["success_rate"]) == (3, 1, 0.3333)
    assert o["success_ci95"] == (0.0615, 0.7923)
    assert (o["wrong_lane_rate"], o["stuck_rate"], o["out_of_field_rate"]) == (0.3333, 0.3333, 0.0)
    assert o["rows_skipped_hist"] == {"0": 1, "1": 1, "none": 1}
    assert o["terminations"] == {"stuck": 1, "success": 1, "wrong_lane": 1}
    assert o["contacts_mean"] == 0.6667 and o["turn_time_s_mean"] == 4.55
    by = agg["by"]["initial_condition"]
    assert by["in_row"]["episodes"] == 2 and by["in_row"]["success_rate"] == 0.5
    assert by["row_end"]["wrong_lane_rate"] == 1.0
    assert set(agg["by"]) == {"initial_condition", "direction", "rows_to_skip"}
    json.dumps(agg)
    md = markdown_table(agg)
    assert (
        md.count("\n| ") == 1 + 1 + 2 + 1 + 1
    )  # header, all, two initial conditions, one direction, one skip
    assert "| **all** | 3 | 33.3% [6.2, 79.2] | 33.3% | 33.3% |" in md


def test_read_jsonl_keeps_the_last_run_and_drops_the_tail(tmp_path):
    path = tmp_path / "m.jsonl"
    lines = [{"run_id": "a", "seed": s, "success": False} for s in (1000, 1001)]
    lines += [{"run_id": "b", "seed": s, "success": True} for s in (1003, 1000, 1002, 1001)]
    path.write_text("".join(json.dumps(r) + "\n" for r in lines))
    kept = read_jsonl(path, start_seed=1000, n_episodes=3)
    assert [r["seed"] for r in kept] == [1000, 1001, 1002] and all(r["success"] for r in kept)
    assert len(read_jsonl(path, run_id=None)) == 6
