"""Publish LeRobot datasets to the Hugging Face Hub (or any Hub-compatible ``HF_ENDPOINT``)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any
from unittest import mock

import httpx
from huggingface_hub import DatasetCard, HfApi, get_token
from huggingface_hub.errors import HfHubHTTPError
from lerobot.datasets import lerobot_dataset
from lerobot.datasets.lerobot_dataset import LeRobotDataset

__all__ = ["HubPushError", "push_dataset"]


class HubPushError(RuntimeError):
    """A dataset push failed; the message names the HTTP status and the server's reason, tokens redacted."""


class _EndpointValidatedCard(DatasetCard):
    """A dataset card validated by the configured endpoint only.

    ``RepoCard.validate`` (run by ``DatasetCard.push_to_hub``) posts to a hard-coded ``https://huggingface.co``
    URL in huggingface_hub < 2.7, which breaks pushes to any other ``HF_ENDPOINT``. The README commit that
    follows is validated by ``create_commit`` against the configured endpoint, so skipping it loses nothing.
    """

    def validate(self, repo_type: str | None = None) -> None:
        """Leave validation to the commit (see the class docstring)."""


def _card_factory(root: Path) -> Callable[..., DatasetCard]:
    """Stand-in for ``create_lerobot_dataset_card``: the dataset's own ``README.md`` if it has one."""
    generate = lerobot_dataset.create_lerobot_dataset_card

    def make_card(tags: list[str] | None = None, **kwargs: Any) -> DatasetCard:
        readme = root / "README.md"
        if not readme.is_file():
            return _EndpointValidatedCard(str(generate(tags=tags, **kwargs)))
        card = _EndpointValidatedCard.load(readme)
        current = list(card.data.tags or [])
        if missing := [tag for tag in ["LeRobot", *(tags or [])] if tag not in current]:
            card.data.tags = current + missing
        return card

    return make_card


def _redact(text: str) -> str:
    """Remove the active token and anything token-shaped from ``text``."""
    if token := get_token():
        text = text.replace(token, "***")
    text = re.sub(r"\bhf_[A-Za-z0-9]{8,}", "hf_***", text)
    return re.sub(r"(?i)(bearer\s+)\S+", r"\1***", text)


def _describe(err: Exception) -> str:
    if isinstance(err, HfHubHTTPError) and err.response is not None:
        response = err.response
        url = response.request.url.copy_with(query=None)  # upload URLs may carry signatures
        reason = err.server_message or response.reason_phrase
        return f"HTTP {response.status_code} from {response.request.method} {url}: {reason}"
    return f"{type(err).__name__}: {err}"


def push_dataset(
    root: Path,
    repo_id: str,
    *,
    private: bool = False,
    branch: str | None = None,
    tags: list[str] | None = None,
) -> str:
    """Push the LeRobot dataset at ``root`` to the dataset repo ``repo_id`` and return the repo URL.

    Runs ``LeRobotDataset.push_to_hub``: creates the repo if needed (``private`` only applies on creation),
    uploads the dataset (to ``branch`` if given, created from the default branch), then the dataset card,
    and moves the ``v3.0`` version tag last (to ``branch`` if given: ``LeRobotDataset(repo_id)`` follows
    it), so the tag only ever points at a complete upload and a failed push can simply be retried.
    A ``README.md`` at ``root`` is pushed as the card (with ``LeRobot`` and ``tags`` added to its tags)
    instead of LeRobot's generated one. The endpoint and credentials are huggingface_hub's own
    (``HF_ENDPOINT``; ``HF_TOKEN`` or the stored login).

    Raises:
        FileNotFoundError: if ``root`` holds no LeRobot dataset.
        HubPushError: if the push failed.
    """
    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing)")
    dataset = LeRobotDataset(repo_id, root=root)
    # An opened dataset's revision is "v3.0"; push_to_hub would start a new branch from that tag, which a
    # repo does not have before its first push. Branch off the default branch instead.
    dataset.revision = None
    try:
        with mock.patch.object(lerobot_dataset, "create_lerobot_dataset_card", _card_factory(root)):
            dataset.push_to_hub(branch=branch, tags=tags, private=private)
    except (httpx.HTTPError, OSError, ValueError) as err:
        # Chaining is dropped on purpose: the original exception's text is not redacted.
        raise HubPushError(
            _redact(f"Pushing {repo_id} to {HfApi().endpoint} failed: {_describe(err)}")
        ) from None
    return f"{HfApi().endpoint}/datasets/{repo_id}"
