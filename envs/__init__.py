"""MJCF models and assets, installed as ``lerobot_rowturn.envs`` (one folder per model)."""

from pathlib import Path

ENVS_DIR = Path(__file__).resolve().parent
ROBOT_XML = ENVS_DIR / "terrasentia" / "terrasentia.xml"
SCENE_XML = ENVS_DIR / "cornfield" / "scene.xml"
