"""DART-style recovery data: perturb the executed command while recording the expert's intended one.

Two kinds of noise, both scaled by ``scale``:

- in the headland turn, as in the paper: ``omega += U(-10, 10)`` rad/s on every step, clipped to +-6;
- in the rows, bursts: with probability `BURST_PROB` per step, a constant yaw-rate offset of
  ``U(2, 4)`` rad/s (random sign) held for 0.4-0.8 s, which pushes the robot off the lane centre and
  turns it, so the expert's recovery from there is recorded.

Perturbed steps carry ``Decision.command`` and ``segment="perturbation"``. Wider initial conditions are the
env's ``init_noise_scale``. All randomness comes from one generator seeded from the episode seed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lerobot_rowturn.experts.controller import Controller, Decision
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.robot import OMEGA_MAX

TURN_NOISE = 10.0
BURST_PROB = 0.03
BURST_OMEGA = (2.0, 4.0)
BURST_STEPS = (4, 8)


class DartPerturbation:
    """Wraps a `recording.Controller`, perturbing what is executed, never what is recorded as the action."""

    def __init__(self, expert: Controller, seed: int, scale: float = 1.0) -> None:
        if scale < 0:
            raise ValueError(f"perturbation scale must be >= 0, got {scale}")
        self.expert, self.scale = expert, scale
        self.rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        self._burst_left, self._burst_omega = 0, 0.0

    @property
    def stop_reason(self) -> str | None:
        return self.expert.stop_reason

    def reset(self, env: CornRowTurnEnv) -> None:
        self.expert.reset(env)
        self._burst_left, self._burst_omega = 0, 0.0

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> Decision | None:
        decision = self.expert.act(obs, info)
        if decision is None or self.scale == 0:
            return decision
        rng, offset = self.rng, 0.0
        if info["phase"] == "headland_turn":
            self._burst_left = 0
            offset = rng.uniform(-TURN_NOISE, TURN_NOISE) * self.scale
        elif self._burst_left or rng.uniform() < BURST_PROB:
            if not self._burst_left:
                self._burst_left = int(rng.integers(BURST_STEPS[0], BURST_STEPS[1] + 1))
                self._burst_omega = rng.choice([-1.0, 1.0]) * rng.uniform(*BURST_OMEGA) * self.scale
            self._burst_left -= 1
            offset = self._burst_omega
        if offset == 0.0:
            return decision
        action = np.asarray(decision.action, dtype=np.float64)
        command = np.array([action[0], np.clip(action[1] + offset, -OMEGA_MAX, OMEGA_MAX)])
        return Decision(action=action, command=command, segment="perturbation")
