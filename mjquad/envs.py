"""Gymnasium IDs of mjquad, all registered here by `register_envs()`.

IDs (each: `gymnasium.make(ID, track=..., config=..., **task_overrides)` for one environment,
`gymnasium.make_vec(ID, num_envs, vectorization_mode="vector_entry_point", nthread=...)` for the
batched CPU environment). `track` is a track of the ID's scene or of a user's own scene (the
track file names its scene; see resolve_tracks), by name or as a .yaml path;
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
  MjQuad-MixedRandom-v0     procedural mixed worlds (mjquad.scene.random_mixed): the same
                            keywords as ForestRandom; each variant leaning trunks of varied
                            radius and density, walls with openings, gates, blocks, a floor
                            and for half of them a ceiling, a track that changes height, all
                            turned by a uniform yaw
                            (mjquad.task.mixed_random)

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

import dataclasses
from pathlib import Path

import gymnasium

from mjquad.task.config import TASK_VERSIONS, TaskConfig, versioned_task_config
from mjquad.track import list_tracks
from mjquad.track.schema import read_track_yaml, resolve_track_path

# ID family -> scene name
SCENES = {
    "Forest": "forest",
    "Office": "office",
    "Racing": "racing",
    "ObstacleCourse": "obstacle_course",
}
MULTI_TRACK_PREFIX = {"ForestMulti": ("forest", "forest_gen_")}
# ID families whose every reset draws a procedural variant (mjquad.task.forest_random,
# mjquad.task.mixed_random)
RANDOM_FAMILIES = ("ForestRandom", "MixedRandom")
VERSIONS = tuple(TASK_VERSIONS)  # ("v0", "v1")


class UnknownTrackError(ValueError):
    """A track name that no track folder holds."""


class UnknownEnvIdError(ValueError):
    """An env ID that register_envs() does not register."""


def families() -> list[str]:
    """Every ID family (the <Family> of MjQuad-<Family>-<version>)."""
    return list(SCENES) + list(MULTI_TRACK_PREFIX) + list(RANDOM_FAMILIES)


def env_ids() -> list[str]:
    """Every ID registered by register_envs()."""
    return [f"MjQuad-{family}-{version}" for version in VERSIONS for family in families()]


def parse_env_id(env_id: str) -> tuple[str, str]:
    """(family, version) of a registered ID, e.g. ("Forest", "v1") of "MjQuad-Forest-v1"."""
    if env_id not in env_ids():
        raise UnknownEnvIdError(f"unknown env id '{env_id}'; available: {', '.join(env_ids())}")
    family, version = env_id.removeprefix("MjQuad-").rsplit("-", 1)
    return family, version


def _task_config(config: TaskConfig | None, overrides: dict, version: str = "v0") -> TaskConfig:
    base = config if config is not None else versioned_task_config(version)
    if not overrides:
        return base
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise TypeError(f"unknown keyword argument(s) {unknown}; TaskConfig fields: "
                        f"{sorted(fields)}")
    return dataclasses.replace(base, **overrides)


def check_track_names(names) -> list[str]:
    """`names` as a list, each a track found by name or a .yaml path; UnknownTrackError if not."""
    from mjquad.track.schema import track_files, unknown_track_reason

    known = track_files()
    for name in names:
        is_file = str(name).endswith((".yaml", ".yml")) or Path(str(name)).is_file()
        if not is_file and name not in known:
            raise UnknownTrackError(f"track '{name}': {unknown_track_reason()}")
    return list(names)


def resolve_tracks(scene: str, track=None, tracks=None) -> list[str]:
    """Track names for a scene: `tracks` (a list), else [`track`], else [<scene>_0].

    A name is any track found by name (shipped or the user's, see mjquad.paths), or a path to a
    .yaml file. The track file names the scene it flies in: a user's own scene (which has no ID
    of its own) flies from any fixed-scene ID, but a track of another shipped scene is refused
    (an ID of a fixed scene never builds another shipped one). UnknownTrackError otherwise.
    """
    from mjquad.scene.registry import shipped_scene_names

    names = check_track_names(list(tracks) if tracks is not None
                              else [track if track is not None else f"{scene}_0"])
    shipped = shipped_scene_names()
    for name in names:
        file_scene = str(read_track_yaml(resolve_track_path(name)).get("scene"))
        own_scene = file_scene == scene or Path(file_scene).stem == scene
        if not own_scene and (file_scene in shipped or Path(file_scene).stem in shipped):
            raise UnknownTrackError(f"{name}: field 'scene' = {file_scene!r}: a track of another "
                                    f"scene; this env flies scene '{scene}'")
    return names


def _multi_tracks(family: str) -> tuple[str, list[str]]:
    scene, prefix = MULTI_TRACK_PREFIX[family]
    return scene, [name for name in list_tracks(scene) if name.startswith(prefix)]


def make_env(scene: str, track=None, tracks=None, config: TaskConfig | None = None,
             render_mode=None, render_camera: str = "chase", render_width: int = 640,
             render_height: int = 480, version: str = "v0", **task_overrides):
    """One MuJoCo CPU environment (entry point of every ID)."""
    from mjquad.backends.mujoco_cpu import MjQuadEnv

    return MjQuadEnv(resolve_tracks(scene, track, tracks),
                     _task_config(config, task_overrides, version),
                     render_mode=render_mode, render_camera=render_camera,
                     render_width=render_width, render_height=render_height)


def make_vector_env(num_envs: int, scene: str, track=None, tracks=None,
                    config: TaskConfig | None = None, nthread: int = 0, render_mode=None,
                    version: str = "v0", **task_overrides):
    """A batched MuJoCo CPU environment (vector entry point of every ID)."""
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    return MjQuadVectorEnv(resolve_tracks(scene, track, tracks), num_envs,
                           _task_config(config, task_overrides, version), nthread=nthread,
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
                 version: str = "v0", **task_overrides):
    """The TaskWorld of a procedural family (RANDOM_FAMILIES), for either backend.

    Variants are drawn once per machine and cached (mjquad.scene.random_forest.cache_dir);
    processes > 1 draws the missing ones over that many spawned worker processes (a script
    must then guard its top level with `if __name__ == "__main__":`)."""
    from mjquad.task import forest_random, mixed_random

    if family not in RANDOM_FAMILIES:
        raise ValueError(f"unknown procedural family '{family}'; families: {RANDOM_FAMILIES}")
    module = mixed_random if family == "MixedRandom" else forest_random
    build = (mixed_random.random_mixed_world if family == "MixedRandom"
             else forest_random.random_forest_world)
    count = module.DEFAULT_NUM_VARIANTS if num_variants is None else int(num_variants)
    return build(count, int(first_seed), _task_config(config, task_overrides, version),
                 processes=processes)


def make_random_env(family: str = "ForestRandom", num_variants: int | None = None,
                    first_seed: int = 0, config: TaskConfig | None = None, render_mode=None,
                    render_camera: str = "chase", render_width: int = 640,
                    render_height: int = 480, processes: int | None = None, version: str = "v0",
                    **task_overrides):
    """One MuJoCo CPU environment over the variants of a procedural family."""
    from mjquad.backends.mujoco_cpu import MjQuadEnv

    world = random_world(family, num_variants, first_seed, config, processes, version,
                         **task_overrides)
    return MjQuadEnv((), render_mode=render_mode, render_camera=render_camera,
                     render_width=render_width, render_height=render_height, world=world)


def make_random_vector_env(num_envs: int, family: str = "ForestRandom",
                           num_variants: int | None = None, first_seed: int = 0,
                           config: TaskConfig | None = None, nthread: int = 0, render_mode=None,
                           processes: int | None = None, version: str = "v0",
                           **task_overrides):
    """A batched MuJoCo CPU environment over the variants of a procedural family."""
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    world = random_world(family, num_variants, first_seed, config, processes, version,
                         **task_overrides)
    return MjQuadVectorEnv((), num_envs, nthread=nthread, render_mode=render_mode, world=world)


def register_envs() -> None:
    """Register every mjquad ID with Gymnasium (idempotent)."""
    for version in VERSIONS:
        for family, scene in SCENES.items():
            _register(f"MjQuad-{family}-{version}", "mjquad.envs:make_env",
                      "mjquad.envs:make_vector_env", {"scene": scene, "version": version})
        for family in MULTI_TRACK_PREFIX:
            _register(f"MjQuad-{family}-{version}", "mjquad.envs:make_multi_env",
                      "mjquad.envs:make_multi_vector_env", {"family": family, "version": version})
        for family in RANDOM_FAMILIES:
            _register(f"MjQuad-{family}-{version}", "mjquad.envs:make_random_env",
                      "mjquad.envs:make_random_vector_env", {"family": family, "version": version})


def _register(env_id: str, entry_point: str, vector_entry_point: str, kwargs: dict) -> None:
    if env_id in gymnasium.registry:
        return
    # No max_episode_steps: the task truncates at config.time_limit_s itself.
    gymnasium.register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point,
                       kwargs=kwargs, disable_env_checker=False)
