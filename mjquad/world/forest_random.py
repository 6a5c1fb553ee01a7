"""The world of MjQuad-ForestRandom-v0: a bank of procedural forest variants, one per seed.

Each variant (mjquad.scene.random_forest) is a track of the bank with its own trunks
(TaskContext.trunks), so an environment that draws a track at a reset also draws a forest: the
task's SDF and both backends' depth rays read the trunks of the current track. The variants share
the scene models/scenes/forest_random.xml (the ground and the flight volume).

The track clearances build on the platform's collision radius, so variants are drawn for the
world's platform and kept in a cache per machine and radius
(mjquad.scene.random_forest.cache_dir), ≈0.13 s per variant on one core the first time.

Seeds: training uses seeds first_seed .. first_seed + num_variants - 1 (default 0 .. 1023);
evaluation on unseen forests uses seeds from HELD_OUT_FIRST_SEED on, which no training bank of
fewer than HELD_OUT_FIRST_SEED variants reaches.

waypoint_margin_m (a world keyword of the ID) draws a training bank whose trunks may stand closer
to the start and the waypoints than the default margin lets them (as some shipped tracks' do);
evaluation on unseen forests keeps the default distribution.
"""

from __future__ import annotations

from typing import Sequence

from mjquad.quad.params import Platform, load_platform
from mjquad.scene import load_scene
from mjquad.scene.random_forest import (
    SCENE_NAME,
    ForestDistribution,
    ForestVariant,
    sample_forest_variants,
)
from mjquad.scene.variant_cache import with_waypoint_margin
from mjquad.task.config import TaskConfig
from mjquad.task.obstacles import TrunkSet, trunk_set
from mjquad.world.task_world import TaskWorld, build_task_world

DEFAULT_NUM_VARIANTS = 1024
HELD_OUT_FIRST_SEED = 1_000_000


def variant_trunks(variants: Sequence[ForestVariant],
                   distribution: ForestDistribution = ForestDistribution()) -> TrunkSet:
    """The variants' trunks stacked in order, padded to the distribution's max_trunks."""
    return trunk_set([v.trunk_xy_m for v in variants], [v.trunk_radius_m for v in variants],
                     distribution.trunk_height_m, distribution.max_trunks)


def variants_world(variants: Sequence[ForestVariant], config: TaskConfig | None = None,
                   platform: Platform | None = None,
                   distribution: ForestDistribution = ForestDistribution()) -> TaskWorld:
    """A world whose tracks are the given variants, in order."""
    return build_task_world(load_scene(SCENE_NAME), [v.track for v in variants], config,
                            platform, trunks=variant_trunks(variants, distribution))


def random_forest_world(num_variants: int = DEFAULT_NUM_VARIANTS, first_seed: int = 0,
                        config: TaskConfig | None = None, platform: Platform | None = None,
                        distribution: ForestDistribution = ForestDistribution(),
                        processes: int | None = None,
                        waypoint_margin_m: float | None = None) -> TaskWorld:
    """A world of the variants of seeds first_seed .. first_seed + num_variants - 1, drawn with
    the platform's collision radius. waypoint_margin_m (m, None: the distribution's own) replaces
    the distribution's: trunks closer than the collision radius plus it to the start or a
    waypoint are removed (a new bank, cached in a folder of its own)."""
    if num_variants < 1:
        raise ValueError(f"num_variants must be >= 1, got {num_variants}")
    distribution = with_waypoint_margin(distribution, waypoint_margin_m)
    platform = platform if platform is not None else load_platform()
    seeds = range(int(first_seed), int(first_seed) + int(num_variants))
    variants = sample_forest_variants(seeds, distribution, processes,
                                      platform.collision_radius_m)
    return variants_world(variants, config, platform, distribution)
