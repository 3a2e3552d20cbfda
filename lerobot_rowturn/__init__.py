"""lerobot-rowturn: corn-field row turning on MuJoCo, with experts and LeRobot integration.

Importing the package registers ``CornRowTurn-v0`` with gymnasium, so both
``gym.make("CornRowTurn-v0")`` (after ``import lerobot_rowturn``) and
``gym.make("lerobot_rowturn:CornRowTurn-v0")`` work.
"""

import importlib.util
import os

# Headless rendering by default (EGL works on GPUs and on Mesa's CPU renderer); set MUJOCO_GL to override.
os.environ.setdefault("MUJOCO_GL", "egl")

from gymnasium.envs.registration import register, registry  # noqa: E402

ENV_ID = "CornRowTurn-v0"
MAX_EPISODE_STEPS = 300
"""30 s at 10 Hz: a skip-one turn at 0.5 m/s takes about 20 s."""

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="lerobot_rowturn.env:CornRowTurnEnv", max_episode_steps=MAX_EPISODE_STEPS)

# The LeRobot env config is registered only where LeRobot is installed, so the env works on its own.
if importlib.util.find_spec("lerobot") is not None:
    from lerobot_rowturn import lerobot_config  # noqa: F401
