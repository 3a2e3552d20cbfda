"""Layer 5, the LeRobot plugin: the ``cornrowturn`` env config (`config`) and the policy presets in
``policy_configs/``. Imported by the distribution's entry module `lerobot_env_rowturn`."""
