"""``push_dataset`` against the loopback hub, driven by the unmodified huggingface_hub and LeRobot clients.

huggingface_hub reads ``HF_ENDPOINT`` (and lerobot ``HF_LEROBOT_HOME``) once at import, so every push and
download runs in a fresh interpreter (this file run as a script) with the environment pointing at the
fixture server. That child also refuses any connection outside loopback.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CAMERAS = ("front", "left", "right")
H, W = 32, 48
EPISODES, FRAMES, FPS = 2, 8, 10
TASK = "turn into the next corn row"
OUR_CARD = """---
license: apache-2.0
tags:
- rowturn
task_categories:
- robotics
---
# CornRowTurn demo dataset

Marker: rowturn-own-card-7f3a.
"""


# -- the synthetic dataset (shared by the child that writes it and the parent that checks it) ----------
def source_frame(episode: int, t: int) -> dict[str, np.ndarray]:
    """Smooth images (kind to lossy video) whose brightness moves with ``t``, plus simple float32 vectors."""
    y, x = np.mgrid[0:H, 0:W]
    frame: dict[str, np.ndarray] = {}
    for c, cam in enumerate(CAMERAS):
        base = 20 + 30 * c + 12 * t + 15 * episode + x // 2 + y // 2
        frame[f"observation.images.{cam}"] = np.stack([base + 10 * ch for ch in range(3)], -1).astype(
            np.uint8
        )
    frame["observation.state"] = np.array([episode + t / 10, -t / 7], dtype=np.float32)
    frame["action"] = np.array([0.5 * t, episode - 0.25 * t], dtype=np.float32)
    return frame


# -- child side: a tiny step interpreter --------------------------------------------------------------
def _loopback_only() -> None:
    import socket

    allowed = {"127.0.0.1", "::1", "localhost"}
    real_connect, real_getaddrinfo = socket.socket.connect, socket.getaddrinfo

    def connect(self: socket.socket, address: Any) -> None:
        if self.family in (socket.AF_INET, socket.AF_INET6) and address[0] not in allowed:
            raise OSError(f"test child: connection to {address} blocked (loopback only)")
        return real_connect(self, address)

    def getaddrinfo(host: Any, *args: Any, **kwargs: Any) -> Any:
        if host not in allowed and host is not None:
            raise OSError(f"test child: name lookup of {host!r} blocked (loopback only)")
        return real_getaddrinfo(host, *args, **kwargs)

    socket.socket.connect = connect  # type: ignore[method-assign]
    socket.getaddrinfo = getaddrinfo


def _build(root: str, readme: str | None = None) -> dict:
    from lerobot.configs import RGBEncoderConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    video = {"dtype": "video", "shape": (H, W, 3), "names": ["height", "width", "channels"]}
    vector = {"dtype": "float32", "shape": (2,), "names": ["v", "w"]}
    features = {f"observation.images.{cam}": video for cam in CAMERAS}
    features |= {"observation.state": vector, "action": vector}
    ds = LeRobotDataset.create(
        repo_id="local/rowturn_hub_test",
        fps=FPS,
        features=features,
        root=root,
        robot_type="skid_steer",
        use_videos=True,
        rgb_encoder=RGBEncoderConfig(vcodec="h264"),
    )
    for episode in range(EPISODES):
        for t in range(FRAMES):
            ds.add_frame({**source_frame(episode, t), "task": TASK})
        ds.save_episode()
    ds.finalize()
    if readme is not None:
        Path(root, "README.md").write_text(readme)
    return {}


def _push(root: str, repo_id: str, **kwargs: Any) -> dict:
    from lerobot_rowturn.data.hub import HubPushError, push_dataset

    try:
        return {"url": push_dataset(Path(root), repo_id, **kwargs)}
    except HubPushError as err:
        return {"error": str(err), "type": type(err).__name__}


def _cli_push(root: str, repo_id: str) -> dict:
    """``rowturn push`` as a user runs it: its exit code and its one line of JSON."""
    import contextlib
    import io

    from lerobot_rowturn.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["push", "--root", root, "--repo-id", repo_id, "--tags", "quickstart"])
    return {"code": code, "summary": json.loads(out.getvalue().strip().splitlines()[-1])}


def _refs(repo_id: str) -> dict:
    from huggingface_hub import HfApi

    refs = HfApi().list_repo_refs(repo_id, repo_type="dataset")
    return {
        "branches": {r.name: r.target_commit for r in refs.branches},
        "tags": {r.name: r.target_commit for r in refs.tags},
    }


def _download(repo_id: str, npz: str, revision: str | None = None) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id, revision=revision)
    arrays: dict[str, list] = {"episode_index": [], "frame_index": [], "observation.state": [], "action": []}
    arrays |= {f"observation.images.{cam}": [] for cam in CAMERAS}
    tasks = set()
    for i in range(len(ds)):
        item = ds[i]
        tasks.add(item["task"])
        for key in arrays:
            value = item[key].numpy()
            if key.startswith("observation.images."):  # float CHW in [0, 1] -> uint8 HWC
                value = np.round(value.transpose(1, 2, 0) * 255).astype(np.uint8)
            arrays[key].append(value)
    np.savez(npz, **{k: np.stack(v) for k, v in arrays.items()})
    return {
        "root": str(ds.root),
        "revision": ds.revision,
        "tasks": sorted(tasks),
        "num_episodes": ds.num_episodes,
    }


def _set_token(token: str) -> dict:
    os.environ["HF_TOKEN"] = token
    return {}


STEPS = {
    "build": _build,
    "push": _push,
    "cli_push": _cli_push,
    "refs": _refs,
    "download": _download,
    "set_token": _set_token,
}


def _child(job_file: str) -> None:
    _loopback_only()
    job = json.loads(Path(job_file).read_text())
    results = [STEPS[op](**args) for op, args in job["steps"]]
    Path(job["out"]).write_text(json.dumps(results))


# -- parent side --------------------------------------------------------------------------------------
def run_child(hub: Any, tmp: Path, steps: list[tuple[str, dict]], token: str | None = None) -> list[dict]:
    """Run ``steps`` in a fresh interpreter whose huggingface_hub talks to ``hub`` only."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("HF_", "HUGGING"))
        and k.lower() not in ("http_proxy", "https_proxy", "all_proxy")
    }
    env |= {
        "HF_ENDPOINT": hub.endpoint,
        "HF_TOKEN": token or hub.token,
        "HF_HOME": str(tmp / "hf_home"),
        "HF_LEROBOT_HOME": str(tmp / "lerobot_home"),
        "HF_HUB_OFFLINE": "0",
        "HF_HUB_DISABLE_XET": "1",
        "HF_HUB_DISABLE_TELEMETRY": "1",
        "HF_HUB_DISABLE_PROGRESS_BARS": "1",
        "NO_PROXY": "127.0.0.1,localhost",
    }
    job, out = tmp / "job.json", tmp / "result.json"
    job.write_text(json.dumps({"out": str(out), "steps": steps}))
    proc = subprocess.run(
        [sys.executable, __file__, str(job)],
        env=env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"child failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-8000:]}"
    return json.loads(out.read_text())


def local_files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.relative_to(root).parts[0] != "images"
    }


def hub_files(hub: Any, repo_id: str, rev: str) -> list[str]:
    return hub.git(repo_id, "ls-tree", "-r", "--name-only", rev).split()


def assert_matches_source(npz: Path) -> None:
    got = np.load(npz)
    expected = [(e, t, source_frame(e, t)) for e in range(EPISODES) for t in range(FRAMES)]
    assert got["episode_index"].tolist() == [e for e, _, _ in expected]
    assert got["frame_index"].tolist() == [t for _, t, _ in expected]
    for key in ("observation.state", "action"):
        np.testing.assert_array_equal(got[key], np.stack([f[key] for _, _, f in expected]))
    for cam in CAMERAS:
        key = f"observation.images.{cam}"
        source = np.stack([f[key] for _, _, f in expected]).astype(np.int16)
        decoded = got[key].astype(np.int16)
        assert decoded.shape == source.shape == (EPISODES * FRAMES, H, W, 3)
        errors = np.abs(decoded - source).mean(axis=(1, 2, 3))
        assert errors.max() < 3.0, f"{cam}: mean abs error per frame {errors.round(2)}"
        # Each decoded frame is closest to its own source frame: no off-by-one in time or episode.
        distance = np.abs(decoded[:, None] - source[None]).mean(axis=(2, 3, 4))
        assert distance.argmin(axis=1).tolist() == list(range(EPISODES * FRAMES))


def http_status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as err:
        return err.code


@pytest.mark.slow
def test_push_and_download_round_trip(hub_server, tmp_path: Path) -> None:
    repo_id, root, npz = "rowturn/corn_demo", tmp_path / "ds", tmp_path / "frames.npz"
    build, push, refs, download = run_child(
        hub_server,
        tmp_path,
        [
            ("build", {"root": str(root), "readme": OUR_CARD}),
            ("push", {"root": str(root), "repo_id": repo_id, "tags": ["corn", "skid-steer"]}),
            ("refs", {"repo_id": repo_id}),
            ("download", {"repo_id": repo_id, "npz": str(npz)}),
        ],
    )
    assert push == {"url": f"{hub_server.endpoint}/datasets/{repo_id}"}
    main = hub_server.refs(repo_id)["refs/heads/main"]
    assert refs["tags"] == {"v3.0": main} and refs["branches"] == {"main": main}
    assert not hub_server.repo(repo_id).private

    # Every dataset file landed byte for byte (LFS ones as pointers + checked objects); images/ did not.
    local = local_files(root)
    assert any(p.endswith(".mp4") for p in local) and any(p.endswith(".parquet") for p in local)
    assert set(hub_files(hub_server, repo_id, main)) == set(local) | {".gitattributes"}
    for path, content in local.items():
        if path != "README.md":
            assert hub_server.read_file(repo_id, "v3.0", path) == content, path
        if path.endswith((".mp4", ".parquet")):
            pointer = hub_server.git(repo_id, "cat-file", "blob", f"v3.0:{path}")
            assert f"oid sha256:{hashlib.sha256(content).hexdigest()}" in pointer

    # Our own card is on the hub, with LeRobot and the push tags added; LeRobot's template is not.
    card = hub_server.read_file(repo_id, "v3.0", "README.md").decode()
    assert "Marker: rowturn-own-card-7f3a." in card and "This dataset was created using" not in card
    for tag in ("rowturn", "LeRobot", "corn", "skid-steer"):
        assert f"- {tag}\n" in card
    assert ("POST", "/api/validate-yaml", 200) in hub_server.requests
    assert not [r for r in hub_server.requests if "xet" in r[1]]

    # Downloaded into a fresh cache through LeRobotDataset(repo_id) at the v3.0 tag, frames match the source.
    assert download["root"].startswith(str(tmp_path / "lerobot_home"))
    assert download["revision"] == "v3.0" and download["tasks"] == [TASK]
    assert download["num_episodes"] == EPISODES
    assert_matches_source(npz)


@pytest.mark.slow
def test_wrong_token_is_reported_redacted_and_retry_succeeds(hub_server, tmp_path: Path) -> None:
    repo_id, root, wrong = "rowturn/corn_auth", tmp_path / "ds", "not-the-right-token-0451"
    hub_server.fail_requests("POST", r"^/api/repos/create$", [500], f"backend trouble for {hub_server.token}")
    _, denied, _, server_error, ok, refs = run_child(
        hub_server,
        tmp_path,
        [
            ("build", {"root": str(root)}),
            ("push", {"root": str(root), "repo_id": repo_id}),
            ("set_token", {"token": hub_server.token}),
            ("push", {"root": str(root), "repo_id": repo_id}),
            ("push", {"root": str(root), "repo_id": repo_id}),
            ("refs", {"repo_id": repo_id}),
        ],
        token=wrong,
    )
    assert denied["type"] == "HubPushError"
    assert "HTTP 401" in denied["error"] and "Invalid credentials in Authorization header" in denied["error"]
    assert "/api/repos/create" in denied["error"] and wrong not in denied["error"]
    # A server message that echoes the token is redacted.
    assert "HTTP 500" in server_error["error"] and "backend trouble for ***" in server_error["error"]
    assert hub_server.token not in server_error["error"]
    assert ok == {"url": f"{hub_server.endpoint}/datasets/{repo_id}"}
    assert refs["tags"]["v3.0"] == refs["branches"]["main"]


@pytest.mark.slow
def test_failed_commits_leave_no_tag_and_retry_completes(hub_server, tmp_path: Path) -> None:
    repo_id, root = "rowturn/corn_retry", tmp_path / "ds"
    # 1st push: the data commit fails. 2nd push: data lands, the card commit fails. 3rd push: all good.
    hub_server.fail_requests("POST", rf"^/api/datasets/{repo_id}/commit/main$", [500, None, 500], "disk full")
    _, first, refs1, second, refs2, third, refs3 = run_child(
        hub_server,
        tmp_path,
        [
            ("build", {"root": str(root)}),
            *[
                step
                for _ in range(3)
                for step in (
                    ("push", {"root": str(root), "repo_id": repo_id}),
                    ("refs", {"repo_id": repo_id}),
                )
            ],
        ],
    )
    for failed in (first, second):
        assert (
            "HTTP 500" in failed["error"]
            and "disk full" in failed["error"]
            and "/commit/main" in failed["error"]
        )
    assert refs1["tags"] == {} and refs2["tags"] == {}
    assert third == {"url": f"{hub_server.endpoint}/datasets/{repo_id}"}
    assert refs3["tags"] == {"v3.0": refs3["branches"]["main"]}

    log = hub_server.git(repo_id, "log", "--format=%s", "main").splitlines()
    assert len(log) == 3, log  # initial commit, data (pushed once despite the retries), card
    files = hub_files(hub_server, repo_id, "v3.0")
    assert set(files) == set(local_files(root)) | {".gitattributes", "README.md"}
    # No README in the dataset: LeRobot's generated card is used (and validated by our endpoint only).
    card = hub_server.read_file(repo_id, "v3.0", "README.md").decode()
    assert "- LeRobot\n" in card and "meta/info.json" in card


@pytest.mark.slow
def test_private_repo_on_branch(hub_server, tmp_path: Path) -> None:
    repo_id, root, npz = "rowturn/corn_private", tmp_path / "ds", tmp_path / "frames.npz"
    _, push, refs, download = run_child(
        hub_server,
        tmp_path,
        [
            ("build", {"root": str(root)}),
            ("push", {"root": str(root), "repo_id": repo_id, "private": True, "branch": "dev"}),
            ("refs", {"repo_id": repo_id}),
            ("download", {"repo_id": repo_id, "npz": str(npz)}),
        ],
    )
    assert push == {"url": f"{hub_server.endpoint}/datasets/{repo_id}"}
    assert hub_server.repo(repo_id).private
    for url in (f"/api/datasets/{repo_id}", f"/datasets/{repo_id}/resolve/dev/meta/info.json"):
        assert http_status(hub_server.endpoint + url) == 401  # invisible without the token
    # Data and card went to the new branch only; the version tag follows the pushed branch.
    assert hub_files(hub_server, repo_id, "main") == [".gitattributes"]
    assert "meta/info.json" in hub_files(hub_server, repo_id, "dev")
    assert refs["tags"] == {"v3.0": refs["branches"]["dev"]} and set(refs["branches"]) == {"main", "dev"}
    assert download["revision"] == "v3.0"
    assert_matches_source(npz)


@pytest.mark.slow
def test_server_checks_uploads_and_auth(hub_server) -> None:
    import httpx

    api = f"{hub_server.endpoint}/api/datasets/rowturn/checks"
    auth = {"Authorization": f"Bearer {hub_server.token}"}
    with httpx.Client(headers=auth) as client:
        create = {"name": "checks", "organization": "rowturn", "type": "dataset"}
        assert httpx.post(f"{hub_server.endpoint}/api/repos/create", json=create).status_code == 401
        bad_auth = {"Authorization": "Bearer nope"}
        assert (
            httpx.get(f"{api}/refs", headers=bad_auth).headers["X-Error-Message"].startswith("Invalid cred")
        )
        url = client.post(f"{hub_server.endpoint}/api/repos/create", json=create).json()["url"]
        again = client.post(f"{hub_server.endpoint}/api/repos/create", json=create)
        assert again.status_code == 409 and again.json()["url"] == url

        blob = b"\0binary payload" * 100
        oid = hashlib.sha256(blob).hexdigest()
        batch = {"operation": "upload", "transfers": ["basic"], "objects": [{"oid": oid, "size": len(blob)}]}
        lfs = client.post(
            f"{hub_server.endpoint}/datasets/rowturn/checks.git/info/lfs/objects/batch", json=batch
        )
        href = lfs.json()["objects"][0]["actions"]["upload"]["href"]
        assert httpx.put(href, content=blob[:-1] + b"x").status_code == 400  # sha256 mismatch
        assert httpx.put(href, content=blob[:-1]).status_code == 400  # size mismatch
        assert httpx.put(href.replace("sig=", "sig=0"), content=blob).status_code == 403  # forged URL
        assert httpx.put(href, content=blob).status_code == 200

        def commit(*ops: dict) -> httpx.Response:
            lines = [{"key": "header", "value": {"summary": "test"}}, *ops]
            return client.post(f"{api}/commit/main", content="\n".join(json.dumps(op) for op in lines))

        missing = {"path": "x.bin", "algo": "sha256", "oid": "0" * 64, "size": 1}
        assert commit({"key": "lfsFile", "value": missing}).status_code == 422
        wrong_size = {"path": "x.bin", "algo": "sha256", "oid": oid, "size": len(blob) + 1}
        assert commit({"key": "lfsFile", "value": wrong_size}).status_code == 422
        binary = {"path": "x.txt", "encoding": "base64", "content": "AAEC"}
        assert commit({"key": "file", "value": binary}).status_code == 400
        escape = {"path": "../x.txt", "encoding": "base64", "content": "aGk="}
        assert commit({"key": "file", "value": escape}).status_code == 400
        good = commit(
            {"key": "lfsFile", "value": {"path": "x.bin", "algo": "sha256", "oid": oid, "size": len(blob)}}
        )
        assert good.status_code == 200
        assert hub_server.read_file("rowturn/checks", good.json()["commitOid"], "x.bin") == blob

        assert client.get(f"{api}/xet-write-token/main").status_code == 404
        gone = client.delete(f"{api}/tag/v3.0")
        assert gone.status_code == 404 and gone.headers["X-Error-Code"] == "RevisionNotFound"
        assert client.get(f"{api}/no-such-route").json()["error"].startswith("no route")


if __name__ == "__main__":
    _child(sys.argv[1])


@pytest.mark.slow
def test_rowturn_push_command(hub_server, tmp_path: Path) -> None:
    root = str(tmp_path / "ds")
    _, pushed, refs = run_child(
        hub_server,
        tmp_path,
        [
            ("build", {"root": root, "readme": OUR_CARD}),
            ("cli_push", {"root": root, "repo_id": "org/cli"}),
            ("refs", {"repo_id": "org/cli"}),
        ],
    )
    assert pushed["code"] == 0 and pushed["summary"]["repo_id"] == "org/cli"
    assert pushed["summary"]["url"].startswith(hub_server.endpoint)
    assert refs["tags"]["v3.0"] == refs["branches"]["main"]
    # The tag holds our card, body unchanged, with the tags added, committed right after the data: no
    # commit ever held LeRobot's card.
    card = hub_server.read_file("org/cli", "v3.0", "README.md").decode()
    assert card.split("---\n", 2)[2] == OUR_CARD.split("---\n", 2)[2]
    assert all(f"- {tag}\n" in card for tag in ("rowturn", "LeRobot", "quickstart"))
    log = hub_server.git("org/cli", "log", "--format=%H", "main").split()
    assert len(log) == 3, log  # card, data, initial commit
    assert "README.md" not in hub_files(hub_server, "org/cli", log[1])
