"""Publish CornRowTurn-v0 as a LeRobot EnvHub entry: a Hub model repo that ``make_env("ORG/REPO",
trust_remote_code=True)`` loads.

The repo holds ``env.py`` (``hub_entry/env.py`` with the `CornRowTurnEnvConfig` settings it is published
with: its ``make_env`` builds the installed plugin's vector envs), ``requirements.txt`` (this package,
pinned to the publishing version) and a ``README.md``.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import importlib.resources
import json
from pathlib import Path
from typing import Any

from lerobot_rowturn import ENV_ID
from lerobot_rowturn.plugin.config import CornRowTurnEnvConfig

DISTRIBUTION = "lerobot_env_rowturn"
SETTINGS = (
    "preset",
    "direction",
    "rows_to_skip",
    "initial_condition",
    "init_noise_scale",
    "episode_length",
    "cameras",
    "image_height",
    "image_width",
    "camera_hfov_deg",
    "state_features",
    "environment_state_features",
)
"""The `CornRowTurnEnvConfig` fields an entry pins."""
_README = """---
library_name: lerobot
tags:
- LeRobot
- EnvHub
- rowturn
- mujoco
---
# {env_id} on LeRobot's EnvHub

An under-canopy skid-steer robot leaves a corn row, turns in the headland and enters the target lane,
seen through three RGB cameras (`lerobot-rowturn`, after *Learning to Turn*, Sivakumar et al., 2024).

```python
# pip install -r requirements.txt
from lerobot.envs.factory import make_env
envs = make_env("{repo_id}", n_envs=2, trust_remote_code=True)  # {{"cornrowturn": {{0: VectorEnv}}}}
```

`env.py` runs the installed `{distribution}` package ({version}) with these env settings:

```json
{settings}
```
"""


def entry_settings(**overrides: Any) -> dict[str, Any]:
    """The entry's settings: `CornRowTurnEnvConfig`'s defaults with ``overrides`` (checked by the config)."""
    if unknown := set(overrides) - set(SETTINGS):
        raise ValueError(f"unknown env settings {sorted(unknown)}; settings are {list(SETTINGS)}")
    config = dataclasses.replace(CornRowTurnEnvConfig(), **overrides)
    return {name: getattr(config, name) for name in SETTINGS}


def write_entry(folder: Path, repo_id: str, settings: dict[str, Any]) -> Path:
    """Write the entry's files into ``folder`` (created, must be empty) and return it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise FileExistsError(f"{folder} is not empty")
    template = (importlib.resources.files("lerobot_rowturn.plugin") / "hub_entry" / "env.py").read_text()
    placeholder = "PUBLISHED: dict[str, Any] = {}\n"
    if placeholder not in template:
        raise RuntimeError("the EnvHub entry template lost its PUBLISHED line")
    (folder / "env.py").write_text(
        template.replace(placeholder, f"PUBLISHED: dict[str, Any] = {settings!r}\n")
    )
    text = json.dumps(settings, indent=2)
    version = importlib.metadata.version(DISTRIBUTION)
    (folder / "requirements.txt").write_text(f"{DISTRIBUTION}=={version}\n")
    readme = _README.format(
        env_id=ENV_ID, repo_id=repo_id, distribution=DISTRIBUTION, version=version, settings=text
    )
    (folder / "README.md").write_text(readme)
    return folder


def push_entry(folder: Path, repo_id: str, *, private: bool = False) -> str:
    """Upload the entry in ``folder`` to the model repo ``repo_id`` (created if needed); returns its URL.

    Raises:
        HubPushError: the upload failed (the message names the HTTP status and reason, tokens redacted).
    """
    import httpx
    from huggingface_hub import HfApi

    from lerobot_rowturn.data.hub import HubPushError, _describe, _redact

    api = HfApi()
    try:
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.upload_folder(
            repo_id=repo_id, folder_path=folder, repo_type="model", commit_message="CornRowTurn EnvHub entry"
        )
    except (httpx.HTTPError, OSError, ValueError) as err:
        raise HubPushError(_redact(f"Pushing {repo_id} to {api.endpoint} failed: {_describe(err)}")) from None
    return f"{api.endpoint}/{repo_id}"
