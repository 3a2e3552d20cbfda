"""What changes from episode to episode besides the field: light, camera exposure and the start pose.

`FieldConfig` names the field's ranges; these name the rest: ``(low, high)`` pairs and ``+-`` half-widths,
each drawn uniformly.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AppearanceRanges:
    sun_elevation_deg: tuple[float, float] = (30.0, 80.0)
    sun_warmth: tuple[float, float] = (-0.05, 0.08)
    """Red raised and blue lowered by this fraction (negative: a cooler light)."""
    sun_intensity: tuple[float, float] = (0.55, 0.9)
    ambient: tuple[float, float] = (0.25, 0.45)
    exposure_gain: tuple[float, float] = (0.85, 1.15)
    white_balance_gain: tuple[float, float] = (0.95, 1.05)
    """Per colour channel, on top of the exposure."""
    sensor_noise_std: tuple[float, float] = (1.0, 5.0)
    """Grey levels of white noise per pixel, drawn once per episode."""


@dataclass(frozen=True)
class StartPoseRanges:
    """Where an initial condition puts the robot in its start lane; the half-widths scale with the env's
    ``init_noise_scale`` (lateral capped at `MAX_LATERAL_OFFSET`)."""

    back_from_row_end: tuple[float, float]
    """Distance (m) of the robot's centre before the start row's end."""
    lateral_half_width: float
    """The offset (m) from the lane centre is drawn from +-this."""
    yaw_half_width_deg: float


APPEARANCE = AppearanceRanges()
START_POSES = {
    "in_row": StartPoseRanges(
        (3.5, 4.0), 0.13, 5.0
    ),  # the paper's: 3.5-4 m before the end, +-0.13 m, +-5 deg
    "row_end": StartPoseRanges((0.25, 0.5), 0.08, 5.0),  # the robot's front at the end of the row
}
"""The paper's two initial conditions."""
MAX_LATERAL_OFFSET = 0.2
