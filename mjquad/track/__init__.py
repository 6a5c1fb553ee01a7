"""Tracks: the YAML track format, waypoint and guiding-path geometry, and the path planner."""

from mjquad.track.schema import Track, TrackError, list_tracks, load_track

__all__ = ["Track", "TrackError", "list_tracks", "load_track"]
