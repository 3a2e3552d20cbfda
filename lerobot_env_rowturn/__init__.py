"""Entry point for LeRobot's plugin discovery, which imports the distribution by its name.

All code lives in `lerobot_rowturn`; importing it registers the gymnasium env and the LeRobot env config.
"""

import lerobot_rowturn  # noqa: F401
