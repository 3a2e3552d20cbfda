"""Ray for the pipeline's many independent pieces: episodes (``collect --ray``, ``eval --ray``) and
dataset shards (``convert --ray``).

No address starts a local Ray of the given CPUs for the run and stops it after; an address (``auto``, or
``ray://HEAD:10001``) joins that cluster. Each call is one task on one CPU; a task whose worker process
dies (killed, node lost) is run again up to `RETRIES` times.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence
from typing import Any

from lerobot_rowturn.data.episodes import VERBOSE_ENV

LOCAL = "local"
RETRIES = 3
FORWARDED_ENV = ("MUJOCO_GL", "HF_HUB_OFFLINE", VERBOSE_ENV)
"""Environment variables the Ray workers get from the command's environment."""


def add_ray_argument(parser: argparse.ArgumentParser, local_cpus: str, what: str = "the episodes") -> None:
    """``--ray [ADDRESS]`` for a stage that runs ``what`` as tasks."""
    parser.add_argument(
        "--ray",
        nargs="?",
        const=LOCAL,
        metavar="ADDRESS",
        help=f"run {what} as Ray tasks (pip install lerobot_env_rowturn[ray]): alone, on a local Ray "
        f"of {local_cpus} CPUs; with an address (auto, or ray://HEAD:10001), on that cluster, whose "
        "every node must see the input and output folders at the same shared paths",
    )


def run_ray_tasks(
    address: str,
    local_cpus: int,
    function: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    on_result: Callable[[Any], None],
) -> None:
    """``function(*call)`` for every call as a Ray task; ``on_result`` gets each result as it finishes."""
    try:
        import ray
    except ModuleNotFoundError as e:
        raise ValueError("--ray needs Ray: pip install 'lerobot_env_rowturn[ray]'") from e
    local = address == LOCAL
    ray.init(
        address=None if local else address,
        num_cpus=local_cpus if local else None,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}},
    )
    try:
        task = ray.remote(num_cpus=1, max_retries=RETRIES)(function)
        pending = [task.remote(*call) for call in calls]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            on_result(ray.get(finished[0]))
    finally:
        ray.shutdown()
