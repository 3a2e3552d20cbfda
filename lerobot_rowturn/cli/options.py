"""The flags that several stages take, with their defaults in one place, and what they build."""

from __future__ import annotations

import argparse
from typing import Any

from lerobot_rowturn.constants import (
    DIRECTIONS,
    IMAGE_SIZE,
    INITIAL_CONDITIONS,
    PAPER_STATE,
    RANDOM,
    ROWS_TO_SKIP,
    STATE_FEATURES,
)


def int_choices(text: str) -> tuple[int, ...]:
    """``"1,2"`` -> ``(1, 2)``: a value or a list to draw from."""
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected an integer or a comma-separated list, got {text!r}"
        ) from e


def repo_id(text: str) -> str:
    """A Hub repository id, ``ORG/NAME`` (the Hub's rules for each part), for ``--repo-id``."""
    from huggingface_hub.errors import HFValidationError
    from huggingface_hub.utils import validate_repo_id

    try:
        validate_repo_id(text)
    except HFValidationError as e:
        raise argparse.ArgumentTypeError(f"must be ORG/NAME, got {text!r}: {e}") from None
    if text.count("/") != 1:
        raise argparse.ArgumentTypeError(f"must be ORG/NAME, got {text!r}")
    return text


def names(text: str) -> tuple[str, ...]:
    """``"velocity,goal"`` -> ``("velocity", "goal")``."""
    return tuple(v.strip() for v in text.split(",") if v.strip())


def add_task_arguments(
    parser: argparse.ArgumentParser,
    *,
    direction: str,
    initial_condition: str,
    rows_to_skip: Any = 1,
    rows_to_skip_type: Any = None,
    value_type: Any = None,
    random_help: str = "",
) -> None:
    """``--preset``, ``--direction``, ``--rows-to-skip``, ``--initial-condition``, ``--init-noise-scale``;
    each stage picks its defaults. ``rows_to_skip_type`` None takes one of `constants.ROWS_TO_SKIP`."""
    parser.add_argument("--preset", default="default", help="field preset (default, paper)")
    parser.add_argument(
        "--direction",
        type=value_type,
        choices=(*DIRECTIONS, RANDOM),
        default=direction,
        help="turn side" + random_help,
    )
    if rows_to_skip_type is None:
        parser.add_argument(
            "--rows-to-skip", type=int, choices=ROWS_TO_SKIP, default=rows_to_skip, help="rows to skip"
        )
    else:
        parser.add_argument(
            "--rows-to-skip", type=rows_to_skip_type, default=rows_to_skip, help="a value or e.g. 1,2"
        )
    parser.add_argument(
        "--initial-condition",
        type=value_type,
        choices=(*INITIAL_CONDITIONS, RANDOM),
        default=initial_condition,
        help="start pose" + random_help,
    )
    parser.add_argument("--init-noise-scale", type=float, default=1.0, help="widens the initial pose noise")


def task_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The `add_task_arguments` values as `CornRowTurnEnvConfig` fields (``random`` kept as it is)."""
    names = ("preset", "direction", "rows_to_skip", "initial_condition", "init_noise_scale")
    return {name: getattr(args, name) for name in names}


def add_image_arguments(parser: argparse.ArgumentParser) -> None:
    """``--cameras`` (the camera rig), ``--image-height`` and ``--image-width`` (defaulting to
    `constants.IMAGE_SIZE`) and ``--camera-hfov-deg``."""
    height, width = IMAGE_SIZE
    parser.add_argument(
        "--cameras",
        help="camera rig: a bundled rig's name (cameras, the default: the paper's three; stereo_rear; none:"
        " no cameras, a state-only env at physics speed) or a rig file's path (docs/cameras.md)",
    )
    parser.add_argument("--image-height", type=int, default=height, help="camera image height (pixels)")
    parser.add_argument("--image-width", type=int, default=width, help="camera image width (pixels)")
    parser.add_argument(
        "--camera-hfov-deg", type=float, help="every camera's horizontal field of view (default: the rig's)"
    )


def add_state_features_argument(
    parser: argparse.ArgumentParser, default: tuple[str, ...] | None = PAPER_STATE, default_help: str = ""
) -> None:
    """``--state-features`` (``collect``, ``teleop``, ``push-env``, ``eval``), by default the paper's
    state; ``default`` None leaves the choice to the stage (``default_help`` says what it picks)."""
    parser.add_argument(
        "--state-features",
        type=names,
        default=default,
        help="what the observation's state holds, comma-separated from "
        f"{','.join(STATE_FEATURES)} (velocity alone is the paper's [v, omega]; see "
        "constants.STATE_FEATURES)" + default_help,
    )


def add_lidar_clutter_argument(parser: argparse.ArgumentParser, stage_default: str = "") -> None:
    """``--lidar-clutter`` (``collect``, ``teleop``, ``eval``, ``recipe``): the lidar's level of realism,
    a name of `sim.lidar.LIDAR_CLUTTER`, by default `sim.lidar.DEFAULT_LIDAR_CLUTTER`; a ``stage_default``
    (what the stage picks, for the help) leaves the default, None, to the stage."""
    from lerobot_rowturn.sim.lidar import DEFAULT_LIDAR_CLUTTER, LIDAR_CLUTTER  # here: no MuJoCo in convert

    parser.add_argument(
        "--lidar-clutter",
        choices=tuple(LIDAR_CLUTTER),
        default=None if stage_default else DEFAULT_LIDAR_CLUTTER,
        help="the lidar's level of realism, for the lidar state features (lidar, lidar_median, lidar_grid):"
        " clean, the stalks and ground alone; realistic adds leaves, weeds, dropouts and spurious returns"
        " (docs/lidar.md); default " + (stage_default or DEFAULT_LIDAR_CLUTTER),
    )


def add_expert_arguments(parser: argparse.ArgumentParser) -> None:
    """``--expert`` and the experts' settings (`registry.ExpertOptions`, whose defaults they take)."""
    from lerobot_rowturn.experts.registry import EXPERTS, ExpertOptions  # here: convert loads no simulator

    defaults = ExpertOptions()
    parser.add_argument("--expert", choices=sorted(EXPERTS), default="mpc", help="demonstration source")
    parser.add_argument(
        "--perturb",
        choices=("off", "dart"),
        default=defaults.perturb,
        help="MPC: DART-style noise on executed commands",
    )
    parser.add_argument(
        "--dart-scale", type=float, default=defaults.dart_scale, help="MPC: scales the DART noise"
    )
    parser.add_argument(
        "--crash-rate",
        type=float,
        default=defaults.crash_rate,
        help="synthetic-teleop: share of episodes with a crash",
    )
    parser.add_argument(
        "--planner", choices=("smooth", "ellipse"), default=defaults.planner, help="MPC turn shape"
    )


def drawn(value: Any, choices: tuple[str, ...]) -> Any:
    """``random`` as the env's list to draw from, anything else as is."""
    return choices if value == RANDOM else value


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """`CornRowTurnEnv` keywords from the task, image, state and lidar options (``collect`` and
    ``teleop``)."""
    return {
        "preset": args.preset,
        "direction": drawn(args.direction, DIRECTIONS),
        "rows_to_skip": args.rows_to_skip,
        "initial_condition": drawn(args.initial_condition, INITIAL_CONDITIONS),
        "init_noise_scale": args.init_noise_scale,
        "cameras": args.cameras,
        "image_height": args.image_height,
        "image_width": args.image_width,
        "camera_hfov_deg": args.camera_hfov_deg,
        "state_features": args.state_features,
        "lidar_clutter": args.lidar_clutter,
    }
