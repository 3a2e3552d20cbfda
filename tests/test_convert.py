"""Raw episodes -> LeRobotDataset: round trip, filters, crash dropping, bad input, re-runs, a training run.

The raw episodes are recorded once per module with the real env (48x64 images) and a scripted cruise
controller; the bad-input cases are corrupted copies of them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lerobot_rowturn import convert as convert_stage
from lerobot_rowturn.convert import EXTRAS, SIDECAR, convert
from lerobot_rowturn.episodes import CAMERAS, EpisodeError, list_episodes, read_episode

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
H, W = 48, 64
VENV_BIN = Path(__file__).resolve().parents[1] / ".venv" / "bin"


class Cruise:
    """Forward with a weave; frames ``crash`` (a range) are labelled as a crash segment."""

    stop_reason = None

    def __init__(self, crash: range = range(0)) -> None:
        self.crash = crash

    def reset(self, env) -> None:
        self.t = 0

    def act(self, obs, info):
        from lerobot_rowturn.recording import Decision

        seg = "crash" if self.t in self.crash else "normal"
        self.t += 1
        return Decision(np.array([0.5, 0.3 * np.sin(self.t / 4)], np.float32), segment=seg)


@pytest.fixture(scope="module")
def raw(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """mpc: 3 episodes of 20 frames (seed 1 has crash frames 5-7); teleop: 2 of 16; small: 1 at 40x56."""
    from lerobot_rowturn.env import CornRowTurnEnv
    from lerobot_rowturn.recording import run_episode

    base = tmp_path_factory.mktemp("raw")
    env = CornRowTurnEnv(image_height=H, image_width=W)
    for seed in range(3):
        crash = range(5, 8) if seed == 1 else range(0)
        run_episode(env, Cruise(crash), seed=seed, source="mpc", out_dir=base / "mpc", max_steps=20)
    for seed in (3, 4):
        run_episode(env, Cruise(), seed=seed, source="teleop", out_dir=base / "teleop", max_steps=16)
    env.close()
    small = CornRowTurnEnv(image_height=40, image_width=56)
    run_episode(small, Cruise(), seed=9, source="mpc", out_dir=base / "small", max_steps=12)
    small.close()
    return {"mpc": base / "mpc", "teleop": base / "teleop", "small": base / "small", "base": base}


@pytest.fixture(scope="module")
def mixed(raw: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("mixed") / "ds"
    return root, convert([raw["mpc"], raw["teleop"]], "local/mixed", root, progress=False)


def _open(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset("local/x", root=root, video_backend="pyav")


def _columns(ds) -> dict[str, np.ndarray]:
    table = ds.hf_dataset.with_format("numpy")[:]
    return {k: np.asarray(v) for k, v in table.items()}


def _sidecar(root: Path) -> list[dict]:
    return [json.loads(line) for line in (root / SIDECAR).read_text().splitlines()]


def _no_leftovers(root: Path) -> None:
    assert not [p for p in root.parent.iterdir() if p.name.startswith(f".{root.name}.")]


def test_round_trip(mixed: tuple[Path, dict], raw: dict[str, Path]) -> None:
    root, summary = mixed
    assert summary["episodes"] == 5 and summary["frames"] == 3 * 20 + 2 * 16
    assert summary["per_source"] == {
        "mpc": {"raw_episodes": 3, "episodes": 3, "frames": 60},
        "teleop": {"raw_episodes": 2, "episodes": 2, "frames": 32},
    }
    assert summary["skipped"] == [] and summary["frames_per_s"] > 0 and summary["root"] == str(root)
    assert (summary["vcodec"], summary["crf"]) == ("h264", 23)
    _no_leftovers(root)

    ds = _open(root)
    assert ds.meta.total_episodes == 5 and ds.fps == 10
    cols = _columns(ds)
    rows = _sidecar(root)
    assert [r["episode_index"] for r in rows] == list(range(5))
    assert [r["source"] for r in rows] == ["mpc"] * 3 + ["teleop"] * 2
    diffs: dict[str, list[float]] = {cam: [] for cam in CAMERAS}
    for row in rows:
        ep = read_episode(Path(row["raw_path"]))
        assert row["seed"] == ep.meta["seed"] and row["outcome"] == ep.meta["outcome"]
        assert row["initial_condition"] == ep.meta["initial_condition"]
        sel = cols["episode_index"] == row["episode_index"]
        np.testing.assert_array_equal(np.stack(cols["observation.state"][sel]), ep.steps["state"])
        np.testing.assert_array_equal(np.stack(cols["action"][sel]), ep.steps["action"])
        for raw_key, (name, dtype, size, _, _) in EXTRAS.items():
            want = ep.steps[raw_key].astype(dtype).reshape(-1, size)
            np.testing.assert_array_equal(np.asarray(np.stack(cols[name][sel])).reshape(-1, size), want)
        first = int(np.flatnonzero(sel)[0])
        assert ds.meta.tasks.index[cols["task_index"][first]] == ep.meta["task_string"]
        for t in (0, ep.num_frames // 2, ep.num_frames - 1):
            item = ds[first + t]
            assert item["task"] == ep.meta["task_string"]
            for cam in CAMERAS:
                got = (item[f"observation.images.{cam}"].permute(1, 2, 0).numpy() * 255).round()
                assert got.shape == (H, W, 3)
                diffs[cam].append(np.abs(got - ep.frames(cam)[t].astype(np.float32)).mean())
    # h264 yuv420p at crf 23 on 48x64 textured frames: about 4-6 on average, single frames up to about 8
    assert all(np.mean(d) < 8 and np.max(d) < 12 for d in diffs.values()), diffs

    from huggingface_hub import DatasetCard

    card = DatasetCard.load(root / "README.md")
    assert card.data.license == "apache-2.0" and card.data.task_categories == ["robotics"]
    assert "LeRobot" in card.data.tags
    assert card.data.configs == [{"config_name": "default", "data_files": "data/*/*.parquet"}]
    assert "arXiv" in card.text and "2408.03059" in card.text and "| teleop | 2 | 2 | 32 |" in card.text


def test_filters(raw: dict[str, Path], tmp_path: Path) -> None:
    mpc = tmp_path / "mpc"
    shutil.copytree(raw["mpc"], mpc)
    meta_path = mpc / "mpc-0000002" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["outcome"]["success"] = True
    meta_path.write_text(json.dumps(meta))

    root = tmp_path / "ds"
    out = convert([mpc, raw["teleop"]], "local/x", root, only_success=True, sources=["mpc"], progress=False)
    assert out["episodes"] == 1 and out["filtered"] == {"source": 2, "not_success": 2, "all_crash": 0}
    assert [r["seed"] for r in _sidecar(root)] == [2]
    with pytest.raises(ValueError, match="unknown source"):
        convert([mpc], "local/x", tmp_path / "ds2", sources=["robot"], progress=False)


def test_drop_crash_segments_splits_episodes(raw: dict[str, Path], tmp_path: Path) -> None:
    root = tmp_path / "ds"
    out = convert([raw["mpc"]], "local/x", root, crash_segments="drop", progress=False)
    assert out["episodes"] == 4 and out["frames"] == 57 and out["crash_frames_dropped"] == 3
    rows = _sidecar(root)
    assert [r["raw_frames"] for r in rows] == [[0, 20], [0, 5], [8, 20], [0, 20]]
    assert [r["part"] for r in rows] == [[0, 1], [0, 2], [1, 2], [0, 1]]
    cols = _columns(_open(root))
    assert not np.any(np.stack(cols["info.segment"]) == 2)
    second = np.stack(cols["info.time"])[cols["episode_index"] == 2].ravel()
    assert second[0] == pytest.approx(0.8, abs=1e-4)  # raw time is kept; LeRobot's timestamp restarts
    assert np.stack(cols["timestamp"])[cols["episode_index"] == 2][0] == 0


def _savez(path: Path, **changes) -> None:
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update({k: f(arrays[k]) for k, f in changes.items()})
    np.savez(path, **arrays)


def _nan_state(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a[3, 0] = np.nan
    return a


def _truncate(ep: Path, raw: dict) -> None:
    data = (ep / "steps.npz").read_bytes()
    (ep / "steps.npz").write_bytes(data[: len(data) // 2])


BAD = {
    "truncated_npz": (_truncate, "steps.npz"),
    "missing_camera": (lambda ep, raw: (ep / "left.mp4").unlink(), "left"),
    "nan": (lambda ep, raw: _savez(ep / "steps.npz", state=_nan_state), "state"),
    "mismatched_lengths": (lambda ep, raw: _savez(ep / "steps.npz", action=lambda a: a[:-1]), "action"),
    "short_video": (
        lambda ep, raw: shutil.copy(list_episodes(raw["teleop"])[0] / "front.mp4", ep / "front.mp4"),
        "front",
    ),
    "image_size": (None, "image_shape"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input(case: str, raw: dict[str, Path], tmp_path: Path) -> None:
    corrupt, field = BAD[case]
    src = tmp_path / "raw"
    shutil.copytree(list_episodes(raw["mpc"])[0], src / "a-good")
    bad = src / "zz-bad"
    shutil.copytree(list_episodes(raw["small"] if corrupt is None else raw["mpc"])[-1], bad)
    if corrupt is not None:
        corrupt(bad, raw)

    root = tmp_path / "ds"
    with pytest.raises(EpisodeError) as err:
        convert([src], "local/x", root, progress=False)
    assert err.value.field == field and "zz-bad" in str(err.value) and field in str(err.value)
    assert not root.exists()
    _no_leftovers(root)

    out = convert([src], "local/x", root, skip_bad=True, progress=False)
    assert out["episodes"] == 1 and len(out["skipped"]) == 1
    assert out["skipped"][0]["field"] == field and out["skipped"][0]["episode"].endswith("zz-bad")
    assert _open(root).meta.total_episodes == 1


def test_truncated_npz_is_an_episode_error(raw: dict[str, Path], tmp_path: Path) -> None:
    ep = tmp_path / "ep"
    shutil.copytree(list_episodes(raw["mpc"])[0], ep)
    _truncate(ep, raw)
    with pytest.raises(EpisodeError, match="steps.npz"):
        read_episode(ep)


def test_rerun_refuses_then_overwrite_and_append(raw: dict[str, Path], tmp_path: Path) -> None:
    root = tmp_path / "ds"
    convert([raw["teleop"]], "local/x", root, progress=False)
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    with pytest.raises(FileExistsError, match="--overwrite"):
        convert([raw["mpc"]], "local/x", root, progress=False)
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before

    out = convert([raw["mpc"]], "local/x", root, mode="overwrite", progress=False)
    assert out["episodes"] == 3 and _open(root).meta.total_episodes == 3

    out = convert([raw["teleop"]], "local/x", root, mode="append", progress=False)
    assert out["episodes"] == 2 and out["total_episodes"] == 5 and out["mode"] == "append"
    ds = _open(root)
    assert ds.meta.total_episodes == 5 and ds.meta.total_frames == 92
    rows = _sidecar(root)
    assert [r["episode_index"] for r in rows] == list(range(5)) and rows[-1]["source"] == "teleop"
    ep = read_episode(list_episodes(raw["teleop"])[-1])
    last = ds[len(ds) - 1]
    np.testing.assert_array_equal(last["action"].numpy(), ep.steps["action"][-1])
    got = (last["observation.images.left"].permute(1, 2, 0).numpy() * 255).round()
    assert np.abs(got - ep.frames("left")[-1]).mean() < 8
    assert "| teleop | 2 | 2 | 32 |" in (root / "README.md").read_text()
    _no_leftovers(root)

    with pytest.raises(EpisodeError, match="image_shape"):
        convert([raw["small"]], "local/x", root, mode="append", progress=False)
    assert _open(root).meta.total_episodes == 5


def test_cli_stage_and_workers_match(mixed: tuple[Path, dict], raw: dict[str, Path], tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    convert_stage.add_arguments(parser)
    root = tmp_path / "ds"
    args = parser.parse_args(
        [
            str(raw["mpc"]),
            str(raw["teleop"]),
            "--repo-id=local/x",
            f"--root={root}",
            "--workers=2",
            "--no-progress",
        ]
    )
    summary = convert_stage.run(args)
    json.dumps(summary)
    assert summary["episodes"] == 5 and summary["workers"] == 2
    rows = _sidecar(root)
    assert [r["episode_index"] for r in rows] == list(range(5))
    assert rows[0]["converted_by"].startswith("rowturn convert ") and "--workers=2" in rows[0]["converted_by"]
    ours, ref = _columns(_open(root)), _columns(_open(mixed[0]))
    for key in ("observation.state", "action", "info.pose", "episode_index", "index", "task_index"):
        np.testing.assert_array_equal(np.stack(ours[key]), np.stack(ref[key]))


def test_lerobot_train_two_steps(mixed: tuple[Path, dict], tmp_path: Path) -> None:
    out = tmp_path / "train"
    cmd = [
        str(VENV_BIN / "lerobot-train"),
        "--dataset.repo_id=local/mixed",
        f"--dataset.root={mixed[0]}",
        "--policy.type=diffusion",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null",
        "--policy.use_group_norm=true",
        "--policy.horizon=8",
        "--policy.n_action_steps=4",
        "--policy.n_obs_steps=2",
        "--policy.down_dims=[32,64]",
        "--policy.use_separate_rgb_encoder_per_camera=false",
        "--steps=2",
        "--batch_size=2",
        "--num_workers=0",
        "--save_freq=2",
        "--log_freq=1",
        "--env_eval_freq=0",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
