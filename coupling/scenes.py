"""Where the reference scenes live: ``demos/scenes/`` of the project (copies of the shared
reference scenes and their particle files; nothing is read from outside the project)."""
from __future__ import annotations

from pathlib import Path

SCENE_DIR = Path(__file__).resolve().parent.parent / "demos" / "scenes"
REFERENCE = ("collision_r09", "cooling_n2000", "cooling_n20000", "settle_n10000")


def reference_scene(name: str) -> Path:
    """Path of a reference scene by name (``cooling_n2000``, ...)."""
    if name not in REFERENCE:
        raise ValueError(f"reference scene {name!r} unknown; allowed: {', '.join(REFERENCE)}")
    path = SCENE_DIR / f"{name}.toml"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the reference scenes ship in demos/scenes/ of the "
                                f"project checkout (install grainbridge editable from the repository)")
    return path
