"""Scenes: ready-to-relax sheets with their calculator, constraints and start state,
on one protocol (:mod:`.base`).  A scene builds only the nodes and terms it uses."""

from .adaptive import adapt
from .base import (
    ParameterError,
    Scene,
    SceneCheck,
    Target,
    load_plugins,
    parameter,
    register_scene,
    registered_scenes,
    scene_class,
    scene_of,
)
from .crescent import CrescentScene, crescent
from .dcone import DConeScene
from .multilevel import cold_relax
from .ridge import RidgeScene
from .target import hold

__all__ = [
    "CrescentScene", "DConeScene", "ParameterError", "RidgeScene", "Scene", "SceneCheck", "Target",
    "adapt", "cold_relax", "crescent", "hold", "load_plugins", "parameter", "register_scene",
    "registered_scenes", "scene_class", "scene_of",
]
