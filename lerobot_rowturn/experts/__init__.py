"""Layer 2, the experts: the `Controller` protocol, turn planner, MPC, slip identification, DART
perturbation, synthetic operator and the registry of experts by name. Imports `lerobot_rowturn.sim`."""
