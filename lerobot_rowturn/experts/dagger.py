"""DAgger's data collection: a learner drives, the privileged expert labels every state it reaches.

`DaggerLabeller` is a `Controller` whose `Decision` executes the learner's command (``Decision.command``)
and records the expert's as the ``action``, the same shape as DART's perturbed steps
(`lerobot_rowturn.experts.perturb`), so that `lerobot_rowturn.data.recording.run_episode` records it as it
records any controller (source `SOURCE`). The expert is stepped on every control step, on the true state
the learner's commands led to, so that its reference and warm start follow the robot; it is never told
what was executed instead of its own command: it shadows the robot as if it had been driving from the
start, and its labels form the command sequence it would have sent from there (rate limits included), as
its own demonstrations do.

The β-mixture of DAgger (Ross, Gordon and Bagnell 2011): with probability ``beta`` the expert's own
command is executed instead, drawn once per episode (``beta_per="episode"``) or on every step
(``"step"``) from a generator seeded by the episode seed. ``beta=0``, the default, is pure DAgger: the
learner always drives.

Takeover (``takeover_before=K``, in the manner of HG-DAgger, Kelly et al. 2019): the learner drives up to a
step drawn per episode from [0, K), then the expert drives to the end, and only the expert's steps are
recorded (the learner's are executed with ``record=False``). The recorded episode then starts at a state
the learner reached, and every action chunk in it is a sequence the expert executed, where the labels of
pure DAgger are the commands of an expert re-planning from states its commands did not lead to.

When the expert stops (the MPC: off its path by more than its ``max_cross_track``, at its path's end or
after failed solves), no label is left and the episode ends with the expert's `stop_reason`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from lerobot_rowturn.constants import SOURCE_DAGGER
from lerobot_rowturn.experts.controller import Controller, Decision

if TYPE_CHECKING:
    from lerobot_rowturn.sim.env import CornRowTurnEnv

SOURCE = SOURCE_DAGGER
"""The ``source`` of the raw episodes DAgger records (one of `lerobot_rowturn.constants.SOURCES`)."""
BETA_PER = ("episode", "step")


class Learner(Protocol):
    """What drives in DAgger: a trained policy, reset per episode."""

    def reset(self, env: CornRowTurnEnv, seed: int) -> None: ...

    def command(self, obs: dict[str, Any]) -> np.ndarray:
        """The [v, omega] to execute on this observation."""
        ...


class DaggerLabeller:
    """`Controller`: ``learner`` drives (or, with probability ``beta``, the ``expert``; or the ``expert`` from
    its takeover step on), ``expert`` labels."""

    def __init__(
        self,
        expert: Controller,
        learner: Learner,
        seed: int,
        *,
        beta: float = 0.0,
        beta_per: Literal["episode", "step"] = "episode",
        takeover_before: int | None = None,
    ) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        if beta_per not in BETA_PER:
            raise ValueError(f"beta_per must be one of {BETA_PER}, got {beta_per!r}")
        if takeover_before is not None and (takeover_before < 1 or beta > 0):
            raise ValueError(
                f"takeover_before must be >= 1 and comes without beta, got {takeover_before}, {beta}"
            )
        self.expert, self.learner, self.seed = expert, learner, seed
        self.beta, self.beta_per, self.takeover_before = beta, beta_per, takeover_before
        self.rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
        self._expert_episode = False
        self.takeover_step = None if takeover_before is None else int(self.rng.integers(takeover_before))
        """This episode's step (from 0) from which the expert drives, with ``takeover_before``."""
        self._step = 0
        self.expert_steps = 0
        """Steps of this episode on which the expert's own command was executed (β-mixture, takeover)."""

    @property
    def stop_reason(self) -> str | None:
        return self.expert.stop_reason

    def reset(self, env: CornRowTurnEnv) -> None:
        self.expert.reset(env)
        self.learner.reset(env, self.seed)
        self.expert_steps = self._step = 0
        self._expert_episode = self.beta_per == "episode" and self._draw()

    def _draw(self) -> bool:
        return self.beta > 0 and bool(self.rng.uniform() < self.beta)

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> Decision | None:
        label = self.expert.act(obs, info)
        if label is None:
            return None
        # The learner sees every observation, also where the expert drives, so its history stays whole.
        command = np.asarray(self.learner.command(obs), dtype=np.float64)
        step, self._step = self._step, self._step + 1
        if self.takeover_step is not None:
            if step < self.takeover_step:
                return Decision(action=label.action, command=command, segment=label.segment, record=False)
            self.expert_steps += 1
            return Decision(action=label.action, segment=label.segment)
        if self._expert_episode or (self.beta_per == "step" and self._draw()):
            self.expert_steps += 1
            return Decision(action=label.action, segment=label.segment)
        return Decision(action=label.action, command=command, segment=label.segment)
