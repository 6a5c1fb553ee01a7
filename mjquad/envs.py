"""Gymnasium IDs of mjquad, all registered here by `register_envs()`.

IDs (each: `gymnasium.make(ID, track=..., config=..., **task_overrides)` for one environment,
`gymnasium.make_vec(ID, num_envs, vectorization_mode="vector_entry_point", nthread=...)` for the
batched CPU environment). `track` is a shipped track name of the ID's scene or a track .yaml path;
`config` a TaskConfig; other keywords override TaskConfig fields (e.g. `eval_mode=True`,
`observation="no_depth"`).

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
                            planned guiding path (mjquad.task.forest_random); drawn once per
                            machine and cached, `processes=N` draws over N worker processes

Version history (bump the version whenever dynamics, observation or reward change):
  v0  first release: CTBR actions at 100 Hz with 5 RK4 substeps of 2 ms, the 34-d observation of
      thesis §4.1.5, reward eq. 4.1-4.12 with the Table 5.1 coefficients, checkpoints, speed-limit
      schedule and drag randomization of §4.3.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium

from mjquad.task.config import TaskConfig, default_task_config
from mjquad.track import list_tracks

# ID family -> scene name
SCENES = {
    "Forest": "forest",
    "Office": "office",
    "Racing": "racing",
    "ObstacleCourse": "obstacle_course",
}
MULTI_TRACK_PREFIX = {"ForestMulti": ("forest", "forest_gen_")}
# ID families whose every reset draws a procedural variant (mjquad.task.forest_random)
RANDOM_FAMILIES = ("ForestRandom",)
VERSION = "v0"


class UnknownTrackError(ValueError):
    """A track name that no shipped track of the scene has."""


def env_ids() -> list[str]:
    """Every ID registered by register_envs()."""
    families = list(SCENES) + list(MULTI_TRACK_PREFIX) + list(RANDOM_FAMILIES)
    return [f"MjQuad-{family}-{VERSION}" for family in families]


def _task_config(config: TaskConfig | None, overrides: dict) -> TaskConfig:
    base = config if config is not None else default_task_config()
    if not overrides:
        return base
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise TypeError(f"unknown keyword argument(s) {unknown}; TaskConfig fields: "
                        f"{sorted(fields)}")
    return dataclasses.replace(base, **overrides)


def resolve_tracks(scene: str, track=None, tracks=None) -> list[str]:
    """Track names for a scene: `tracks` (a list), else [`track`], else [<scene>_0].

    A name must be a shipped track of the scene; a path to a .yaml file is taken as is.
    """
    names = list(tracks) if tracks is not None else [track if track is not None else f"{scene}_0"]
    available = list_tracks(scene)
    for name in names:
        if str(name).endswith((".yaml", ".yml")) or Path(str(name)).is_file():
            continue
        if name not in available:
            raise UnknownTrackError(f"unknown track '{name}' for scene '{scene}'; available "
                                    f"tracks: {', '.join(available)}")
    return names


def _multi_tracks(family: str) -> tuple[str, list[str]]:
    scene, prefix = MULTI_TRACK_PREFIX[family]
    return scene, [name for name in list_tracks(scene) if name.startswith(prefix)]


def make_env(scene: str, track=None, tracks=None, config: TaskConfig | None = None,
             render_mode=None, render_camera: str = "chase", render_width: int = 640,
             render_height: int = 480, **task_overrides):
    """One MuJoCo CPU environment (entry point of every ID)."""
    from mjquad.backends.mujoco_cpu import MjQuadEnv

    return MjQuadEnv(resolve_tracks(scene, track, tracks), _task_config(config, task_overrides),
                     render_mode=render_mode, render_camera=render_camera,
                     render_width=render_width, render_height=render_height)


def make_vector_env(num_envs: int, scene: str, track=None, tracks=None,
                    config: TaskConfig | None = None, nthread: int = 0, render_mode=None,
                    **task_overrides):
    """A batched MuJoCo CPU environment (vector entry point of every ID)."""
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    return MjQuadVectorEnv(resolve_tracks(scene, track, tracks), num_envs,
                           _task_config(config, task_overrides), nthread=nthread,
                           render_mode=render_mode)


def make_multi_env(family: str = "ForestMulti", **kwargs):
    """One environment over the generalization tracks of `family`."""
    scene, tracks = _multi_tracks(family)
    return make_env(scene, tracks=tracks, **kwargs)


def make_multi_vector_env(num_envs: int, family: str = "ForestMulti", **kwargs):
    """A batched environment over the generalization tracks of `family`."""
    scene, tracks = _multi_tracks(family)
    return make_vector_env(num_envs, scene, tracks=tracks, **kwargs)


def random_world(family: str, num_variants: int | None = None, first_seed: int = 0,
                 config: TaskConfig | None = None, processes: int | None = None,
                 **task_overrides):
    """The TaskWorld of a procedural family (RANDOM_FAMILIES), for either backend.

    Variants are drawn once per machine and cached (mjquad.scene.random_forest.cache_dir);
    processes > 1 draws the missing ones over that many spawned worker processes (a script
    must then guard its top level with `if __name__ == "__main__":`)."""
    from mjquad.task.forest_random import DEFAULT_NUM_VARIANTS, random_forest_world

    if family not in RANDOM_FAMILIES:
        raise ValueError(f"unknown procedural family '{family}'; families: {RANDOM_FAMILIES}")
    count = DEFAULT_NUM_VARIANTS if num_variants is None else int(num_variants)
    return random_forest_world(count, int(first_seed), _task_config(config, task_overrides),
                               processes=processes)


def make_random_env(family: str = "ForestRandom", num_variants: int | None = None,
                    first_seed: int = 0, config: TaskConfig | None = None, render_mode=None,
                    render_camera: str = "chase", render_width: int = 640,
                    render_height: int = 480, processes: int | None = None, **task_overrides):
    """One MuJoCo CPU environment over the variants of a procedural family."""
    from mjquad.backends.mujoco_cpu import MjQuadEnv

    world = random_world(family, num_variants, first_seed, config, processes, **task_overrides)
    return MjQuadEnv((), render_mode=render_mode, render_camera=render_camera,
                     render_width=render_width, render_height=render_height, world=world)


def make_random_vector_env(num_envs: int, family: str = "ForestRandom",
                           num_variants: int | None = None, first_seed: int = 0,
                           config: TaskConfig | None = None, nthread: int = 0, render_mode=None,
                           processes: int | None = None, **task_overrides):
    """A batched MuJoCo CPU environment over the variants of a procedural family."""
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    world = random_world(family, num_variants, first_seed, config, processes, **task_overrides)
    return MjQuadVectorEnv((), num_envs, nthread=nthread, render_mode=render_mode, world=world)


def register_envs() -> None:
    """Register every mjquad ID with Gymnasium (idempotent)."""
    for family, scene in SCENES.items():
        _register(f"MjQuad-{family}-{VERSION}", "mjquad.envs:make_env",
                  "mjquad.envs:make_vector_env", {"scene": scene})
    for family in MULTI_TRACK_PREFIX:
        _register(f"MjQuad-{family}-{VERSION}", "mjquad.envs:make_multi_env",
                  "mjquad.envs:make_multi_vector_env", {"family": family})
    for family in RANDOM_FAMILIES:
        _register(f"MjQuad-{family}-{VERSION}", "mjquad.envs:make_random_env",
                  "mjquad.envs:make_random_vector_env", {"family": family})


def _register(env_id: str, entry_point: str, vector_entry_point: str, kwargs: dict) -> None:
    if env_id in gymnasium.registry:
        return
    # No max_episode_steps: the task truncates at config.time_limit_s itself.
    gymnasium.register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point,
                       kwargs=kwargs, disable_env_checker=False)
