"""Where the package's data lives, installed or editable."""

from importlib.resources import files
from pathlib import Path

MJCF_DIR = Path(str(files("khr3hv.assets") / "mjcf"))
ROBOT_DIR = MJCF_DIR / "khr3hv"
