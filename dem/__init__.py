"""grainbridge's particle side: soft-sphere DEM (Numba). Never imports dolfinx.

``load_scene`` / ``scene_from_dict`` read and validate a scene; ``Simulation`` runs it;
``reference_scene(name)`` is the path of a bundled reference scene (``dem/data/scenes/``).
"""
from .data import reference_scene, reference_scene_names
from .scene import Scene, SceneError, load_scene, scene_from_dict
from .simulation import RunInterrupted, Simulation, SimulationError, run_scene
from .state import ParticleState



def simulation_for(scene, threads: int = 1):
    """The engine a scene declares: ``Simulation`` (soft spheres) or the event-driven engine."""
    if scene.engine == "event":
        from .event import EventSimulation
        return EventSimulation(scene, threads=threads)
    return Simulation(scene, threads=threads)


def resume_run(run_dir, threads: int = 1):
    """Continue the run in ``run_dir`` with the engine its resolved scene.toml declares."""
    from pathlib import Path
    scene = load_scene(Path(run_dir) / "scene.toml")
    if scene.engine == "event":
        from .event import EventSimulation
        return EventSimulation.resume(run_dir, threads=threads)
    return Simulation.resume(run_dir, threads=threads)


__all__ = ["reference_scene", "reference_scene_names", "simulation_for", "resume_run", "Scene", "SceneError", "load_scene", "scene_from_dict", "Simulation", "SimulationError",
           "RunInterrupted", "run_scene", "ParticleState"]
