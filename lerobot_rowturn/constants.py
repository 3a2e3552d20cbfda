"""Layer 0: the facts that several layers share, with no imports, so that every layer may use them."""

CAMERAS = ("front", "left", "right")
"""The robot's cameras, in the order of the MJCF, the env's ``pixels`` and the raw episodes' videos."""
VIEW_ORDER = ("left", "front", "right")
"""The cameras side by side as a person looks through them (`env.render`, the teleop window, docs)."""
IMAGE_SIZE = (96, 128)
"""Default camera image (height, width) in pixels, in the env, the stages and the LeRobot config."""
DIRECTIONS = ("left", "right")
INITIAL_CONDITIONS = ("in_row", "row_end")
"""The paper's two start poses: 3.5-4 m inside the start row, or at its end (`sim.variation`)."""
MAX_EPISODE_STEPS = 300
"""30 s at 10 Hz: a skip-one turn at 0.5 m/s takes about 20 s."""
RANDOM = "random"
"""The value of a direction or initial condition that draws one per episode (``both``: an older alias)."""
RANDOM_ALIASES = (RANDOM, "both")
SEGMENTS = {"normal": 0, "perturbation": 1, "crash": 2, "recovery": 3}
"""Per-step label of what a controller was doing (a `Decision`'s ``segment``), stored as its code."""
