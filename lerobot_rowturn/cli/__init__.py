"""The ``rowturn`` console script: one subcommand per pipeline stage.

Each stage module (`stages.STAGES`) defines ``add_arguments(parser)`` and ``run(args) -> dict``; a
long-running stage's dict is its headline figures, printed as one line of JSON at the end so scripts can
check a run.
Stage modules keep heavy imports (torch, lerobot) inside ``run`` so that ``--help`` stays fast.
FFmpeg's own log (muxer notes, encoder statistics) is kept to errors unless ``--verbose`` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from lerobot_rowturn.cli.stages import STAGES, add_stage


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rowturn", description="Corn-field row turning: collect, convert, train-ready data, evaluate."
    )
    parser.add_argument(
        "--verbose", action="store_true", help="show FFmpeg's own log (muxer notes, encoder statistics)"
    )
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    for name in STAGES:
        add_stage(sub, name)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.verbose:
        _ffmpeg_log_on()
    try:
        summary = args._run(args)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept", file=sys.stderr)
        return 130
    except (ValueError, OSError) as e:  # bad input, or a file system's refusal (missing, exists, full)
        print(f"rowturn {args.stage}: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # e.g. a failed hub push, whose message is already redacted
        print(f"rowturn {args.stage}: failed: {e}", file=sys.stderr)
        return 1
    if summary is not None:
        print(json.dumps(summary, sort_keys=True))
    return 0


def _ffmpeg_log_on() -> None:
    """FFmpeg's default log, here and in the worker processes started from here."""
    import av

    from lerobot_rowturn.data.episodes import VERBOSE_ENV

    os.environ[VERBOSE_ENV] = "1"
    av.logging.restore_default_callback()
    av.logging.set_libav_level(av.logging.INFO)
