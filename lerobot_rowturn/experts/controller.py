"""What every demonstration source implements: the `Controller` protocol and its per-step `Decision`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from lerobot_rowturn.sim.env import CornRowTurnEnv


@dataclass(frozen=True)
class Decision:
    """What a controller wants for one step."""

    action: np.ndarray
    """The intended command [v, omega]: what a policy should learn."""
    command: np.ndarray | None = None
    """What is actually executed, if different (perturbations); defaults to ``action``."""
    segment: str = "normal"
    """One of `lerobot_rowturn.constants.SEGMENTS`."""
    record: bool = True
    """False: executed but left out of the recorded episode (DAgger's takeover: the learner's steps before
    the expert takes the wheel)."""


class Controller(Protocol):
    """A demonstration source: MPC, synthetic operator or a human."""

    def reset(self, env: CornRowTurnEnv) -> None: ...

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> Decision | None:
        """The next decision, or None to stop the episode early (see `stop_reason`)."""

    @property
    def stop_reason(self) -> str | None:
        """Why `act` stopped the episode (None while it has not); an attribute or a property."""
