"""The console script as a whole: help, and the options several stages share."""

from __future__ import annotations

import pytest

from lerobot_rowturn.cli import build_parser
from lerobot_rowturn.cli.stages import STAGES


@pytest.mark.parametrize("argv", [[], *[[name] for name in STAGES]], ids=lambda a: " ".join(a) or "rowturn")
def test_help_prints(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([*argv, "--help"])
    assert exit_.value.code == 0 and "usage: rowturn" in capsys.readouterr().out
