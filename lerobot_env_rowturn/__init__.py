"""Entry point for LeRobot's plugin discovery, which imports the distribution by its name.

All code lives in `lerobot_rowturn`: importing it registers the gymnasium env, and importing
`lerobot_rowturn.plugin.config` registers the ``cornrowturn`` env config with LeRobot.
"""

import lerobot_rowturn  # noqa: F401
from lerobot_rowturn.plugin import config  # noqa: F401
