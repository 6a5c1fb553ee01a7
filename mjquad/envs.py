"""Gymnasium IDs of mjquad, all registered here by `register_envs()`.

Each ID is an EnvSpec of the registry mjquad.world.specs. Gymnasium's entry points are the CPU
backend's mjquad.backends.mujoco_cpu.make_env / make_vector_env; mjquad.backends.mjx.make_env
takes the same IDs (or specs) and the same world keywords.

IDs (each: `gymnasium.make(ID, track=..., config=..., **task_overrides)` for one environment,
`gymnasium.make_vec(ID, num_envs, vectorization_mode="vector_entry_point", nthread=...)` for the
batched CPU environment). `track` is a track of the ID's scene or of a user's own scene (the
track file names its scene; see resolve_tracks), by name or as a .yaml path;
`config` a TaskConfig; other keywords override TaskConfig fields (e.g. `eval_mode=True`,
`observation="no_depth"`); the procedural IDs take `num_variants`, `first_seed`, `processes`
and `waypoint_margin_m` instead of tracks. `waypoint_margin_m` (m, a finite float >= 0; default
None: the family's own, 0.75) is how far beyond the drone's collision radius every obstacle of a
variant keeps from its start and waypoints (gates excepted): a smaller one trains on banks with
obstacles nearer the waypoints, drawn and cached as a bank of their own.

  MjQuad-Forest-v0          forest scene, default track forest_0
  MjQuad-Office-v0          office scene, default track office_0
  MjQuad-Racing-v0          drone-racing scene, default track racing_0
  MjQuad-ObstacleCourse-v0  obstacle-course scene, default track obstacle_course_0
  MjQuad-ForestMulti-v0     the 7 generalization tracks forest_gen_0..6 (thesis §4.3.1): each
                            reset samples one of the 5 train-enabled tracks, or with
                            eval_mode=True one of the 2 eval-enabled ones
  MjQuad-ForestRandom-v0    procedural forests (mjquad.scene.random_forest): each reset samples
                            one of `num_variants` forest-and-track variants (default 1024, seeds
                            `first_seed`.. on, default 0), each with its own trunks, track and
                            planned guiding path (mjquad.world.forest_random); drawn once per
                            machine and cached, `processes=N` draws over N worker processes
  MjQuad-MixedRandom-v0     procedural mixed worlds (mjquad.scene.random_mixed): the same
                            keywords as ForestRandom; each variant leaning trunks of varied
                            radius and density, walls with openings, gates, blocks, a floor
                            and for half of them a ceiling, a track that changes height, all
                            turned by a uniform yaw
                            (mjquad.world.mixed_random)
  MjQuad-MixedTurns-v0      MixedRandom's worlds where 70 % of the tracks turn sharply (right
                            angles or a zig-zag, 4-8 waypoints) through waypoint tolerances of
                            0.3-1.0 m (mjquad.scene.random_mixed.TURNING)
  MjQuad-MixedIndoor-v0     MixedTurns' tracks inside buildings: walls across 1-3 legs with a
                            door 1.0-1.4 m wide each, upright columns, furniture and always a
                            ceiling, on the office's measures (mjquad.scene.random_mixed.INDOOR)
  MjQuad-MixedHallways-v0   MixedIndoor's worlds where the right-angle tracks run along hallways
                            1.8-2.6 m wide and turn out of them through side doors, with a wall
                            half a hallway's width past each turn
                            (mjquad.scene.random_mixed.HALLWAYS)

Every family is registered in each task version (mjquad.task.config.TASK_VERSIONS):
  v0  the thesis's task: CTBR actions at 100 Hz with 2 RK4 substeps of 5 ms, the 34-d
      observation of thesis §4.1.5, reward eq. 4.1-4.12 with the Table 5.1 coefficients,
      checkpoints, speed-limit schedule and drag randomization of §4.3; the guiding-path
      progress measure of the README's "Where we depart from the thesis".
  v1  the high-speed task: v0 with a saturating reward above the speed limit (progress paid at
      the v_max rate, no too-fast velocity penalty) and a speed limit that reaches 20 m/s at 60 %
      of training (README, "Speed").
A new version is added whenever dynamics, observation or reward change; old ones stay as they are.
"""

from __future__ import annotations

import warnings

import gymnasium

# The registry lives in the world layer (the backends read it too); these names are the public
# ones of the Gymnasium layer.
from mjquad.world.specs import (  # noqa: F401
    SPECS,
    VERSIONS,
    EnvSpec,
    UnknownEnvIdError,
    UnknownTrackError,
    check_track_names,
    env_ids,
    families,
    get_spec,
    parse_env_id,
    resolve_tracks,
)


# Gymnasium's make() tells a user of any older version to upgrade; -v0 is the thesis's task, kept
# on purpose beside -v1 (README, "Speed"), so that advice would be wrong for these IDs alone.
UPGRADE_ADVICE = r"(?s).*The environment MjQuad-\S+ is out of date"
warnings.filterwarnings("ignore", message=UPGRADE_ADVICE)


def register_envs() -> None:
    """Register every spec of mjquad.world.specs with Gymnasium (idempotent)."""
    for env_id in SPECS:
        if env_id in gymnasium.registry:
            continue
        # No max_episode_steps: the task truncates at config.time_limit_s itself.
        gymnasium.register(id=env_id, entry_point="mjquad.backends.mujoco_cpu:make_env",
                           vector_entry_point="mjquad.backends.mujoco_cpu:make_vector_env",
                           kwargs={"env": env_id}, disable_env_checker=False)
