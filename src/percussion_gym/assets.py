"""Locate the packaged MJCF assets (``assets/ur3_mjcf``).

In a wheel they live inside the package (``percussion_gym/assets``); in a source
checkout or an editable install they stay at the repository root. Both are found.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from percussion_gym.errors import PercussionGymError


def assets_dir() -> Path:
    """Return the folder that holds ``ur3_mjcf/`` (raises if the install is broken)."""
    packaged = Path(str(resources.files("percussion_gym"))) / "assets"
    if (packaged / "ur3_mjcf").is_dir():
        return packaged
    checkout = Path(__file__).resolve().parents[2] / "assets"
    if (checkout / "ur3_mjcf").is_dir():
        return checkout
    raise PercussionGymError(
        f"percussion_gym assets not found: looked in {packaged} and {checkout}; "
        "reinstall the package (the wheel ships percussion_gym/assets/ur3_mjcf)"
    )


def asset_path(*parts: str) -> Path:
    """Path of one asset file, e.g. ``asset_path("ur3_mjcf", "ur3.xml")``."""
    path = assets_dir().joinpath(*parts)
    if not path.exists():
        raise PercussionGymError(f"asset {'/'.join(parts)} not found in {assets_dir()}")
    return path
