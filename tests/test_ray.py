"""``rowturn collect --ray`` on a local Ray started by the run: the same episode files as the local
workers, and a Ray worker killed mid-episode costs only a retry of its episode."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest

pytest.importorskip("ray")

ROWTURN = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "rowturn"
ARGS = ["collect", "--expert", "mpc", "--episodes", "4", "--seed", "21", "--max-steps", "60"]
ARGS += ["--image-height", "48", "--image-width", "64", "--workers", "2"]
ENV = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "RAY_USAGE_STATS_ENABLED": "0"}


def _files(root: Path) -> dict[str, str]:
    """Every episode file's digest; meta.json without the command line it records."""
    digests = {}
    for path in sorted(root.rglob("*")):
        if not path.is_file():
            continue
        data = path.read_bytes()
        if path.name == "meta.json":
            meta = json.loads(data)
            meta["collection"].pop("command")
            data = json.dumps(meta, sort_keys=True).encode()
        digests[str(path.relative_to(root))] = hashlib.sha256(data).hexdigest()
    return digests


def _episode_tasks() -> list[psutil.Process]:
    """Ray worker processes running an episode now (Ray titles them after the task)."""
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        if any("ray::_ray_episode" in part for part in proc.info["cmdline"] or []):
            found.append(proc)
    return found


@pytest.mark.slow
def test_ray_collection_matches_local_workers_and_survives_a_killed_worker(tmp_path: Path) -> None:
    local = subprocess.run(
        [str(ROWTURN), *ARGS, "--out", str(tmp_path / "local")], env=ENV, capture_output=True
    )
    assert local.returncode == 0, local.stderr[-2000:]

    out = tmp_path / "ray"
    proc = subprocess.Popen(
        [str(ROWTURN), *ARGS, "--ray", "--out", str(out)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    killed = None
    deadline = time.monotonic() + 240
    while killed is None and time.monotonic() < deadline and proc.poll() is None:
        tasks = _episode_tasks()
        writing = list(out.glob(".tmp-*")) if out.is_dir() else []
        if tasks and writing:  # a worker is mid-episode: kill it
            killed = tasks[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert killed is not None, "no Ray worker was caught mid-episode"
    assert proc.returncode == 0, stderr.decode()[-3000:]
    summary = json.loads(stdout.decode().splitlines()[-1])
    assert summary["episodes"] == summary["collected"] == 4
    assert not list(out.glob(".tmp-*"))  # the killed worker's half-written episode is gone
    assert _files(out) == _files(tmp_path / "local")
