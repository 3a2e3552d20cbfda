"""The synthetic operator: seeded crash rates, crash/recovery labels against the env's contacts."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_rowturn.env import CornRowTurnEnv
from lerobot_rowturn.episodes import SEGMENTS, read_episode
from lerobot_rowturn.recording import run_episode
from lerobot_rowturn.synthetic_operator import SOURCE, SyntheticOperator, SyntheticOperatorConfig, crash_stats


@pytest.fixture(scope="module")
def env():
    env = CornRowTurnEnv(image_height=48, image_width=64, initial_condition="in_row", camera_noise=False)
    yield env
    env.close()


class Log:
    """Records each decision's segment next to the info it was made from."""

    def __init__(self, operator: SyntheticOperator) -> None:
        self.operator, self.segments, self.in_contact = operator, [], []

    @property
    def stop_reason(self) -> str | None:
        return self.operator.stop_reason

    def reset(self, env: CornRowTurnEnv) -> None:
        self.operator.reset(env)

    def act(self, obs, info):
        decision = self.operator.act(obs, info)
        self.segments.append(decision.segment)
        self.in_contact.append(info["in_contact"])
        return decision


def test_planned_crash_share_follows_the_rate(env):
    env.reset(seed=0)
    for rate in (0.0, 0.3, 1.0):
        planned = []
        for seed in range(60):
            operator = SyntheticOperator(seed, SyntheticOperatorConfig(crash_rate=rate))
            operator.reset(env)
            planned.append(operator.crash_at is not None)
        assert abs(np.mean(planned) - rate) <= 0.12, rate
    with pytest.raises(ValueError, match="crash_rate"):
        SyntheticOperatorConfig(crash_rate=1.5)


def test_no_crash_labels_at_rate_zero(env):
    for seed in (0, 1):
        log = Log(SyntheticOperator(seed, SyntheticOperatorConfig(crash_rate=0.0)))
        run_episode(env, log, seed=seed, source=SOURCE, max_steps=120)
        assert set(log.segments) == {"normal"}


def test_every_episode_crashes_at_rate_one_and_crashes_meet_the_corn(env):
    config = SyntheticOperatorConfig(crash_rate=1.0, start_row_share=1.0)
    for seed in (0, 1, 2):
        log = Log(SyntheticOperator(seed, config))
        outcome, _ = run_episode(env, log, seed=seed, source=SOURCE, max_steps=90)
        segments, contact = np.array(log.segments), np.array(log.in_contact)
        crash = np.flatnonzero(segments == "crash")
        assert len(crash) and contact[crash].any(), seed  # the labelled crash touches the corn
        assert "recovery" in segments[crash[-1] :], seed  # and is followed by a recovery
        assert outcome["contacts"] >= 1


def test_recorded_episode_is_labelled_and_counted(env, tmp_path):
    operator = SyntheticOperator(3, SyntheticOperatorConfig(crash_rate=1.0, start_row_share=1.0))
    outcome, path = run_episode(env, operator, seed=3, source=SOURCE, out_dir=tmp_path, max_steps=300)
    ep = read_episode(path)
    assert ep.meta["source"] == "teleop_synthetic" and path.name == "teleop_synthetic-0000003"
    segment = ep.steps["segment"]
    crash = segment == SEGMENTS["crash"]
    assert crash.any() and ep.steps["in_contact"][crash].any()
    assert np.diff(ep.steps["contacts"])[crash[1:]].sum() >= 1  # a contact onset inside the crash
    stats = crash_stats(tmp_path)
    assert stats["crash_rate"] == 1.0
    assert stats["recovery_rate"] == (1.0 if outcome["success"] and operator.recoveries else 0.0)
