"""`rowturn quickstart` end to end at the smallest size, and its stage reuse on a re-run."""

import json

from lerobot_rowturn.cli import main

SMALL = ["--mpc-episodes", "2", "--teleop-episodes", "1", "--train-steps", "2", "--eval-episodes", "1"]


def test_quickstart_runs_every_stage_and_reuses_them(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), *SMALL]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and 0.0 <= summary["policy_success_rate"] <= 1.0
    assert summary["dataset_episodes"] >= 2 and summary["mpc_demo_success_rate"] == 1.0
    report = (out / "REPORT.md").read_text()
    assert (
        "CornRowTurn-v0: policy" in report
        and "CornRowTurn-v0: expert mpc" in report
        and "lerobot-train --config_path=" in report
    )
    for path in ("dataset/README.md", "eval_policy/birdseye.png", "eval_mpc/metrics.json", "rollout.mp4"):
        assert (out / path).is_file(), path
    stamp = (out / "stages" / "train.json").stat().st_mtime
    assert main(["quickstart", "--out", str(out), *SMALL]) == 0
    assert (out / "stages" / "train.json").stat().st_mtime == stamp, "a finished stage was redone"
    assert "reused" in capsys.readouterr().err
