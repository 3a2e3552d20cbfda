"""`rowturn quickstart` end to end at the smallest size, and its stage reuse on a re-run."""

import json
import shlex
from pathlib import Path

import pytest
from helpers import venv_script

from lerobot_rowturn.cli import build_parser, main
from lerobot_rowturn.cli.evaluate import _env_config
from lerobot_rowturn.cli.quickstart import POLICY, train_command
from lerobot_rowturn.cli.recipe import START_CLIP_STEPS
from lerobot_rowturn.plugin.config import policy_config

SMALL = ["--mpc-episodes", "2", "--start-episodes", "1", "--teleop-episodes", "1", "--train-steps", "2"]
SMALL += ["--eval-episodes", "1"]
DATASETS = ("dataset", "dataset_state")


@pytest.mark.slow
def test_quickstart_runs_every_stage_and_reuses_them(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), *SMALL]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    stages = {
        name: json.loads((out / "stages" / f"{name}.json").read_text())
        for name in ("eval_policy", "eval_mpc")
    }
    assert summary["episodes"] == 1 and summary["policy_success_rate"] in (0.0, 1.0)  # one episode
    assert summary["policy_success_rate"] == stages["eval_policy"]["success_rate"]
    assert summary["mpc_success_rate"] == stages["eval_mpc"]["success_rate"]
    assert summary["dataset_episodes"] >= 2 and summary["mpc_demo_success_rate"] == 1.0
    report = (out / "REPORT.md").read_text()
    assert (
        "CornRowTurn-v0: policy" in report
        and "CornRowTurn-v0: expert mpc" in report
        and "lerobot-train --config_path=" in report
    )
    full_steps = policy_config(POLICY)["steps"]
    assert f"`rowturn recipe --config {POLICY}`) trains {full_steps} steps" in report
    assert f"Start clips stop after their first {START_CLIP_STEPS} steps" in report
    for path in ("dataset/README.md", "eval_policy/birdseye.png", "eval_mpc/metrics.json", "rollout.mp4"):
        assert (out / path).is_file(), path
    shown, trained = (json.loads((out / d / "meta" / "info.json").read_text())["features"] for d in DATASETS)
    cameras = {f"observation.images.{c}" for c in ("front", "left", "right")}
    assert cameras <= set(shown) and not cameras & set(trained), "cameras belong to the shown dataset only"
    assert "observation.environment_state" in shown and "observation.environment_state" in trained
    as_run = report.split("Quickstart commands, as run:")[1].split("```")[1].splitlines()[1:]
    assert [shlex.split(line)[0] for line in as_run] == ["rowturn"] * 5 + ["lerobot-train"] + ["rowturn"] * 2
    assert as_run[5].startswith("lerobot-train --config_path=") and "cpu-turn.json" in as_run[5]
    stamp = (out / "stages" / "train.json").stat().st_mtime
    assert main(["quickstart", "--out", str(out), *SMALL]) == 0
    assert (out / "stages" / "train.json").stat().st_mtime == stamp, "a finished stage was redone"
    assert "reused" in capsys.readouterr().err


def test_the_training_command_as_run_names_its_program(tmp_path):
    command = train_command(tmp_path, tmp_path / "dataset", 300, "cpu")
    assert command[0] == "lerobot-train" and command[1].startswith("--config_path=")
    assert Path(command[1].split("=", 1)[1]).is_file()
    assert venv_script(command[0]).is_file(), "lerobot-train is not installed beside python"


@pytest.mark.parametrize("given", ["random", "both"])
def test_eval_says_random_for_drawn_per_episode_and_takes_both_as_an_alias(tmp_path, given):
    argv = [
        "eval",
        "--expert=mpc",
        f"--out={tmp_path}",
        f"--direction={given}",
        f"--initial-condition={given}",
    ]
    args = build_parser().parse_args(argv)
    assert args.direction == args.initial_condition == "random"
    cfg = _env_config(args, None)
    assert cfg.direction == cfg.initial_condition == "random"
    assert cfg.gym_kwargs["direction"] == ["left", "right"]
    assert cfg.gym_kwargs["initial_condition"] == ["in_row", "row_end"]


def test_lerobot_config_takes_random_and_the_older_both():
    from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig

    for given in ("random", "both"):
        kwargs = CornRowTurnEnvConfig(direction=given, initial_condition=given).gym_kwargs
        assert kwargs["direction"] == ["left", "right"] and kwargs["initial_condition"] == [
            "in_row",
            "row_end",
        ]
    assert CornRowTurnEnvConfig().initial_condition == "random"
