"""DAgger at toy size: a tiny goal-conditioned state-only diffusion policy from stock ``lerobot-train``,
then one ``rowturn dagger`` round on two episodes over the four tasks; and the labeller's β-mixture
without a policy."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_rowturn.cli import build_parser
from lerobot_rowturn.cli.stages import tasks_metrics
from lerobot_rowturn.constants import SOURCES
from lerobot_rowturn.data.episodes import read_episode
from lerobot_rowturn.experts.dagger import SOURCE, DaggerLabeller
from lerobot_rowturn.experts.mpc import MPCController
from lerobot_rowturn.plugin.config import policy_config, policy_config_path
from lerobot_rowturn.sim.env import CornRowTurnEnv

BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
GOAL_ENV = policy_config("cpu-goal")["env"]  # the goal-conditioned recipe's: no camera
STATE = ",".join(GOAL_ENV["state_features"])
ENV_STATE = ",".join(GOAL_ENV["environment_state_features"])
REPO = "local/dagger_test"
TASK = ["--direction", "left", "--rows-to-skip", "1", "--initial-condition", "in_row"]
TASKS = ["--direction", "random", "--rows-to-skip", "1,2", "--initial-condition", "in_row"]
"""The four tasks of the goal-conditioned recipe, drawn per rollout and evaluated one by one."""


def _rowturn(argv):
    args = build_parser().parse_args(argv)
    return args._run(args)


class _Constant:
    """A learner that always commands the same, and counts its calls."""

    def __init__(self, command):
        self.value, self.calls = np.asarray(command, float), 0

    def reset(self, env, seed):
        self.calls = 0

    def command(self, obs):
        self.calls += 1
        return self.value


def _labelled(beta, beta_per, seed=3, steps=5):
    env = CornRowTurnEnv(cameras="none", initial_condition="in_row")
    learner = _Constant([0.1, 0.3])
    labeller = DaggerLabeller(MPCController(), learner, seed, beta=beta, beta_per=beta_per)
    obs, info = env.reset(seed=seed)
    labeller.reset(env)
    decisions = []
    for _ in range(steps):
        d = labeller.act(obs, info)
        decisions.append(d)
        obs, _, _, _, info = env.step(d.action if d.command is None else d.command)
    env.close()
    return decisions, learner


def test_labeller_executes_the_learner_and_records_the_expert_and_mixes_by_beta():
    assert SOURCE in SOURCES
    decisions, learner = _labelled(0.0, "episode")
    assert learner.calls == 5 and all(d.command is not None for d in decisions)
    assert all(np.allclose(d.command, [0.1, 0.3]) for d in decisions)
    assert not all(np.allclose(d.action, d.command) for d in decisions)
    decisions, learner = _labelled(1.0, "step")
    assert learner.calls == 5 and all(d.command is None for d in decisions)  # the expert drove
    mixed = [d.command is None for d in _labelled(0.5, "step", steps=40)[0]]
    assert 0 < sum(mixed) < 40 and mixed == [d.command is None for d in _labelled(0.5, "step", steps=40)[0]]
    with pytest.raises(ValueError, match="beta"):
        DaggerLabeller(MPCController(), learner, 0, beta=1.5)


def test_takeover_records_only_the_experts_steps_from_where_the_learner_left_it(tmp_path):
    from lerobot_rowturn.data.recording import run_episode

    env = CornRowTurnEnv(cameras="none", initial_condition="in_row")
    learner = _Constant([0.1, 0.3])
    labeller = DaggerLabeller(MPCController(), learner, 11, takeover_before=10)
    start = labeller.takeover_step
    assert start == DaggerLabeller(MPCController(), learner, 11, takeover_before=10).takeover_step
    assert 0 < start < 10  # seed 11 draws 6 (a seed drawing 0 would record the whole episode)
    outcome, path = run_episode(env, labeller, seed=11, source=SOURCE, out_dir=tmp_path, max_steps=25)
    env.close()
    episode = read_episode(path)
    steps = episode.steps
    assert learner.calls == outcome["steps"] == 25 and labeller.expert_steps == 25 - start
    assert len(steps["action"]) == 25 - start  # the learner's steps were driven, not recorded
    assert steps["timestamp"][0] == pytest.approx(start * env.control_dt, abs=1e-6)
    np.testing.assert_array_equal(steps["command"], steps["action"])  # the expert drove what is recorded
    assert not steps["perturbed"].any()
    assert not np.allclose(steps["pose"][0], episode.meta["initial_pose"])
    tool = Path(__file__).parents[1] / "tools/label_stats.py"
    done = subprocess.run([sys.executable, tool, tmp_path], capture_output=True, text=True, env=ENV)
    assert done.returncode == 0, done.stderr
    (stats,) = json.loads(done.stdout).values()
    assert stats["frames"] == 25 - start and stats["mean_abs_label_minus_command_omega"] == 0
    with pytest.raises(ValueError, match="takeover_before"):
        DaggerLabeller(MPCController(), learner, 0, beta=0.5, takeover_before=10)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two MPC episodes without cameras, their state-only dataset and two steps of stock lerobot-train
    from the cpu-goal config (state, goal and the realistic lidar's grid)."""
    root = tmp_path_factory.mktemp("dagger_base")
    raw, dataset = root / "raw", root / "dataset"
    _rowturn(
        [
            "collect",
            "--expert",
            "mpc",
            "--episodes",
            "2",
            "--seed",
            "100",
            "--out",
            str(raw),
            "--workers",
            "1",
        ]
        + ["--state-features", STATE, "--cameras", "none", "--max-steps", "30", *TASK]
    )
    _rowturn(
        ["convert", str(raw), "--repo-id", REPO, "--root", str(dataset), "--environment-state", ENV_STATE]
        + ["--cameras", "none", "--no-extras", "--no-progress"]
    )
    command = [
        str(BIN / "lerobot-train"),
        f"--config_path={policy_config_path('cpu-goal')}",
        f"--dataset.repo_id={REPO}",
        f"--dataset.root={dataset}",
        *("--steps=2", "--save_freq=2", "--batch_size=4", "--num_workers=0", "--log_freq=1"),
        f"--output_dir={root / 'train'}",
    ]
    done = subprocess.run(command, env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return root / "train/checkpoints/last/pretrained_model", dataset


def _mpc_labels(meta, commands):
    """The MPC's commands along the episode of ``meta`` when ``commands`` are executed: its labels."""
    env = CornRowTurnEnv(  # the rollouts' env: the same draws from the seed
        cameras="none",
        state_features=tuple(STATE.split(",")),
        lidar_clutter="realistic",
        direction=("left", "right"),
        rows_to_skip=(1, 2),
        initial_condition="in_row",
    )
    mpc = MPCController()
    obs, info = env.reset(seed=meta["seed"])
    assert env.task.to_dict() == meta["task"]
    mpc.reset(env)
    labels = []
    for command in commands:
        labels.append(mpc.act(obs, info).action)
        obs, _, _, _, info = env.step(command)
    env.close()
    return np.array(labels)


@pytest.mark.slow
def test_a_dagger_round_on_two_episodes(trained, tmp_path):
    checkpoint, base = trained
    checkpoint = checkpoint.resolve()  # `last` links to the numbered checkpoint
    out = tmp_path / "dagger"
    argv = [
        *("dagger", "--policy.path", str(checkpoint), "--dataset-root", str(base), "--repo-id", REPO),
        *("--out", str(out), "--rounds", "1", "--episodes-per-round", "2", "--seed", "900"),
        *("--train-steps", "2", "--train-lr", "2e-5"),
        *("--eval-episodes", "1", "--eval-seed", "7000", "--max-steps", "12", *TASKS),
    ]
    summary = _rowturn(argv)

    # The policy drove two new episodes, source dagger; the MPC's labels are the recorded actions.
    episodes = sorted((out / "raw/round_01").glob("dagger-*"))
    assert [p.name for p in episodes] == ["dagger-0000900", "dagger-0000901"]
    for path in episodes:
        episode = read_episode(path)
        assert episode.meta["source"] == "dagger" and episode.meta["dagger"]["policy"] == str(checkpoint)
        assert episode.meta["camera_rig"] == []  # a policy that reads no image rolls out without cameras
        action, command = episode.steps["action"], episode.steps["command"]
        assert len(action) >= 2 and episode.steps["perturbed"].all()
        np.testing.assert_allclose(action, _mpc_labels(episode.meta, command), atol=1e-5)
        assert np.abs(action - command).max() > 1e-3  # the policy's commands, not the MPC's
    rolled = json.loads((out / "stages/round_01_rollouts.json").read_text())
    assert rolled["steps"] == sum(len(read_episode(p).steps["action"]) for p in episodes)

    # The dataset (a copy: the original is unchanged) grew by those episodes.
    before = json.loads((base / "meta/info.json").read_text())["total_episodes"]
    info = json.loads((out / "dataset/meta/info.json").read_text())
    assert before == 2 and info["total_episodes"] == before + 2
    appended = json.loads((out / "stages/round_01_convert.json").read_text())
    assert appended["per_source"]["dagger"]["episodes"] == 2

    # A new checkpoint, fine-tuned from the old one on the aggregated dataset (a view of it) in the old one's
    # normalisation; the dataset keeps its own statistics, which the rollouts changed.
    new = (out / "train/round_01/checkpoints/last/pretrained_model").resolve()
    train_config = json.loads((new / "train_config.json").read_text())
    assert train_config["policy"]["pretrained_path"] == str(checkpoint)
    view = out / "train_datasets/round_01"
    assert train_config["dataset"]["root"] == str(view) and train_config["steps"] == 2
    assert (view / "data").resolve() == (out / "dataset/data").resolve()
    base_lr = json.loads((checkpoint / "train_config.json").read_text())["optimizer"]["lr"]
    assert base_lr != 2e-5  # the fine-tuning's own peak learning rate, in its optimiser and policy config
    assert train_config["optimizer"]["lr"] == train_config["policy"]["optimizer_lr"] == 2e-5
    from safetensors.numpy import load_file

    def normalizer(policy):
        (path,) = policy.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")
        return load_file(path)

    stats = json.loads((out / "dataset/meta/stats.json").read_text())
    for key in ("action.min", "action.max", "observation.state.min", "observation.state.max"):
        np.testing.assert_array_equal(normalizer(new)[key], normalizer(checkpoint)[key])
    assert not np.allclose(normalizer(new)["action.mean"], stats["action"]["mean"])

    # Both checkpoints evaluated on the same held-out seed, each task apart; the summary gives them with
    # their intervals, pooled and per task.
    assert summary["final_checkpoint"] == str(new) and summary["dataset_episodes"] == before + 2
    assert [r["round"] for r in summary["rounds"]] == [0, 1]
    codes = ["2L", "2R", "3L", "3R"]
    for r in (0, 1):
        for code in codes:
            folder = out / f"eval/round_{r:02d}" / code
            records = [json.loads(line) for line in (folder / "episodes.jsonl").open()]
            skip, direction = int(code[0]) - 1, {"L": "left", "R": "right"}[code[1]]
            assert [(rec["seed"], rec["direction"], rec["rows_to_skip"]) for rec in records] == [
                (7000, direction, skip)
            ]
        assert summary["rounds"][r]["episodes"] == 4 and len(summary["rounds"][r]["success_ci95"]) == 2
        assert list(summary["rounds"][r]["by_task"]) == codes
        # A policy that reads no image is evaluated in camera-free envs stepped in lerobot-eval's process.
        assert "async=False" in (out / f"eval/round_{r:02d}/2L/lerobot_eval.log").read_text()
    table = (out / "dagger.md").read_text()
    assert "| 1 |" in table and "| 2L | 2R | 3L | 3R |" in table
    again = _rowturn(argv)  # every stage is reused
    assert again["rounds"] == summary["rounds"] and again["minutes"] < 0.2

    # What --trained-eval reads as round 0 (the recipe's own evaluation): those seeds' episodes, no others.
    tasks = [("left", 1), ("right", 1), ("left", 2), ("right", 2)]
    metrics, records = tasks_metrics(out / "eval/round_00", tasks, 7000, 1)
    assert metrics["overall"]["success_rate"] == summary["rounds"][0]["success_rate"] and len(records) == 4
    with pytest.raises(ValueError, match="not the 1 episodes of task 2L from seed 7001"):
        tasks_metrics(out / "eval/round_00", tasks, 7001, 1)
    with pytest.raises(ValueError, match="no evaluation of task 2L"):
        tasks_metrics(out / "eval", tasks, 7000, 1)


@pytest.mark.slow
def test_a_retrain_round_trains_a_new_policy_with_the_checkpoints_config_and_steps(trained, tmp_path):
    checkpoint, base = trained
    checkpoint = checkpoint.resolve()
    out = tmp_path / "dagger"
    argv = [
        *("dagger", "--policy.path", str(checkpoint), "--dataset-root", str(base), "--repo-id", REPO),
        *("--out", str(out), "--rounds", "1", "--episodes-per-round", "2", "--seed", "900", "--retrain"),
        *("--eval-episodes", "1", "--eval-seed", "7000", "--max-steps", "12", *TASK),
    ]
    summary = _rowturn(argv)
    base_config = json.loads((checkpoint / "train_config.json").read_text())
    new = (out / "train/round_01/checkpoints/last/pretrained_model").resolve()
    config = json.loads((new / "train_config.json").read_text())
    # From scratch (no starting weights), with the checkpoint's seed, batch, optimiser and steps, on the
    # aggregated dataset (its view in the checkpoint's normalisation).
    assert config["policy"]["pretrained_path"] is None and summary["retrain"]
    assert summary["train_steps"] == config["steps"] == base_config["steps"] == 2
    for key in ("seed", "batch_size", "optimizer"):
        assert config[key] == base_config[key]
    assert config["dataset"]["root"] == str(out / "train_datasets/round_01")
    assert json.loads((out / "stages/round_01_train.json").read_text())["command"].count("--policy.path") == 0
    assert summary["final_checkpoint"] == str(new) and summary["dataset_episodes"] == 4


def test_retrain_refuses_a_fine_tuned_checkpoint_and_one_without_steps(tmp_path):
    checkpoint, dataset = tmp_path / "policy", tmp_path / "dataset"
    (dataset / "meta").mkdir(parents=True)
    (dataset / "meta/info.json").write_text("{}")
    checkpoint.mkdir()
    argv = ["dagger", "--policy.path", str(checkpoint), "--dataset-root", str(dataset), "--repo-id", REPO]
    argv += ["--out", str(tmp_path / "out"), "--retrain"]
    (checkpoint / "train_config.json").write_text('{"policy": {"pretrained_path": "/runs/base"}, "steps": 8}')
    with pytest.raises(ValueError, match="was fine-tuned from /runs/base"):
        _rowturn(argv)
    (checkpoint / "train_config.json").write_text('{"policy": {"pretrained_path": null}}')
    with pytest.raises(ValueError, match="gives no steps; name --train-steps"):
        _rowturn(argv)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_takeover_rollouts_of_the_command_record_the_mpc_from_each_draw(trained, tmp_path):
    from lerobot_rowturn.cli.dagger import rollout_settings, rollouts

    checkpoint, dataset = trained
    argv = ["dagger", "--policy.path", str(checkpoint), "--dataset-root", str(dataset), "--repo-id", REPO]
    argv += ["--out", str(tmp_path), "--takeover-before", "8", "--max-steps", "20", *TASKS]
    args = build_parser().parse_args(argv)
    summary = rollouts(rollout_settings(args, checkpoint, 0.0), [900, 901, 902], tmp_path / "raw", 1)
    assert summary["episodes"] == 3
    recorded = sorted((tmp_path / "raw").glob("dagger-*"))
    assert summary["recorded"] == len(recorded) > 0
    for path in recorded:
        episode = read_episode(path)
        start = episode.meta["dagger"]["takeover_step"]
        assert 0 <= start < 8 and episode.meta["outcome"]["steps"] == start + len(episode.steps["action"])
        np.testing.assert_array_equal(episode.steps["command"], episode.steps["action"])


@pytest.mark.slow
def test_the_training_view_is_the_dataset_in_the_checkpoints_normalisation(trained, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_rowturn.cli.dagger import training_view
    from lerobot_rowturn.evaluation.policy import normalization_stats

    checkpoint, dataset = trained
    source = tmp_path / "run/dataset"
    shutil.copytree(dataset, source)
    stats = json.loads((source / "meta/stats.json").read_text())
    stats["action"]["max"] = [9.0, 9.0]  # as if rollouts had widened the range
    (source / "meta/stats.json").write_text(json.dumps(stats))
    summary = training_view(source, checkpoint, tmp_path / "run/views/round_01")
    assert summary["features"] == ["action", "observation.environment_state", "observation.state"]

    (tmp_path / "run").rename(tmp_path / "run-moved")  # the run folder renamed: the view follows its dataset
    source = tmp_path / "run-moved/dataset"
    view = LeRobotDataset(REPO, root=tmp_path / "run-moved/views/round_01", video_backend="pyav")
    original = LeRobotDataset(REPO, root=source, video_backend="pyav")
    assert view.num_frames == original.num_frames and view.num_episodes == original.num_episodes
    np.testing.assert_array_equal(view[5]["action"], original[5]["action"])
    kept = normalization_stats(checkpoint)
    np.testing.assert_allclose(view.meta.stats["action"]["max"], kept["action"]["max"])
    np.testing.assert_allclose(view.meta.stats["index"]["max"], stats["index"]["max"])  # not normalised
    assert json.loads((source / "meta/stats.json").read_text())["action"]["max"] == [9.0, 9.0]


def test_normalization_stats_name_a_checkpoint_without_them(tmp_path):
    from lerobot_rowturn.evaluation.policy import normalization_stats

    (tmp_path / "policy_preprocessor.json").write_text('{"steps": [{"registry_name": "to_batch_processor"}]}')
    with pytest.raises(ValueError, match="has no normaliser statistics"):
        normalization_stats(tmp_path)


def test_dagger_refuses_several_tasks_for_a_policy_blind_to_the_goal(tmp_path):
    checkpoint, dataset = tmp_path / "policy", tmp_path / "dataset"
    (dataset / "meta").mkdir(parents=True)
    (dataset / "meta/info.json").write_text("{}")
    checkpoint.mkdir()
    (checkpoint / "train_config.json").write_text('{"env": {"state_features": ["velocity", "lidar"]}}')
    argv = ["dagger", "--policy.path", str(checkpoint), "--dataset-root", str(dataset), "--repo-id", REPO]
    argv += ["--out", str(tmp_path / "out"), *TASKS]
    with pytest.raises(ValueError, match="4 tasks need a policy that reads the goal"):
        _rowturn(argv)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--train-lr", "0"], "--train-lr must be > 0"),
        (["--train-steps", "0"], "--train-steps must be >= 1"),
        (["--takeover-before", "0"], "--takeover-before must be >= 1"),
        (["--takeover-before", "50", "--beta", "0.5"], "comes without --beta"),
    ],
)
def test_dagger_refuses_bad_training_and_takeover_settings(tmp_path, flags, message):
    argv = ["dagger", "--policy.path", str(tmp_path / "policy"), "--dataset-root", str(tmp_path / "data")]
    argv += ["--repo-id", REPO, "--out", str(tmp_path / "out"), *flags]
    with pytest.raises(ValueError, match=message):
        _rowturn(argv)
    assert not (tmp_path / "out").exists()
