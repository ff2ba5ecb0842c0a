"""Data only: floor plans, the suburb, object meshes, textures.

Paths are resolved relative to this package so the assets work from an installed wheel.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent


def path(*parts: str) -> Path:
    """Absolute path of an asset, e.g. ``path("floors", "office_small.json")``."""
    return ROOT.joinpath(*parts)
