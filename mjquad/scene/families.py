"""The scene families, and the parameters of the instances shipped in models/scenes/.

`mjquad scene generate --shipped` rewrites the shipped MJCF files from these parameters, so the
files in models/scenes/ can always be reproduced.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from mjquad.scene.forest import ForestParams, generate_forest
from mjquad.scene.mjcf import SceneDescription
from mjquad.scene.obstacle_course import ObstacleCourseParams, generate_obstacle_course
from mjquad.scene.office import OfficeParams, generate_office
from mjquad.scene.racing import RacingParams, generate_racing
from mjquad.scene.random_forest import ForestDistribution, patch_scene
from mjquad.scene.random_mixed import MixedDistribution
from mjquad.scene.random_mixed import patch_scene as mixed_patch_scene

# family name -> (parameter dataclass, generator)
FAMILIES = {
    "forest": (ForestParams, generate_forest),
    "office": (OfficeParams, generate_office),
    "racing": (RacingParams, generate_racing),
    "obstacle_course": (ObstacleCourseParams, generate_obstacle_course),
    "forest_random": (ForestDistribution, patch_scene),
    "mixed_random": (MixedDistribution, mixed_patch_scene),
}

# Shipped instance name -> (family, parameters).
SHIPPED = {
    "forest": ("forest", ForestParams(seed=3)),
    "office": ("office", OfficeParams(seed=1)),
    "racing": ("racing", RacingParams(seed=2)),
    "obstacle_course": ("obstacle_course", ObstacleCourseParams(seed=4)),
    "forest_random": ("forest_random", ForestDistribution()),
    "mixed_random": ("mixed_random", MixedDistribution()),
}


def generate(family: str, name: str | None = None, seed: int | None = None,
             params=None) -> SceneDescription:
    """A scene of `family` with default (or given) parameters, optionally reseeded."""
    if family not in FAMILIES:
        raise ValueError(f"unknown scene family '{family}'; families: {', '.join(FAMILIES)}")
    params_class, generator = FAMILIES[family]
    params = params if params is not None else params_class()
    if seed is not None:
        if not hasattr(params, "seed"):
            raise ValueError(f"scene family '{family}' takes no seed (its variants are seeded "
                             "per episode, see mjquad.scene.random_forest)")
        params = replace(params, seed=seed)
    return generator(params, name=name or family)


def write_scene(description: SceneDescription, directory) -> Path:
    """Write the scene's MJCF to directory/<name>.xml; returns the path."""
    path = Path(directory) / f"{description.name}.xml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(description.to_mjcf())
    return path


def shipped_description(name: str) -> SceneDescription:
    family, params = SHIPPED[name]
    return generate(family, name=name, params=params)
