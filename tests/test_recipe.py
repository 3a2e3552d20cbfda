"""``rowturn recipe`` end to end at toy scale, for each bundled recipe: collection with the recipe's state
features and image size, conversion, stock ``lerobot-train`` from the recipe's config, every checkpoint
through stock ``lerobot-eval``."""

import json
from pathlib import Path

import pytest

from lerobot_rowturn.cli import build_parser, main
from lerobot_rowturn.cli.recipe import RECIPES, START_CLIP_STEPS, TRAIN_SEEDS, recipe_config
from lerobot_rowturn.cli.stages import task_code
from lerobot_rowturn.sim.env import state_names


def _recipe(argv):
    args = build_parser().parse_args(["recipe", *argv])
    return args._run(args)


def _compare(argv):
    args = build_parser().parse_args(["compare", *argv])
    return args._run(args)


@pytest.mark.slow
@pytest.mark.parametrize("recipe", list(RECIPES))
def test_recipe_trains_evaluates_every_checkpoint_and_reports(tmp_path, recipe):
    out = tmp_path / "recipe"
    argv = [
        *("--out", str(out), "--config", recipe),
        *("--mpc-episodes", "2", "--dart-episodes", "1", "--start-episodes", "1"),
        *("--steps", "3"),
        *("--save-freq", "1", "--eval-freq", "2", "--eval-episodes", "1", "--eval-episode-length", "12"),
        *("--workers", "1"),
    ]
    dagger = recipe == "cpu-goal"  # one DAgger round on top, over the four tasks
    if dagger:
        argv += ["--dagger-rounds", "1", "--dagger-episodes", "2", "--dagger-steps", "2"]
        argv += ["--dagger-lr", "5e-5", "--dagger-takeover-before", "4"]
    if recipe == "cpu-turn":  # the lidar grid in place of the config's sectors, through every stage
        argv += ["--lidar-feature", "lidar_grid"]
    summary = _recipe(argv)
    tasks = RECIPES[recipe].tasks
    codes = [task_code(*task) for task in tasks]
    assert summary["steps"] == 3 + 2 * dagger and summary["episodes"] == len(tasks)  # one per task
    assert list(summary["success_ci95_by_task"]) == codes
    assert all(len(ci) == 2 for ci in summary["success_ci95_by_task"].values())
    assert summary["success_by_initial_condition"].keys() <= {"in_row", "row_end"}
    assert list(summary["success_by_task"]) == list(summary["mpc_success_by_task"]) == codes
    train_config = json.loads(
        (out / "train/checkpoints/000003/pretrained_model/train_config.json").read_text()
    )
    bundled = recipe_config(build_parser().parse_args(["recipe", *argv]))
    env = bundled["env"]
    assert summary["state_features"] == env["state_features"]
    sensed, environment_state = env["state_features"], env.get("environment_state_features", [])
    for key in ("state_features", "environment_state_features", "image_height", "image_width"):
        if key in env:  # collected, converted, trained with them
            assert train_config["env"][key] == env[key]
    assert (
        train_config["env"]["lidar_clutter"] == env.get("lidar_clutter", "clean") == summary["lidar_clutter"]
    )
    inputs = train_config["policy"]["input_features"]
    assert inputs == bundled["policy"]["input_features"]  # the config's inputs, nothing else
    assert inputs["observation.state"]["shape"] == [
        len(state_names([f for f in sensed if f not in environment_state]))
    ]
    if environment_state:
        assert inputs["observation.environment_state"]["shape"] == [len(state_names(environment_state))]
    cameras = sorted(k.removeprefix("observation.images.") for k in inputs if "images" in k)
    dataset = json.loads((out / "dataset/meta/info.json").read_text())["features"]
    assert sorted(k.removeprefix("observation.images.") for k in dataset if "images" in k) == cameras
    for source in ("mpc", "dart", "starts"):
        raw = [json.loads(p.read_text()) for p in (out / "raw" / source).glob("*/meta.json")]
        assert raw and all(r["state_names"] == state_names(sensed) for r in raw)
        assert all((r["task"]["direction"], r["task"]["rows_to_skip"]) in tasks for r in raw)
        if "image_height" in env:
            assert all(r["image_shape"][:2] == [env["image_height"], env["image_width"]] for r in raw)
    clip = json.loads(next((out / "raw/starts").glob("*/meta.json")).read_text())
    assert clip["outcome"]["steps"] <= START_CLIP_STEPS
    curve = json.loads((out / "learning_curve.json").read_text())
    assert [c["step"] for c in curve] == [2, 3]  # every second checkpoint, and the last
    assert not (out / "eval/000001").exists()
    for step in (2, 3):  # each checkpoint ran on the same held-out seed through lerobot-eval, every task
        for (direction, skip), code in zip(tasks, codes, strict=True):
            folder = out / f"eval/{step:06d}" / (code if len(tasks) > 1 else "")
            records = [json.loads(line) for line in (folder / "episodes.jsonl").open()]
            assert [(r["seed"], r["direction"], r["rows_to_skip"]) for r in records] == [
                (RECIPES[recipe].eval_seed, direction, skip)
            ]
        pooled = json.loads((out / f"eval/{step:06d}/metrics.json").read_text())
        assert pooled["overall"]["episodes"] == len(tasks)
    report = (out / "REPORT.md").read_text()
    assert "![learning curve](learning_curve.png)" in report and "lerobot-train --config_path=" in report
    assert (out / "eval/000003/birdseye.png").is_file()
    if len(tasks) > 1:
        assert all(f" {code} |" in report for code in codes)  # the learning curve's table, per task
        # The pooled evaluations compare as rowturn eval's do, task by task.
        table = out / "compare.md"
        compared = _compare([f"policy={out / 'eval/000003'}", f"mpc={out / 'eval/mpc'}", "--out", str(table)])
        assert compared["episodes"] == len(tasks) and set(compared["arms"]) == {"policy", "mpc"}
        assert "| " + " | ".join(codes) + " |" in table.read_text()
    assert (out / "learning_curve.png").stat().st_size > 10_000
    trained = str(out / "train/checkpoints/last/pretrained_model")
    if dagger:  # the JSON line is the DAgger policy's, evaluated on the recipe's held-out seeds
        assert summary["trained"]["checkpoint"] == trained and summary["trained"]["steps"] == 3
        assert summary["checkpoint"] == str(
            (out / "dagger/train/round_01/checkpoints/last").resolve() / "pretrained_model"
        )
        assert [r["round"] for r in summary["dagger_rounds"]] == [0, 1]
        # Round 0 is the recipe's own evaluation of the trained policy, not run a second time.
        assert summary["dagger_rounds"][0]["success_rate"] == summary["trained"]["success_rate"]
        assert not (out / "dagger/eval/round_00").exists()
        fine_tuned = json.loads((Path(summary["checkpoint"]) / "train_config.json").read_text())
        assert fine_tuned["policy"]["optimizer_lr"] == fine_tuned["optimizer"]["lr"] == 5e-5
        rollouts = sorted((out / "dagger/raw/round_01").glob("dagger-*/meta.json"))
        assert len(rollouts) == 2  # by takeover: the MPC drove from a step drawn below 4
        assert all(json.loads(p.read_text())["dagger"]["takeover_step"] < 4 for p in rollouts)
        for code in codes:
            records = [
                json.loads(line) for line in (out / "dagger/eval/round_01" / code / "episodes.jsonl").open()
            ]
            assert [r["seed"] for r in records] == [RECIPES[recipe].eval_seed]
        assert "## DAgger with the privileged MPC" in report and "| 1 |" in report.split("DAgger rounds")[1]
        assert "with the MPC's takeover)" in report  # its rollouts' success is not the policy's
    else:
        assert summary["checkpoint"] == trained and "trained" not in summary
    again = _recipe(argv)  # every stage is reused
    assert again["success_rate"] == summary["success_rate"] and again["minutes"] < 0.5


def test_recipe_refuses_held_out_seeds_inside_the_training_seeds(tmp_path, capsys):
    seed = TRAIN_SEEDS["dart"] + 3
    assert main(["recipe", "--out", str(tmp_path), "--eval-seed", str(seed)]) == 2
    assert "overlaps the dart training seeds" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("--dagger-lr", "--dagger-lr must be > 0"),
        ("--dagger-takeover-before", "must be >= 1"),
        ("--dagger-steps", "--dagger-steps must be >= 1"),
    ],
)
def test_recipe_refuses_bad_dagger_settings_before_any_stage(tmp_path, flag, message):
    argv = ["--out", str(tmp_path / "out"), "--config", "cpu-goal", "--dagger-rounds", "1", flag, "0"]
    with pytest.raises(ValueError, match=message):
        _recipe(argv)
    assert not (tmp_path / "out").exists()


def test_added_state_features_reach_every_stage_and_the_policys_shapes(tmp_path):
    from lerobot_rowturn.cli.recipe import _check, collect_argvs, train_flags

    args = build_parser().parse_args(
        ["recipe", "--out", str(tmp_path), "--config", "cpu-goal", "--add-state-features", "goal_offset"]
    )
    _check(args)
    config = recipe_config(args)
    assert config["env"]["state_features"][-1] == "goal_offset"
    names = [n for n in state_names(config["env"]["state_features"]) if not n.startswith("lidar_grid")]
    assert names[-1] == "goal_dy" and len(names) == 8
    assert config["policy"]["input_features"]["observation.state"]["shape"] == [8]
    for collect in collect_argvs(args, config).values():
        assert "goal_offset" in collect[collect.index("--state-features") + 1].split(",")
    assert f"--config_path={tmp_path / 'policy_config.json'}" in train_flags(args, config, "x", tmp_path)
    for bad in ("goal", "nope"):  # one the config has, one that is no state feature
        argv = ["--out", str(tmp_path / bad), "--config", "cpu-goal", "--add-state-features", bad]
        with pytest.raises(ValueError, match=f"--add-state-features: '{bad}' is not a state feature"):
            _recipe(argv)
        assert not (tmp_path / bad).exists()


def test_a_retrain_recipe_passes_dagger_the_trained_policys_steps(tmp_path):
    from lerobot_rowturn.cli.recipe import _check, dagger_argv

    def argv(*flags):
        args = build_parser().parse_args(["recipe", "--out", str(tmp_path), "--config", "cpu-goal", *flags])
        _check(args)
        return dagger_argv(args, recipe_config(args), "ckpt", "local/x", tmp_path / "eval/008000")

    fine_tune = argv("--dagger-rounds", "1")
    assert fine_tune[fine_tune.index("--trained-eval") + 1] == str(tmp_path / "eval/008000")
    assert "--retrain" not in fine_tune and "--train-steps" not in fine_tune  # rowturn dagger's default
    retrain = argv("--dagger-rounds", "1", "--dagger-retrain")
    assert "--retrain" in retrain and "--train-steps" not in retrain  # dagger takes the policy's own
    named = argv("--dagger-rounds", "1", "--dagger-retrain", "--dagger-steps", "500")
    assert named[named.index("--train-steps") + 1] == "500"
