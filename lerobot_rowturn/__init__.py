"""lerobot-rowturn: corn-field row turning on MuJoCo, with experts and LeRobot integration.

Importing the package registers ``CornRowTurn-v0`` with gymnasium, so both
``gym.make("CornRowTurn-v0")`` (after ``import lerobot_rowturn``) and
``gym.make("lerobot_rowturn:CornRowTurn-v0")`` work. LeRobot's env config lives in
`lerobot_rowturn.plugin.config`, imported by the plugin entry module `lerobot_env_rowturn`, so that
using the env alone does not import torch.
"""

import os

# Headless rendering by default (EGL works on GPUs and on Mesa's CPU renderer); set MUJOCO_GL to override.
os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's CPU renderer (llvmpipe) rasterises in the calling thread: its worker threads cost more than they
# save on camera images this small (1.2-1.5x the step rate at 96x128, the same at 240x320 for 1.35x less
# CPU; benchmarks/README.md). Read when the GL library starts, so before the first render; GPUs ignore it.
os.environ.setdefault("LP_NUM_THREADS", "0")

from gymnasium.envs.registration import register, registry  # noqa: E402

from lerobot_rowturn.constants import MAX_EPISODE_STEPS  # noqa: E402

ENV_ID = "CornRowTurn-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID, entry_point="lerobot_rowturn.sim.env:CornRowTurnEnv", max_episode_steps=MAX_EPISODE_STEPS
    )
