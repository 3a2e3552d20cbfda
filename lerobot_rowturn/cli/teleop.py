"""Drive the robot by hand in a pygame window and record raw episodes (source ``teleop``).

The window shows the three cameras (left | front | right) above a bird's-eye view of the headland with
the target lane shaded and the trajectory in red, and a status panel (state, time, speed and yaw rate,
phase, contacts, episode count). It runs in real time at the control rate (10 Hz). An episode saves
itself when the env ends it (success or failure) or at the step limit; it can also be finished early,
discarded or re-recorded. Episode ``i`` uses seed ``seed + i``, skipping seeds already on disk; a
discarded episode's seed is skipped, a re-recorded one is driven again. Closing the window or Ctrl-C
ends the session: finished episodes stay, the one in progress is dropped. It needs a display (X11 or
Wayland); without one it stops with an error (``SDL_VIDEODRIVER=dummy`` runs it headless on purpose).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_rowturn.cli import options
from lerobot_rowturn.cli.stages import HelpFormatter
from lerobot_rowturn.constants import VIEW_ORDER
from lerobot_rowturn.experts.teleop import KEYMAP, MAX_STEPS, TeleopSession

CAMERA_HEIGHT_PX = 192
BIRDSEYE_PX = 320
HEADLESS_DRIVERS = ("dummy", "offscreen")
"""SDL video drivers that show nothing; SDL falls back to ``offscreen`` when it finds no display."""
PANEL = (20, 20, 24)
TEXT = (230, 230, 230)


class TeleopWindow:
    """The teleop window on a pygame ``screen``: the cameras, a bird's-eye view and a status panel; its
    `draw` is a `TeleopSession`'s."""

    def __init__(self, screen: Any) -> None:
        import pygame

        self.screen = screen
        self.font = pygame.font.Font(None, 22)

    def draw(
        self, session: TeleopSession, obs: dict[str, Any], info: dict[str, Any], command: np.ndarray
    ) -> None:
        import pygame

        from lerobot_rowturn.sim.robot import OMEGA_MAX, V_MAX

        screen = self.screen
        screen.fill(PANEL)
        x = 0
        # The paper's cameras, those of them the rig has; a rig's other cameras are recorded, not shown.
        pixels = obs.get("pixels", {})  # none with the rig without cameras
        for cam in [c for c in VIEW_ORDER if c in pixels]:
            image = pixels[cam]
            h, w = image.shape[:2]
            size = (round(w * CAMERA_HEIGHT_PX / h), CAMERA_HEIGHT_PX)
            surface = pygame.transform.scale(pygame.surfarray.make_surface(image.swapaxes(0, 1)), size)
            screen.blit(surface, (x, 0))
            x += size[0] + 2
        bird = session.env.birdseye(BIRDSEYE_PX)
        screen.blit(pygame.surfarray.make_surface(bird.swapaxes(0, 1)), (0, CAMERA_HEIGHT_PX + 2))
        v, omega = info["velocity"]
        t = float(session.env.data.time)
        state = "REC" if session.recording else "READY"
        lines = [
            f"{state}   t = {t:5.1f} s   seed {session.seed}   {session.env.task_description}",
            f"speed {v:+.2f} m/s (cmd {command[0]:+.2f})",
            f"yaw rate {omega:+.2f} rad/s (cmd {command[1]:+.2f})",
            f"phase {info['phase']}   lane {info['lane']}   contacts {info['contacts']}",
            f"episodes saved {len(session.saved)}   discarded {session.discarded}",
            session.message,
            "",
            "Enter start/finish   Backspace discard",
            "R re-record   Space stop   Esc quit",
        ]
        for i, line in enumerate(lines):
            text = self.font.render(line, True, (255, 90, 90) if i == 0 and session.recording else TEXT)
            screen.blit(text, (BIRDSEYE_PX + 12, CAMERA_HEIGHT_PX + 12 + 22 * i))
        self._bar(command[0] / V_MAX, CAMERA_HEIGHT_PX + 12 + 22 * 10, "v")
        self._bar(command[1] / OMEGA_MAX, CAMERA_HEIGHT_PX + 12 + 22 * 11, "omega")
        pygame.display.flip()

    def _bar(self, fraction: float, y: int, label: str) -> None:
        import pygame

        x0, half = BIRDSEYE_PX + 80, 150
        self.screen.blit(self.font.render(label, True, TEXT), (BIRDSEYE_PX + 12, y))
        pygame.draw.rect(self.screen, (70, 70, 80), (x0, y, 2 * half, 14))
        width = round(np.clip(fraction, -1, 1) * half)
        pygame.draw.rect(self.screen, (90, 200, 120), (x0 + min(half, half + width), y, abs(width), 14))
        pygame.draw.line(self.screen, TEXT, (x0 + half, y - 2), (x0 + half, y + 16))


def window_size(image_height: int, image_width: int) -> tuple[int, int]:
    """Pixel size of the teleop window for cameras of the given size."""
    cams = 3 * round(image_width * CAMERA_HEIGHT_PX / image_height) + 4
    return max(cams, BIRDSEYE_PX + 480), CAMERA_HEIGHT_PX + 2 + BIRDSEYE_PX


def require_display() -> None:
    """Raise `ValueError` unless SDL (initialised) has a display to show the window on; a headless driver
    named in ``SDL_VIDEODRIVER`` (as the tests do) is taken as meant."""
    import pygame

    driver = pygame.display.get_driver() if pygame.display.get_init() else None
    if driver is not None and (
        driver not in HEADLESS_DRIVERS or driver in os.environ.get("SDL_VIDEODRIVER", "").split(",")
    ):
        return
    found = [f"{k}={os.environ[k]}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(k)]
    raise ValueError(
        "teleop needs a display for its window and SDL found none "
        f"({', '.join(found) or 'DISPLAY and WAYLAND_DISPLAY are unset'}; video driver {driver!r}); "
        "run it on a desktop, over ssh -X, or under a virtual display: xvfb-run -a rowturn teleop ..."
    )


class _HelpFormatter(argparse.RawDescriptionHelpFormatter, HelpFormatter):
    """The stages' help, with the key map's line breaks kept."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = _HelpFormatter
    parser.epilog = KEYMAP
    parser.add_argument("--out", type=Path, required=True, help="folder of raw episodes")
    parser.add_argument(
        "--device", choices=("keyboard", "gamepad"), default="keyboard", help="input device (see the key map)"
    )
    parser.add_argument("--seed", type=int, default=0, help="episode i uses seed + i (seeds on disk skipped)")
    parser.add_argument("--episodes", type=int, default=0, help="stop after this many saved (0: until quit)")
    options.add_task_arguments(parser, direction="left", initial_condition="in_row")
    options.add_image_arguments(parser)
    options.add_state_features_argument(parser)
    options.add_lidar_clutter_argument(parser)
    parser.add_argument("--max-speed", type=float, default=0.6, help="largest forward speed command (m/s)")
    parser.add_argument(
        "--max-steps", type=int, default=MAX_STEPS, help="step limit per episode (10 per second)"
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    # SDL's accelerated window surface takes a GL context of its own on X11, which then clashes with the
    # env's EGL renderer (EGL_BAD_ACCESS); a plain software surface is all the window needs.
    os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")
    import pygame

    from lerobot_rowturn.data.teleop import record_session
    from lerobot_rowturn.experts.teleop import Driver, GamepadDriver, KeyboardDriver
    from lerobot_rowturn.sim.env import CornRowTurnEnv

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    env = CornRowTurnEnv(**options.env_kwargs(args))
    pygame.init()
    try:
        require_display()
        if args.device == "gamepad":
            pygame.joystick.init()
            if not pygame.joystick.get_count():
                raise ValueError("no gamepad found (pygame.joystick.get_count() == 0)")
            pad = pygame.joystick.Joystick(0)
            print(f"gamepad: {pad.get_name()}")
            driver: Driver = GamepadDriver(v_max=args.max_speed)
        else:
            driver = KeyboardDriver(v_max=args.max_speed)
        pygame.display.set_caption("rowturn teleop")
        screen = pygame.display.set_mode(window_size(args.image_height, args.image_width))
        session = TeleopSession(env, driver, draw=TeleopWindow(screen).draw)
        return record_session(
            session, args.out, seed=args.seed, episodes=args.episodes, max_steps=args.max_steps
        )
    finally:
        pygame.quit()
        env.close()
