"""Files that ship inside the ``dem`` package: the reference scenes.

``scenes/NAME.toml`` with their particle files in ``scenes/init/`` (each scene names its file
relative to itself). They are package data, read through :mod:`importlib.resources`, so they are
found the same way from a checkout, an editable install and an installed wheel::

    from dem import load_scene, reference_scene
    scene = load_scene(reference_scene("cooling_n2000"))

``grainbridge run NAME`` runs one by name (:func:`scene_path` turns a name or a path into a file).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def scene_dir() -> Path:
    """The folder of the reference scenes inside the installed package. A file-system path (wheels
    and editable installs are unpacked): the scene loader reads each particle file beside its scene."""
    return Path(str(resources.files(__name__) / "scenes"))


def reference_scene_names() -> list[str]:
    """Names of the bundled reference scenes (``collision_r09``, ``cooling_n2000``, ...), sorted."""
    return sorted(p.stem for p in scene_dir().glob("*.toml"))


def reference_scene(name: str) -> Path:
    """Path of the bundled reference scene ``name`` (e.g. ``"settle_n10000"``)."""
    names = reference_scene_names()
    if name not in names:
        raise ValueError(f"reference scene {name!r} unknown; bundled: {', '.join(names)}")
    return scene_dir() / f"{name}.toml"


def scene_path(scene: str | Path) -> Path:
    """A scene file given as a path, or the name of a bundled reference scene. An existing file
    wins over a bundled scene of the same name."""
    path = Path(scene)
    if path.is_file():
        return path
    if str(scene) in reference_scene_names():
        return reference_scene(str(scene))
    raise ValueError(f"scene {str(scene)!r} is neither a file nor a bundled scene; "
                     f"bundled: {', '.join(reference_scene_names())}")
