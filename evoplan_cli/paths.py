"""Where the project's data folders and the packaged robot descriptions live."""

from __future__ import annotations

import sysconfig
from pathlib import Path

#: Repository root (the package is installed in editable mode, see README).
PROJECT_ROOT = Path(__file__).resolve().parent.parent
PLANTS_DIR = PROJECT_ROOT / "plants"
RECIPES_DIR = PROJECT_ROOT / "recipes"
FMUS_DIR = PROJECT_ROOT / "fmus"


def cmeel_share() -> Path:
    """The ``cmeel.prefix/share`` folder in site-packages, where `example-robot-data` puts its URDFs."""
    for key in ("purelib", "platlib"):
        share = Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share"
        if (share / "example-robot-data").is_dir():
            return share
    raise FileNotFoundError(
        "example-robot-data is not installed: no cmeel.prefix/share/example-robot-data in site-packages"
    )
