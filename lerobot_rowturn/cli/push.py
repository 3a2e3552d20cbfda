"""Push a converted LeRobotDataset (with its own card, README.md) to a Hugging Face hub.

The hub is ``HF_ENDPOINT`` (default huggingface.co); the token comes from ``HF_TOKEN`` or the stored
login and is never printed. A failed push says why and can simply be run again.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_rowturn.cli.options import repo_id


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--root", type=Path, required=True, help="the converted dataset's folder")
    parser.add_argument("--repo-id", required=True, type=repo_id, help="hub repository, ORG/NAME")
    parser.add_argument("--private", action="store_true", help="create the repository as private")
    parser.add_argument("--branch", default=None, help="push to this branch instead of main")
    parser.add_argument("--tags", default="", help="extra comma-separated card tags")


def run(args: argparse.Namespace) -> dict:
    from lerobot_rowturn.data.hub import push_dataset

    tags = [t for t in args.tags.split(",") if t]
    url = push_dataset(args.root, args.repo_id, private=args.private, branch=args.branch, tags=tags or None)
    return {"repo_id": args.repo_id, "url": url, "branch": args.branch or "main", "private": args.private}
