"""The worlds of MjQuad-MixedRandom, MjQuad-MixedTurns, MjQuad-MixedIndoor and MjQuad-MixedHallways:
banks of procedural mixed-world variants, one per seed (MixedTurns: of the distribution
mjquad.scene.random_mixed.TURNING; MixedIndoor: of INDOOR; MixedHallways: of HALLWAYS).

Each variant (mjquad.scene.random_mixed) is a track of the bank with its own obstacles (leaning
trunks, boxes, an optional ceiling: TaskContext.trunks holds an
mjquad.task.mixed_obstacles.ObstacleSet), so an environment that draws a track at a reset also
draws a world, turned by its own yaw. The variants share the scene models/scenes/mixed_random.xml
(the ground and a flight volume that holds the patch turned by any yaw).

The track clearances build on the platform's collision radius, so variants are drawn for the
world's platform and cached per machine and radius (mjquad.scene.random_mixed.cache_dir).

Seeds: training uses seeds first_seed .. first_seed + num_variants - 1 (default 0 .. 1023);
evaluation on unseen worlds uses seeds from HELD_OUT_FIRST_SEED on, which no training bank of
fewer than HELD_OUT_FIRST_SEED variants reaches.

waypoint_margin_m (a world keyword of the IDs) draws a training bank whose obstacles may stand
closer to the start and the waypoints than the family's default margin lets them (as some shipped
tracks' do); evaluation on unseen worlds keeps the families' default distributions.
"""

from __future__ import annotations

from typing import Sequence

from mjquad.quad.params import Platform, load_platform
from mjquad.scene import load_scene
from mjquad.scene.random_mixed import (
    HALLWAYS,
    INDOOR,
    SCENE_NAME,
    TURNING,
    MixedDistribution,
    MixedVariant,
    sample_mixed_variants,
)
from mjquad.scene.variant_cache import with_waypoint_margin
from mjquad.task.config import TaskConfig
from mjquad.task.mixed_obstacles import ObstacleSet, obstacle_set
from mjquad.world.task_world import TaskWorld, build_task_world

DEFAULT_NUM_VARIANTS = 1024
# The distribution each mixed family (MjQuad-<family>) draws its variants from; they share a scene.
FAMILY_DISTRIBUTIONS = {"MixedRandom": MixedDistribution(), "MixedTurns": TURNING,
                        "MixedIndoor": INDOOR, "MixedHallways": HALLWAYS}
HELD_OUT_FIRST_SEED = 1_000_000


def variant_obstacles(variants: Sequence[MixedVariant],
                      distribution: MixedDistribution = MixedDistribution()) -> ObstacleSet:
    """The variants' obstacles stacked in order, padded to the distribution's bounds."""
    return obstacle_set([v.obstacles for v in variants], distribution.max_capsules,
                        distribution.max_boxes)


def variants_world(variants: Sequence[MixedVariant], config: TaskConfig | None = None,
                   platform: Platform | None = None,
                   distribution: MixedDistribution = MixedDistribution()) -> TaskWorld:
    """A world whose tracks are the given variants, in order."""
    return build_task_world(load_scene(SCENE_NAME), [v.track for v in variants], config,
                            platform, trunks=variant_obstacles(variants, distribution))


def random_mixed_world(num_variants: int = DEFAULT_NUM_VARIANTS, first_seed: int = 0,
                       config: TaskConfig | None = None, platform: Platform | None = None,
                       distribution: MixedDistribution = MixedDistribution(),
                       processes: int | None = None,
                       waypoint_margin_m: float | None = None) -> TaskWorld:
    """A world of the variants of seeds first_seed .. first_seed + num_variants - 1, drawn with
    the platform's collision radius. waypoint_margin_m (m, None: the distribution's own) replaces
    the distribution's: obstacles other than gates closer than the collision radius plus it to
    the start or a waypoint are removed (a new bank, cached in a folder of its own)."""
    if num_variants < 1:
        raise ValueError(f"num_variants must be >= 1, got {num_variants}")
    distribution = with_waypoint_margin(distribution, waypoint_margin_m)
    platform = platform if platform is not None else load_platform()
    seeds = range(int(first_seed), int(first_seed) + int(num_variants))
    variants = sample_mixed_variants(seeds, distribution, processes,
                                     platform.collision_radius_m)
    return variants_world(variants, config, platform, distribution)


def _family_world(family: str):
    """random_mixed_world of one family's distribution (FAMILY_DISTRIBUTIONS[family]), with the
    signature that EnvSpec.world calls a generator with."""

    def world(num_variants: int = DEFAULT_NUM_VARIANTS, first_seed: int = 0,
              config: TaskConfig | None = None, platform: Platform | None = None,
              processes: int | None = None, waypoint_margin_m: float | None = None) -> TaskWorld:
        return random_mixed_world(num_variants, first_seed, config, platform,
                                  FAMILY_DISTRIBUTIONS[family], processes, waypoint_margin_m)

    world.__name__ = world.__qualname__ = f"random_{family.removeprefix('Mixed').lower()}_world"
    world.__doc__ = f"random_mixed_world of the {family} distribution (MjQuad-{family})."
    return world


random_turns_world = _family_world("MixedTurns")
random_indoor_world = _family_world("MixedIndoor")
random_hallways_world = _family_world("MixedHallways")
