"""Tracks made ready to fly: parsed, given a guiding path and checked against their scene.

mjquad.track parses a track and checks or plans it against a scene and a collision radius that
the caller passes in; this module finds the track's scene (mjquad.scene.registry) and takes the
radius from the Platform that will fly it, so that a custom platform plans and validates with
its own radius.
"""

from __future__ import annotations

from functools import lru_cache

from mjquad.quad.params import Platform, load_platform
from mjquad.scene.registry import SceneError, load_scene, resolve_scene_path
from mjquad.track import validate as checks
from mjquad.track.schema import Track, TrackError, parse_track_file


@lru_cache(maxsize=16)
def _load_scene_cached(scene: str, mtime_ns: int):
    return load_scene(scene)


def scene_for_track(track: Track):
    """The track's Scene (cached while its MJCF file is unchanged); TrackError if unknown."""
    try:
        xml_path = resolve_scene_path(track.scene)
    except SceneError as error:
        raise TrackError(track.file, "scene", track.scene, str(error)) from error
    return _load_scene_cached(str(xml_path), xml_path.stat().st_mtime_ns)


def load_track(name_or_path, platform: Platform | None = None, validate: bool = True) -> Track:
    """Load a track by name (mjquad.track.list_tracks) or path, planning its guiding path if it
    has none, for `platform` (default models/platform.yaml).

    With validate=True the track is checked against its scene (mjquad.track.validate) with the
    platform's collision radius; raises TrackError naming the file, field and value.
    """
    track = parse_track_file(name_or_path)
    if not (validate or not track.has_guiding_path):
        return track
    platform = platform if platform is not None else load_platform()
    radius_m = float(platform.collision_radius_m)
    scene = scene_for_track(track)
    if not track.has_guiding_path:
        track = checks.with_guiding_path(track, checks.planned_path_cached(track, scene, radius_m))
    if validate:
        checks.validate_track(track, scene, radius_m)
    return track
