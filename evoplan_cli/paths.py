"""Where the project's data folders, the packaged robot descriptions and the user cache live.

The repository's top-level ``plants/``, ``recipes/`` and ``fmus/`` (the FMU sources) ship inside the
package as ``evoplan_cli/resources/``: in a source checkout or an editable install that folder holds
links to the top-level folders, in a wheel the files themselves (``pyproject.toml`` package data). So
``evoplan`` finds them from any working directory, however it is installed.
"""

from __future__ import annotations

import os
from importlib import metadata
from importlib.resources import files
from pathlib import Path

#: The packaged data folders (real files on disk: Pinocchio, CMake and fmpy read them by path).
RESOURCES = Path(str(files("evoplan_cli") / "resources"))
PLANTS_DIR = (RESOURCES / "plants").resolve()
RECIPES_DIR = (RESOURCES / "recipes").resolve()
FMUS_DIR = (RESOURCES / "fmus").resolve()
PACKAGED = {"plants": PLANTS_DIR, "recipes": RECIPES_DIR, "fmus": FMUS_DIR}


def find_data(path: str | Path) -> Path:
    """``path`` if it exists; else, for a relative ``plants/...``, ``recipes/...`` or ``fmus/...`` path, the
    packaged copy when it has one; else ``path`` unchanged (the caller reports it missing)."""
    path = Path(path)
    if path.exists() or path.is_absolute() or not path.parts or path.parts[0] not in PACKAGED:
        return path
    packaged = PACKAGED[path.parts[0]].joinpath(*path.parts[1:])
    return packaged if packaged.exists() else path


def cache_dir() -> Path:
    """evoplan's user cache: ``$XDG_CACHE_HOME/evoplan`` (default ``~/.cache/evoplan``). Nothing in it is
    precious: an entry is rebuilt when it is missing."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache") / "evoplan"


def cmeel_share() -> Path:
    """The ``cmeel.prefix/share`` folder where `example-robot-data` puts its URDFs (found through the
    installed distribution, so also from a virtual environment that sees the system's site-packages)."""
    try:
        share = Path(str(metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
    except metadata.PackageNotFoundError:
        share = None
    if share is None or not (share / "example-robot-data").is_dir():
        raise FileNotFoundError("example-robot-data is not installed: no cmeel.prefix/share/example-robot-data")
    return share
