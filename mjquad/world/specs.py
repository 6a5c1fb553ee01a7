"""The registry of environments: one `EnvSpec` per ID `MjQuad-<Family>-<version>`.

A spec says what an ID flies and under which task version:
  kind "scene"       one fixed scene and its tracks (default track <scene>_0);
  kind "multi_track" the tracks of a scene whose names start with a prefix, sampled per reset;
  kind "procedural"  a bank of variants drawn by a generator (mjquad.world.forest_random,
                     mjquad.world.mixed_random), each a scene-and-track of its own.
`spec.world(...)` assembles the TaskWorld that both backends build an environment from
(mjquad.backends.mujoco_cpu.make_env, mjquad.backends.mjx.make_env, which take a spec or its
ID); the Gymnasium registration (mjquad.envs), the trainers and evaluation read the same specs.

Versions are mjquad.task.config.TASK_VERSIONS: every family is registered in each, `-v0` the
thesis's task, and a change of task semantics adds a version instead of changing one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from mjquad.task.config import TASK_VERSIONS, TaskConfig, versioned_task_config

VERSIONS = tuple(TASK_VERSIONS)  # ("v0", "v1")
KINDS = ("scene", "multi_track", "procedural")


class UnknownEnvIdError(ValueError):
    """An env ID that the registry does not hold."""


class UnknownTrackError(ValueError):
    """A track name that no track folder holds, or a track the env cannot fly."""


@dataclass(frozen=True)
class EnvSpec:
    """One registered environment (the module docstring gives the kinds)."""

    family: str
    version: str
    kind: str
    scene: str  # the scene flown; for "procedural", the generator's shared scene
    track_prefix: str = ""  # "multi_track": the tracks of `scene` whose names start with this
    # "procedural": "<module of mjquad.world>:<function>" that draws a bank of variants, called
    # as function(num_variants, first_seed, config, platform=..., processes=...,
    # waypoint_margin_m=...)
    generator: str = ""
    summary: str = ""  # one line for listings

    @property
    def id(self) -> str:
        return f"MjQuad-{self.family}-{self.version}"

    @property
    def is_procedural(self) -> bool:
        return self.kind == "procedural"

    def task_config(self, config: TaskConfig | None = None, **overrides) -> TaskConfig:
        """`config` (default: this version's TaskConfig) with TaskConfig fields overridden; a
        TypeError names any keyword that is not a field."""
        base = config if config is not None else versioned_task_config(self.version)
        if not overrides:
            return base
        fields = {f.name for f in dataclasses.fields(TaskConfig)}
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise TypeError(f"{self.id}: unknown keyword argument(s) {unknown}; TaskConfig "
                            f"fields: {sorted(fields)}")
        return dataclasses.replace(base, **overrides)

    def multi_tracks(self, eval_only: bool = False) -> list[str]:
        """The tracks of a "multi_track" spec, in name order (eval_only: the eval-enabled ones)."""
        from mjquad.track import list_tracks

        names = list_tracks(self.scene, eval=True) if eval_only else list_tracks(self.scene)
        return [name for name in names if name.startswith(self.track_prefix)]

    def tracks(self, track=None, tracks=None) -> list[str]:
        """The track names an env of this spec flies: `tracks`, else [`track`], else the spec's
        own (<scene>_0, or every track of a multi-track spec). A procedural spec draws its own
        and refuses both."""
        if self.kind == "procedural":
            if track is not None or tracks is not None:
                raise ValueError(f"{self.id} draws its own tracks; it takes num_variants, "
                                 f"first_seed and waypoint_margin_m, not track={track!r} / "
                                 f"tracks={tracks!r}")
            return []
        if self.kind == "multi_track" and track is None and tracks is None:
            return self.multi_tracks()
        return resolve_tracks(self.scene, track, tracks)

    def evaluation_track(self) -> str | None:
        """The track a periodic evaluation flies: <scene>_0, the first eval-enabled track of a
        multi-track spec, None for a procedural one."""
        if self.kind == "procedural":
            return None
        if self.kind == "multi_track":
            names = self.multi_tracks(eval_only=True)
            return names[0] if names else None
        return f"{self.scene}_0"

    def world(self, track=None, tracks=None, config: TaskConfig | None = None, platform=None,
              num_variants: int | None = None, first_seed: int = 0,
              processes: int | None = None, waypoint_margin_m: float | None = None,
              **task_overrides):
        """The TaskWorld of this spec (mjquad.world.task_world), for either backend.

        track/tracks: names or .yaml paths (not for procedural specs); config and
        task_overrides: see task_config; platform: mjquad.quad.params.Platform (default
        models/platform.yaml); num_variants, first_seed, processes: the procedural bank
        (variants are drawn once per machine and cached; processes > 1 draws the missing ones
        over that many spawned worker processes, so a script must then guard its top level
        with `if __name__ == "__main__":`); waypoint_margin_m: the bank's margin beyond the
        collision radius from the start and the waypoints to any obstacle (m, finite, >= 0;
        None: the family's default, mjquad.track.clearances.PROCEDURAL_WAYPOINT_MARGIN_M).
        """
        config = self.task_config(config, **task_overrides)
        if self.kind != "procedural":
            if (num_variants is not None or first_seed != 0 or processes is not None
                    or waypoint_margin_m is not None):
                raise ValueError(f"{self.id} flies fixed tracks; num_variants, first_seed, "
                                 f"processes and waypoint_margin_m are for the procedural "
                                 f"families")
            from mjquad.world.task_world import load_task_world

            return load_task_world(self.tracks(track, tracks), config, platform)
        self.tracks(track, tracks)  # refuses tracks
        import importlib

        module_name, function = self.generator.split(":")
        module = importlib.import_module(f"mjquad.world.{module_name}")
        count = module.DEFAULT_NUM_VARIANTS if num_variants is None else int(num_variants)
        return getattr(module, function)(count, int(first_seed), config, platform=platform,
                                         processes=processes, waypoint_margin_m=waypoint_margin_m)


def _family_specs(version: str) -> list[EnvSpec]:
    return [
        EnvSpec("Forest", version, "scene", "forest",
                summary="forest scene, default track forest_0"),
        EnvSpec("Office", version, "scene", "office",
                summary="office scene, default track office_0"),
        EnvSpec("Racing", version, "scene", "racing",
                summary="drone-racing scene, default track racing_0"),
        EnvSpec("ObstacleCourse", version, "scene", "obstacle_course",
                summary="obstacle-course scene, default track obstacle_course_0"),
        EnvSpec("ForestMulti", version, "multi_track", "forest", track_prefix="forest_gen_",
                summary="the 7 generalization tracks forest_gen_0..6 (thesis §4.3.1): each reset "
                        "samples a train-enabled one, or with eval_mode=True an eval-enabled one"),
        EnvSpec("ForestRandom", version, "procedural", "forest_random",
                generator="forest_random:random_forest_world",
                summary="procedural forests: each reset samples one of num_variants "
                        "forest-and-track variants"),
        EnvSpec("MixedRandom", version, "procedural", "mixed_random",
                generator="mixed_random:random_mixed_world",
                summary="procedural mixed worlds (leaning trunks, walls with openings, gates, "
                        "blocks, ceilings, any heading): the keywords of ForestRandom"),
        EnvSpec("MixedTurns", version, "procedural", "mixed_random",
                generator="mixed_random:random_turns_world",
                summary="MixedRandom's worlds where 70 % of the tracks turn sharply (right "
                        "angles or a zig-zag) through tight waypoints: the keywords of "
                        "ForestRandom"),
        EnvSpec("MixedIndoor", version, "procedural", "mixed_random",
                generator="mixed_random:random_indoor_world",
                summary="MixedTurns' tracks inside buildings: doors, columns, furniture and a "
                        "ceiling on the office's measures: the keywords of ForestRandom"),
        EnvSpec("MixedHallways", version, "procedural", "mixed_random",
                generator="mixed_random:random_hallways_world",
                summary="MixedIndoor's worlds where the right-angle tracks run along hallways "
                        "and turn out of them through side doors: the keywords of ForestRandom"),
    ]


SPECS: dict[str, EnvSpec] = {spec.id: spec for version in VERSIONS
                             for spec in _family_specs(version)}


def env_ids() -> list[str]:
    """Every registered ID, version by version."""
    return list(SPECS)


def families() -> list[str]:
    """Every ID family (the <Family> of MjQuad-<Family>-<version>), in registry order."""
    return list(dict.fromkeys(spec.family for spec in SPECS.values()))


def get_spec(env: str | EnvSpec) -> EnvSpec:
    """The spec of an ID (a spec is returned as it is); UnknownEnvIdError lists the IDs."""
    if isinstance(env, EnvSpec):
        return env
    try:
        return SPECS[env]
    except (KeyError, TypeError):
        raise UnknownEnvIdError(f"unknown env id {env!r}; available: {', '.join(SPECS)}") from None


def parse_env_id(env_id: str) -> tuple[str, str]:
    """(family, version) of a registered ID, e.g. ("Forest", "v1") of "MjQuad-Forest-v1"."""
    spec = get_spec(env_id)
    return spec.family, spec.version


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
    from mjquad.track.schema import read_track_yaml, resolve_track_path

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
