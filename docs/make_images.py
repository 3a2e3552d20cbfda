"""Writes the README's camera picture: the three camera views and a bird's-eye view, in three fields."""

from pathlib import Path

import cv2
import numpy as np

from lerobot_rowturn.constants import VIEW_ORDER
from lerobot_rowturn.sim.env import CornRowTurnEnv

OUT = Path(__file__).parent


def main() -> None:
    rows = []
    for preset, seed, init in (("default", 3, "row_end"), ("default", 8, "in_row"), ("paper", 5, "row_end")):
        env = CornRowTurnEnv(
            preset, image_height=192, image_width=256, camera_noise=False, render_mode="rgb_array"
        )
        obs, _ = env.reset(seed=seed, options={"initial_condition": init})
        cams = [obs["pixels"][c] for c in VIEW_ORDER]
        view = np.concatenate([*cams, env.birdseye(192)], axis=1)
        label = f"{preset} preset, {env.task_description}, {init}: left | front | right | bird's-eye"
        cv2.putText(view, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(view)
        env.close()
    cv2.imwrite(str(OUT / "camera_views.png"), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))


if __name__ == "__main__":
    main()
