"""The console script as a whole: help, and the options several stages share."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from lerobot_rowturn.cli import build_parser, main
from lerobot_rowturn.cli.stages import STAGES


@pytest.mark.parametrize("argv", [[], *[[name] for name in STAGES]], ids=lambda a: " ".join(a) or "rowturn")
def test_help_prints(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([*argv, "--help"])
    text = capsys.readouterr().out
    assert exit_.value.code == 0 and "usage: rowturn" in text
    # A default is stated once, and an unset one is not printed as "None".
    flat = " ".join(text.split())
    assert "(default: None)" not in flat and not re.search(r"\(default[^()]*\) \(default", flat)


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["eval", "--expert=mpc", "--image-height=0"],
            "image size must be within 16..1024 pixels, got 0x128",
        ),
        (["eval", "--expert=mpc", "--init-noise-scale=nan"], "init_noise_scale must be a finite number >= 0"),
        (["eval", "--expert=mpc", "--init-noise-scale=inf"], "init_noise_scale must be a finite number >= 0"),
        (["eval", "--expert=mpc", "--episode-length=0"], "episode_length must be >= 1, got 0"),
        (["eval", "--expert=mpc", "--seed=-1"], "--seed must be >= 0, got -1"),
        (["collect", "--init-noise-scale=nan"], "init_noise_scale must be a finite number >= 0"),
        (["collect", "--init-noise-scale=inf"], "init_noise_scale must be a finite number >= 0"),
        (["push-env", "--repo-id=a/b", "--no-upload", "--image-height=0"], "image size must be within"),
        (["push-env", "--repo-id=a/b", "--no-upload", "--episode-length=-1"], "episode_length must be >= 1"),
    ],
)
def test_bad_numbers_stop_with_a_clear_error_before_anything_is_written(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main([*argv, f"--out={out}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rowturn {argv[0]}: error: ") and message in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "config, message",
    [
        ('{"type": "diffusion", ', "config.json is not valid JSON"),
        ('{"type": "diffusion"}', "config.json names no input_features"),
        ("null", "config.json names no input_features"),
    ],
)
def test_a_bad_checkpoint_config_is_named(
    config: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checkpoint, out = tmp_path / "pretrained_model", tmp_path / "out"
    checkpoint.mkdir()
    (checkpoint / "config.json").write_text(config)
    assert main(["eval", f"--policy.path={checkpoint}", f"--out={out}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rowturn eval: error: ") and f"{checkpoint}/{message}" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "option, message",
    [
        ("--cameras=", "--cameras: names no camera"),
        ("--cameras=,,", "--cameras: names no camera"),
        ("--repo-id=", "--repo-id: must be ORG/NAME"),
        ("--repo-id=bad/repo/id", "--repo-id: must be ORG/NAME"),
        ("--repo-id=bad id/x", "--repo-id: must be ORG/NAME"),
    ],
)
def test_convert_refuses_options_that_would_silently_mean_something_else(
    option: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "raw").mkdir()
    argv = ["convert", str(tmp_path / "raw"), "--repo-id=local/x", f"--root={tmp_path / 'ds'}", option]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "rowturn convert: error: argument " in err and message in err, err
    assert not (tmp_path / "ds").exists()
