"""grainbridge's particle side: soft-sphere DEM (Numba) and the event-driven engine. Never imports
dolfinx.

``load_scene`` / ``scene_from_dict`` read and validate a scene; ``Simulation`` (soft spheres) or
``EventSimulation`` (``scene.engine = "event"``) runs it, ``simulation_for`` picks the one the
scene declares; ``reference_scene(name)`` is the path of a bundled reference scene
(``dem/data/scenes/``). Where everything lives: docs/architecture.md.
"""

from .data import reference_scene, reference_scene_names
from .event import EventSimulation
from .run import RunInterrupted, run_folder_scene
from .scene import Scene, SceneError, load_scene, scene_from_dict
from .simulation import Simulation, SimulationError, run_scene
from .state import ParticleState

_ENGINES = {"soft": Simulation, "event": EventSimulation}


def simulation_for(scene, threads: int = 1):
    """The engine a scene declares: ``Simulation`` (soft spheres) or ``EventSimulation``."""
    return _ENGINES[scene.engine](scene, threads=threads)


def resume_run(run_dir, threads: int = 1):
    """Continue the run in ``run_dir`` with the engine its resolved scene.toml declares."""
    scene = load_scene(run_folder_scene(run_dir))
    return _ENGINES[scene.engine].resume(run_dir, threads=threads)


__all__ = ["reference_scene", "reference_scene_names", "simulation_for", "resume_run", "Scene", "SceneError",
           "load_scene", "scene_from_dict", "Simulation", "EventSimulation", "SimulationError", "RunInterrupted",
           "run_scene", "ParticleState"]
