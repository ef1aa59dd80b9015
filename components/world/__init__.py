"""Scenes: environments (tabletop; later box), object placement, cameras, and the scene data types."""
from components.world.environment import make_environment, register_environment, sample_scene, scene_seed
from components.world.scene import SceneGeometry, SceneObject

__all__ = ["SceneGeometry", "SceneObject", "make_environment", "register_environment", "sample_scene", "scene_seed"]
