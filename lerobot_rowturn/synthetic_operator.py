"""A synthetic teleoperator: a noisy, delayed, over-correcting driver with deliberate crashes and recoveries.

For headless, large-scale "teleop-style" demonstrations (source ``teleop_synthetic``). The operator
follows the planner's turn (`planner.plan_turn`, moved earlier or later by a per-episode turn offset)
with a PD law on the cross-track and heading errors of the pose it saw ``reaction_delay`` steps ago,
plus the path's curvature as feed-forward; its gains are scaled by a per-episode over-correction factor
and its yaw-rate command carries slowly varying (Ornstein-Uhlenbeck) noise; its cruise speed is drawn
per episode and wanders. With probability ``crash_rate`` per episode it veers into a corn row (in the
start lane when there is room, else in the target lane), pushes on briefly, stops, backs out while
straightening up and realigns on the path before carrying on.

Per-step labels (`recording.Decision.segment`): ``crash`` from the start of the veer until the operator
starts backing out, ``recovery`` while it backs out and realigns, ``normal`` otherwise. Backing out
starts well within the env's stuck window (2 s), and the reverse turns the robot so it does not retrace
its approach. Everything random comes from one generator seeded by the episode seed.
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_rowturn.env import OMEGA_MAX, CornRowTurnEnv
from lerobot_rowturn.episodes import SEGMENTS, list_episodes
from lerobot_rowturn.planner import CROSS_ROW_CLEARANCE, plan_turn, smooth_path
from lerobot_rowturn.planner import Path as TurnPath
from lerobot_rowturn.recording import Decision
from lerobot_rowturn.task import STUCK_WINDOW_S, wrap_angle

SOURCE = "teleop_synthetic"
Range = tuple[float, float]


@dataclass(frozen=True)
class SyntheticOperatorConfig:
    """The driver model's parameters; ranges are drawn once per episode."""

    reaction_delay: tuple[int, int] = (1, 3)
    """Steps (0.1 s each) between what the operator sees and what it does."""
    cruise_speed: Range = (0.35, 0.5)
    """Forward speed (m/s) in the rows."""
    turn_speed: float = 0.25
    """Forward speed (m/s) on the tightest part of the turn."""
    speed_wander: float = 0.08
    """Relative amplitude of the slow speed variation."""
    yaw_gain: float = 0.17
    """The operator's idea of real yaw rate per commanded omega."""
    k_cross: float = 2.5
    """Desired yaw rate (rad/s) per m of cross-track error."""
    k_heading: float = 1.2
    """Desired yaw rate (rad/s) per rad of heading error."""
    overcorrection: Range = (1.0, 1.5)
    """Factor on both gains: above 1 the operator over-steers and overshoots."""
    steer_noise: float = 1.0
    """Standard deviation (rad/s) of the noise on the omega command."""
    noise_time: float = 0.6
    """Correlation time (s) of the steering noise."""
    turn_offset: Range = (-0.05, 0.2)
    """Shift (m) of the turn: negative turns early, positive late."""
    crash_rate: float = 0.5
    """Probability that an episode contains a deliberate crash into a row."""
    start_row_share: float = 0.7
    """Share of crashes placed in the start lane when it leaves room (else in the target lane)."""
    push_time: Range = (0.0, 0.15)
    """How long (s) the operator keeps pushing after touching the corn."""
    backout_distance: Range = (0.3, 0.45)
    """How far (m) it reverses before realigning."""
    backout_speed: float = 0.6

    def __post_init__(self) -> None:
        if not 0.0 <= self.crash_rate <= 1.0:
            raise ValueError(f"crash_rate must be in [0, 1], got {self.crash_rate}")
        if min(self.reaction_delay) < 0:
            raise ValueError(f"reaction_delay must be >= 0 steps, got {self.reaction_delay}")


VEER = (0.3, 4.0)
"""Speed (m/s) and yaw-rate command (rad/s) while veering into a row."""
PUSH_SPEED = 0.2
REALIGN_OMEGA = 3.0
"""Largest yaw-rate command (rad/s) while realigning: the robot must keep moving (stuck rule)."""
SKID_LOSS = 0.04
"""Forward speed (m/s) lost per rad/s of commanded omega, in the stuck guard's motion prediction."""
VEER_HEADING = np.deg2rad(45.0)
VEER_TIMEOUT_S = 2.0
BACKOUT_TIMEOUT_S = 2.5
ALIGNED_HEADING = np.deg2rad(10.0)
ALIGNED_CROSS = 0.1
STUCK_GUARD = 0.16
"""Distance (m) from the position 2 s earlier below which a recovery changes course (stuck rule: 0.1 m)."""
ALIGNED_S = 0.3
"""How long (s) the robot must stay aligned before a recovery counts as done."""


class SyntheticOperator:
    """`recording.Controller` imitating a human teleoperator from privileged state (pose, field, task)."""

    def __init__(self, seed: int, config: SyntheticOperatorConfig | None = None) -> None:
        self.config = config or SyntheticOperatorConfig()
        self.rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
        self.stop_reason: str | None = None
        self.path: TurnPath | None = None

    # -- episode setup --------------------------------------------------------------------------------

    def reset(self, env: CornRowTurnEnv) -> None:
        cfg, rng = self.config, self.rng
        field, task = env.field, env.task
        self.dt = env.control_dt
        base = plan_turn(field, task, float(env.pose[0]))
        turn_x = float(base.xy[np.argmax(np.abs(base.curvature) > 0.5 / base.radius), 0])
        limit = field.far_x - CROSS_ROW_CLEARANCE - base.radius
        turn_x = min(turn_x + rng.uniform(*cfg.turn_offset), max(limit, turn_x))
        self.path = smooth_path(field, task, float(env.pose[0]), base.radius, turn_x)
        self.index = 0
        self.history: deque[np.ndarray] = deque(maxlen=round(STUCK_WINDOW_S / self.dt) + 1)
        lo, hi = cfg.reaction_delay
        self.seen: deque[np.ndarray] = deque(maxlen=int(rng.integers(lo, hi + 1)) + 1)
        self.cruise = rng.uniform(*cfg.cruise_speed)
        self.gain = rng.uniform(*cfg.overcorrection)
        self.noise, self.wander, self.wander_phase = 0.0, 0.0, rng.uniform(0, 2 * np.pi)
        self.t = 0.0
        self.start_lane_end = field.lane_end_x(task.start_lane)
        self.target_lane_end = field.lane_end_x(task.target_lane)
        self.target_lane = task.target_lane
        self.mode = "normal"
        self.crash_at: tuple[str, float] | None = None
        if rng.uniform() < cfg.crash_rate:
            room = self.start_lane_end - float(env.pose[0])
            where = "start_row" if room > 2.2 and rng.uniform() < cfg.start_row_share else "target_row"
            at = rng.uniform(0.3, room - 1.6) if where == "start_row" else rng.uniform(0.2, 0.4)
            self.crash_at = (where, at)
        self.crashes = self.recoveries = 0
        self.stop_reason = None

    # -- the driver -----------------------------------------------------------------------------------

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> Decision:
        pose = np.asarray(info["pose"], dtype=np.float64)
        self.seen.append(pose)
        self.history.append(pose[:2])
        self.t += self.dt
        self._update_noise()
        if self.mode == "normal" and self._crash_due(pose, info):
            self.mode, self.mode_t = "veer", 0.0
            self.veer_sign = float(self.rng.choice([-1.0, 1.0]))
            self.crash_at = None
            self.crashes += 1
        if self.mode == "normal":
            return Decision(action=self._track(self.seen[0], self.cruise))
        return self._crash_step(pose, info)

    def _update_noise(self) -> None:
        cfg, rng = self.config, self.rng
        a = np.exp(-self.dt / cfg.noise_time)
        self.noise = a * self.noise + np.sqrt(1 - a * a) * cfg.steer_noise * rng.standard_normal()
        self.wander = cfg.speed_wander * np.sin(2 * np.pi * self.t / 6.0 + self.wander_phase)

    def _nearest(self, xy: np.ndarray) -> int:
        p = self.path
        lo = int(np.searchsorted(p.s, p.s[self.index] - 0.5))
        hi = int(np.searchsorted(p.s, p.s[self.index] + 1.0, side="right"))
        return lo + int(np.argmin(np.sum((p.xy[lo:hi] - xy) ** 2, axis=1)))

    def _errors(self, pose: np.ndarray) -> tuple[float, float, float]:
        """(cross-track, heading error, curvature ahead) of ``pose`` against the path; past its end, the
        target lane's centre line."""
        p = self.path
        self.index = self._nearest(pose[:2])
        i = self.index
        heading = p.heading[i]
        cross = p.cross_track(pose[:2], i)
        ahead = int(np.searchsorted(p.s, p.s[i] + 0.15))
        kappa = float(p.curvature[min(ahead, len(p) - 1)]) if i < len(p) - 1 else 0.0
        return cross, wrap_angle(heading - pose[2]), kappa

    def _track(self, seen: np.ndarray, cruise: float) -> np.ndarray:
        """PD steering on the (delayed) pose, curvature feed-forward, noise; speed slowed for the curve."""
        cfg = self.config
        cross, heading_error, kappa = self._errors(seen)
        v = cruise * (1.0 + self.wander)
        if abs(kappa) > 0.3:
            v = min(v, cfg.turn_speed * (1.0 + self.wander))
        rate = kappa * v + self.gain * (cfg.k_heading * heading_error - cfg.k_cross * cross)
        omega = rate / cfg.yaw_gain + self.noise
        return np.array([v, np.clip(omega, -OMEGA_MAX, OMEGA_MAX)])

    def _crash_due(self, pose: np.ndarray, info: dict[str, Any]) -> bool:
        if self.crash_at is None:
            return False
        where, at = self.crash_at
        if where == "start_row":
            return info["phase"] == "start_row" and info["distance"] >= at
        return info["lane"] == self.target_lane and self.target_lane_end - pose[0] >= at

    def _crash_step(self, pose: np.ndarray, info: dict[str, Any]) -> Decision:
        """One step of the crash (veer, push, stop) and recovery (back out, realign) manoeuvre."""
        cfg = self.config
        self.mode_t += self.dt
        _, heading_error, _ = self._errors(pose)
        turning = abs(heading_error) < VEER_HEADING  # then straight on into the row
        veer = np.array([VEER[0], self.veer_sign * VEER[1] * turning])
        if self.mode == "veer":
            if info["in_contact"] or self.mode_t > VEER_TIMEOUT_S:
                self.mode, self.mode_t = "push", 0.0
                self.push_s = self.rng.uniform(*cfg.push_time)
            return Decision(veer, segment="crash")
        if self.mode == "push":
            if self.mode_t >= self.push_s:
                self.mode, self.mode_t = "stop", 0.0
            return Decision(np.array([PUSH_SPEED, 0.0]), segment="crash")
        if self.mode == "stop":
            self.mode, self.mode_t = "backout", 0.0
            self.backout_from = pose[:2].copy()
            self.backout_m = self.rng.uniform(*cfg.backout_distance)
            self.touched_free = False
            return Decision(np.zeros(2), segment="crash")
        if self.mode == "backout":
            _, heading_error, _ = self._errors(pose)
            backed = np.linalg.norm(pose[:2] - self.backout_from)
            # straight back while touching (turning wedges the robot in the stalks), then straighten up
            omega = 0.0 if info["in_contact"] else np.clip(0.8 * heading_error / cfg.yaw_gain, -4.0, 4.0)
            command = np.array([-cfg.backout_speed, omega])
            self.touched_free |= not info["in_contact"]
            done = (backed >= self.backout_m and not info["in_contact"]) or self.mode_t > BACKOUT_TIMEOUT_S
            if (
                done
                or (self.touched_free and info["in_contact"])
                or self._margin(pose, command) < STUCK_GUARD
            ):
                self.mode, self.mode_t, self.aligned_s = "realign", 0.0, 0.0
            else:
                return Decision(command, segment="recovery")
        cross, heading_error, _ = self._errors(pose)  # realign: slow, careful tracking on the true pose
        aligned = abs(heading_error) < ALIGNED_HEADING and abs(cross) < ALIGNED_CROSS
        self.aligned_s = self.aligned_s + self.dt if aligned else 0.0
        if self.aligned_s >= ALIGNED_S:
            self.mode = "normal"
            self.recoveries += 1
        command = self._track(pose, cfg.turn_speed)
        command[1] = np.clip(command[1], -REALIGN_OMEGA, REALIGN_OMEGA)
        if self._margin(pose, command) < STUCK_GUARD:  # about to trip the stuck rule: try something else
            turns = (-REALIGN_OMEGA, 0.0, REALIGN_OMEGA)
            candidates = [command, *(np.array([v, w]) for v in (0.4, -0.4) for w in turns)]
            command = max(candidates, key=lambda c: self._margin(pose, c))
        return Decision(command, segment="recovery")

    def _margin(self, pose: np.ndarray, command: np.ndarray, steps: int = 3) -> float:
        """Smallest distance, over the next ``steps`` steps holding ``command``, between the predicted
        position and the position the env's stuck rule will compare it with (2 s earlier)."""
        history, cfg = self.history, self.config
        if len(history) < history.maxlen:
            return np.inf
        x, y, yaw = pose
        v = np.sign(command[0]) * max(abs(command[0]) - SKID_LOSS * abs(command[1]), 0.0)
        margin = np.inf
        for j in range(1, steps + 1):
            yaw += cfg.yaw_gain * command[1] * self.dt
            x += v * np.cos(yaw) * self.dt
            y += v * np.sin(yaw) * self.dt
            margin = min(margin, float(np.hypot(x - history[j][0], y - history[j][1])))
        return margin


def crash_stats(out: Path, seeds: list[int] | None = None) -> dict[str, float]:
    """``crash_rate`` (share of episodes with a crash label) and ``recovery_rate`` (share with a crash,
    then a recovery back to normal driving, and success) over the synthetic-operator episodes in ``out``."""
    crashed = recovered = total = 0
    for path in list_episodes(out):
        meta_file, steps_file = path / "meta.json", path / "steps.npz"
        if not path.name.startswith(SOURCE) or not steps_file.is_file():
            continue
        meta = json.loads(meta_file.read_text())
        if seeds is not None and meta["seed"] not in seeds:
            continue
        with np.load(steps_file) as npz:
            segment = npz["segment"]
        total += 1
        crash = np.flatnonzero(segment == SEGMENTS["crash"])
        if len(crash):
            crashed += 1
            after = segment[crash[-1] :]
            recovery = np.flatnonzero(after == SEGMENTS["recovery"])
            if (
                len(recovery)
                and (after[recovery[-1] :] == SEGMENTS["normal"]).any()
                and meta["outcome"]["success"]
            ):
                recovered += 1
    return {
        "crash_rate": round(crashed / max(total, 1), 4),
        "recovery_rate": round(recovered / max(total, 1), 4),
    }


def from_args(seed: int, args: object) -> SyntheticOperator:
    """`collect` expert factory: the default configuration with ``--crash-rate``."""
    return SyntheticOperator(seed, SyntheticOperatorConfig(crash_rate=args.crash_rate))
