"""Dataset card templates, installed as ``lerobot_rowturn.datasets_cards``."""

from pathlib import Path

CARDS_DIR = Path(__file__).resolve().parent
