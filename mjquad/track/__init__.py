"""Tracks: the YAML track format, waypoint and guiding-path geometry, and the path planner.

Loading a track to fly it (its scene found, its path planned and checked for a platform) is the
world layer's: mjquad.world.tracks.load_track.
"""

from mjquad.track.schema import Track, TrackError, list_tracks, parse_track_file

__all__ = ["Track", "TrackError", "list_tracks", "parse_track_file"]
