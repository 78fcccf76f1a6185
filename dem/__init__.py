"""grainbridge's particle side: soft-sphere DEM (Numba). Never imports dolfinx.

``load_scene`` / ``scene_from_dict`` read and validate a scene; ``Simulation`` runs it.
"""
from .scene import Scene, SceneError, load_scene, scene_from_dict
from .simulation import RunInterrupted, Simulation, SimulationError, run_scene
from .state import ParticleState

__all__ = ["Scene", "SceneError", "load_scene", "scene_from_dict", "Simulation", "SimulationError",
           "RunInterrupted", "run_scene", "ParticleState"]
