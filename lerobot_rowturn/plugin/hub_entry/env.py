"""CornRowTurn-v0 on LeRobot's EnvHub: ``lerobot.envs.factory.make_env("ORG/REPO", trust_remote_code=True)``.

Written and uploaded by ``rowturn push-env``. It runs the installed ``lerobot_env_rowturn`` package (see
``requirements.txt``), so the Hub entry and the installed ``--env.type=cornrowturn`` plugin give the same
observations for the same seed. `PUBLISHED` holds the env settings it was published with (LeRobot
downloads only this file).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

PUBLISHED: dict[str, Any] = {}


def make_env(n_envs: int = 1, use_async_envs: bool = False, cfg: Any = None) -> dict[str, dict[int, Any]]:
    """``{"cornrowturn": {0: vector env}}`` of ``n_envs`` CornRowTurn-v0 envs in LeRobot's layout.

    ``cfg``: a ``CornRowTurnEnvConfig`` to use instead of the published settings (other configs, e.g. a
    generic ``HubEnvConfig``, keep the published ones).
    """
    try:
        from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(
            "this EnvHub entry runs the lerobot_env_rowturn package: pip install -r requirements.txt"
        ) from e
    if not isinstance(cfg, CornRowTurnEnvConfig):
        cfg = replace(CornRowTurnEnvConfig(), **PUBLISHED)
    return cfg.create_envs(n_envs=n_envs, use_async_envs=use_async_envs)
