"""Scene families (forest, office, racing, obstacle course), OBJ import, and the scene registry."""

from mjquad.scene.registry import Scene, SceneError, list_scenes, load_scene

__all__ = ["Scene", "SceneError", "list_scenes", "load_scene"]
