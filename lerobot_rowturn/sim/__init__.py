"""Layer 1, the simulator: procedural field and corn, the MuJoCo world, the robot's facts, cameras, task
rules and the gymnasium env. Imports only `lerobot_rowturn.constants` and the MJCF assets."""
