"""``rowturn compare``: evaluations on the same seeds side by side, with the differences' intervals."""

import json

import pytest

from lerobot_rowturn.cli import main
from lerobot_rowturn.evaluation.metrics import aggregate


def _eval_dir(path, outcomes, first_seed=100):
    """A ``rowturn eval --out`` folder holding ``outcomes``: (initial condition, success) per seed, with
    its metrics aggregated as ``rowturn eval`` does."""
    path.mkdir()
    records = [
        {
            "seed": first_seed + i,
            "initial_condition": init,
            "direction": "left",
            "rows_to_skip": 1,
            "success": ok,
            "rows_skipped": 1 if ok else None,
            "termination": "success" if ok else "stuck",
            "wrong_lane": False,
            "stuck": not ok,
            "out_of_field": False,
            "time_limit": False,
            "run_id": "r",
        }
        for i, (init, ok) in enumerate(outcomes)
    ]
    path.joinpath("episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    path.joinpath("metrics.json").write_text(json.dumps({"seed": first_seed, **aggregate(records)}))
    return path


def test_compare_counts_per_initial_condition_and_differences(tmp_path, capsys):
    a = _eval_dir(
        tmp_path / "a", [("in_row", False), ("row_end", True), ("in_row", False), ("row_end", False)]
    )
    b = _eval_dir(tmp_path / "b", [("in_row", True), ("row_end", True), ("in_row", True), ("row_end", False)])
    table = tmp_path / "table.md"
    assert main(["compare", f"mpc={a}", f"mpc+dart={b}", f"--out={table}"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 4 and summary["seeds"] == [100, 103]
    assert summary["arms"]["mpc"]["successes"] == 1 and summary["arms"]["mpc+dart"]["successes"] == 3
    assert summary["arms"]["mpc"]["difference_ci95"] is None  # the reference
    low, high = summary["arms"]["mpc+dart"]["difference_ci95"]
    assert low < 0.5 < high
    lines = table.read_text().splitlines()
    assert lines[2].startswith("| mpc | 1/4 [") and "| 0/2 [0.00, 0.66] | 1/2 [" in lines[2]
    assert lines[3].startswith("| mpc+dart | 3/4 [") and "| +0.50 [" in lines[3]


def test_compare_refuses_other_seeds_and_bad_arms(tmp_path, capsys):
    a = _eval_dir(tmp_path / "a", [("in_row", True)] * 3)
    b = _eval_dir(tmp_path / "b", [("in_row", True)] * 3, first_seed=200)
    assert main(["compare", f"a={a}", f"b={b}"]) == 2
    assert "evaluated other seeds" in capsys.readouterr().err
    assert main(["compare", f"a={a}", str(b)]) == 2
    assert "NAME=DIR" in capsys.readouterr().err
    assert main(["compare", f"a={a}", f"b={tmp_path}"]) == 2
    assert "not a rowturn eval output" in capsys.readouterr().err


@pytest.mark.parametrize("arms", [["a=x"], ["a=x", "a=y"]])
def test_compare_needs_two_distinct_arms(arms, capsys):
    assert main(["compare", *arms]) == 2
    assert "two or more arms" in capsys.readouterr().err
