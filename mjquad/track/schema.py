"""Track files: the YAML format, its parsing into `Track`, and the list of shipped tracks.

A track (thesis §4.1.2) is a start pose, waypoints to pass in order, and a guiding path that
connects them. Tracks are `<name>.yaml` files found by name in the user's track folders (e.g.
<user data folder>/tracks/, see mjquad.paths) and the shipped tracks/; the track's name is the
file stem.
All positions are world coordinates in metres.

Format (top-level keys; any other key is an error, to catch typos)::

    description: Straight run through the forest, four gates.   # optional text
    scene: forest            # a scene name (models/scenes/<scene>.xml) or an .xml path
                             # relative to the track file
    train: true              # optional (default false): used for training (§4.3.1)
    eval: false              # optional (default false): used for evaluation
    clearance_m: 0.3         # optional: the margin (m) beyond the collision radius that the start,
                             # the waypoints and the whole guiding path keep from obstacles; the
                             # planner, the validation and the polynomial baseline use it. Without
                             # it: planner search radius + PLANNING_MARGIN_M, hard minimum and
                             # validation the collision radius, polynomial baseline radius +
                             # TRAJECTORY_MARGIN_M (mjquad.track.clearances)
    start:
      position: [-25.0, 0.0, 1.5]
      yaw_deg: 0.0           # optional (default 0): heading about +z, degrees
      velocity: [0, 0, 0]    # optional (default at rest), m/s
    waypoints:               # at least one, passed in this order
      - position: [-10.0, 2.0, 1.5]
        direction: [1, 0, 0] # passing direction, normal of the waypoint plane (any length)
        tolerance: 1.0       # radius (m) of the disc that must be crossed, > 0
      - position: [0.0, 2.0, 1.5]
        yaw_deg: 90          # or a horizontal passing direction as a heading about +z, degrees
                             # (0: +x, 90: +y); exactly one of direction and yaw_deg
        tolerance: 1.0
    guiding_path:            # optional list of >= 2 points; planned when absent
      - [-25.0, 0.0, 1.5]
      - [-10.6, 2.0, 1.5]

Parsing (`track_from_dict`) checks structure and numbers; `validate_track` (mjquad.track.validate)
checks the track against its scene. `mjquad.world.tracks.load_track` does both and plans a missing guiding path
(`mjquad track plan TRACK` stores it in the file instead).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mjquad.paths import find_named_files, track_dirs

TRACK_SUFFIX = ".yaml"
TOP_LEVEL_KEYS = ("description", "scene", "train", "eval", "clearance_m", "start", "waypoints",
                  "guiding_path")
START_KEYS = ("position", "yaw_deg", "velocity")
WAYPOINT_KEYS = ("position", "direction", "yaw_deg", "tolerance")
# 1e1, 5e-4: numbers to a reader, text to YAML 1.1 (which PyYAML follows) for want of a dot.
_EXPONENT_WITHOUT_DOT = re.compile(r"^[-+]?\d+[eE][-+]?\d+$")


class TrackError(ValueError):
    """A track file is missing, malformed, or inconsistent with its scene.

    file: the track file; field: the YAML path of the bad entry (e.g. 'waypoints[2].tolerance');
    value: the offending value (or None).
    """

    def __init__(self, file, field: str | None, value, why: str):
        where = f"{file}" + (f": field '{field}'" if field else "")
        shown = "" if value is None else f" = {_show(value)}"
        super().__init__(f"{where}{shown}: {why}")
        self.file = str(file)
        self.field = field
        self.value = value


def _show(value) -> str:
    if isinstance(value, np.ndarray):
        return np.array2string(value, precision=3, separator=", ", suppress_small=True)
    return repr(value)


@dataclass(frozen=True, eq=False)
class Track:
    """A parsed track. Arrays are float64, positions in metres."""

    name: str
    file: Path
    scene: str  # scene name, or an absolute .xml path
    start_position: np.ndarray  # (3,) m
    start_yaw_rad: float
    start_velocity: np.ndarray  # (3,) m/s
    waypoint_positions: np.ndarray  # (K, 3) m
    waypoint_directions: np.ndarray  # (K, 3) unit vectors
    waypoint_tolerances_m: np.ndarray  # (K,) m
    guiding_path: np.ndarray  # (P, 3) m; (0, 3) until planned when the file has none
    train: bool
    eval: bool
    description: str = ""
    clearance_m: float | None = None  # margin beyond the collision radius; None: not given

    @property
    def num_waypoints(self) -> int:
        return int(self.waypoint_positions.shape[0])

    @property
    def has_guiding_path(self) -> bool:
        return self.guiding_path.shape[0] >= 2


def _vector(file, field, value, size=3) -> np.ndarray:
    """A finite float vector of `size` entries from a YAML value, else TrackError."""
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise TrackError(file, field, value, f"must be a list of {size} numbers")
    for entry in value:
        if isinstance(entry, str) and _EXPONENT_WITHOUT_DOT.match(entry.strip()):
            raise TrackError(file, field, value, f"must be a list of {size} numbers; YAML reads an exponent "
                                                 f"without a dot as text: write {_with_dot(entry.strip())}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise TrackError(file, field, value, f"must be a list of {size} numbers")
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise TrackError(file, field, value, "must be finite")
    return array


def _number(file, field, value) -> float:
    if isinstance(value, str) and _EXPONENT_WITHOUT_DOT.match(value.strip()):
        raise TrackError(file, field, value, "must be a finite number; YAML reads an exponent without "
                                             f"a dot as text: write {_with_dot(value.strip())}")
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise TrackError(file, field, value, "must be a finite number")
    return float(value)


def _with_dot(text: str) -> str:
    mantissa, _, exponent = text.lower().partition("e")
    return f"{mantissa}.0e{exponent}"


def _flag(file, field, value) -> bool:
    if not isinstance(value, bool):
        raise TrackError(file, field, value, "must be true or false")
    return value


def _mapping(file, field, value, allowed) -> dict:
    if not isinstance(value, dict):
        raise TrackError(file, field, value, "must be a mapping")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise TrackError(file, field, None, f"unknown key(s) {', '.join(map(str, unknown))}; "
                                            f"allowed: {', '.join(allowed)}")
    return value


def _required(file, field, mapping, key):
    if key not in mapping:
        raise TrackError(file, f"{field}.{key}" if field else key, None, "is missing")
    return mapping[key]


def _parse_waypoint(file, index, raw):
    field = f"waypoints[{index}]"
    raw = _mapping(file, field, raw, WAYPOINT_KEYS)
    position = _vector(file, f"{field}.position", _required(file, field, raw, "position"))
    if ("direction" in raw) == ("yaw_deg" in raw):
        raise TrackError(file, field, None, "needs exactly one of 'direction' (a vector) and "
                                            "'yaw_deg' (a heading in degrees)")
    if "yaw_deg" in raw:
        yaw_rad = math.radians(_number(file, f"{field}.yaw_deg", raw["yaw_deg"]))
        return position, np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0]), _tolerance(
            file, field, raw)
    direction = _vector(file, f"{field}.direction", raw["direction"])
    norm = float(np.linalg.norm(direction))
    if norm < 1e-9:
        raise TrackError(file, f"{field}.direction", raw["direction"], "must not be zero")
    return position, direction / norm, _tolerance(file, field, raw)


def _tolerance(file, field, raw) -> float:
    tolerance = _number(file, f"{field}.tolerance", _required(file, field, raw, "tolerance"))
    if tolerance <= 0.0:
        raise TrackError(file, f"{field}.tolerance", raw["tolerance"], "must be > 0 (metres)")
    return tolerance


def _parse_scene(file, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise TrackError(file, "scene", value, "must be a scene name or an .xml path")
    if value.endswith(".xml"):
        path = Path(value).expanduser()
        return str(path if path.is_absolute() else (Path(file).parent / path).resolve())
    return value


def track_from_dict(raw, file="<dict>") -> Track:
    """Parse a track's YAML content (a dict). Structural checks only; raises TrackError."""
    file = Path(file)
    raw = _mapping(file, None, raw, TOP_LEVEL_KEYS)
    scene = _parse_scene(file, _required(file, None, raw, "scene"))
    start = _mapping(file, "start", _required(file, None, raw, "start"), START_KEYS)
    start_position = _vector(file, "start.position", _required(file, "start", start, "position"))
    start_yaw_rad = math.radians(_number(file, "start.yaw_deg", start.get("yaw_deg", 0.0)))
    start_velocity = (_vector(file, "start.velocity", start["velocity"]) if "velocity" in start
                      else np.zeros(3))
    waypoints = _required(file, None, raw, "waypoints")
    if not isinstance(waypoints, list) or not waypoints:
        raise TrackError(file, "waypoints", waypoints, "must be a non-empty list")
    parsed = [_parse_waypoint(file, i, w) for i, w in enumerate(waypoints)]
    guiding_path = np.zeros((0, 3))
    if raw.get("guiding_path") is not None:
        points = raw["guiding_path"]
        if not isinstance(points, list) or len(points) < 2:
            raise TrackError(file, "guiding_path", points, "must be a list of at least 2 points")
        guiding_path = np.stack([_vector(file, f"guiding_path[{i}]", p)
                                 for i, p in enumerate(points)])
        steps = np.linalg.norm(np.diff(guiding_path, axis=0), axis=-1)
        if np.all(steps < 1e-9):
            raise TrackError(file, "guiding_path", None, "all points coincide (zero length)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise TrackError(file, "description", description, "must be text")
    clearance_m = None
    if raw.get("clearance_m") is not None:
        clearance_m = _number(file, "clearance_m", raw["clearance_m"])
        if clearance_m < 0.0:
            raise TrackError(file, "clearance_m", raw["clearance_m"],
                             "must be >= 0 (metres beyond the collision radius)")
    return Track(
        name=file.stem,
        file=file,
        scene=scene,
        start_position=start_position,
        start_yaw_rad=start_yaw_rad,
        start_velocity=start_velocity,
        waypoint_positions=np.stack([p for p, _, _ in parsed]),
        waypoint_directions=np.stack([d for _, d, _ in parsed]),
        waypoint_tolerances_m=np.asarray([t for _, _, t in parsed]),
        guiding_path=guiding_path,
        train=_flag(file, "train", raw.get("train", False)),
        eval=_flag(file, "eval", raw.get("eval", False)),
        description=description,
        clearance_m=clearance_m,
    )


def read_track_yaml(path) -> dict:
    """The YAML content of a track file as a dict; TrackError on unreadable or malformed YAML."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise TrackError(path, None, None,
                         f"cannot read the track file ({error.strerror})") from error
    except UnicodeDecodeError as error:
        raise TrackError(path, None, None, f"not UTF-8 text (byte 0x{error.object[error.start]:02x} "
                                           f"at offset {error.start})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or str(error)
        raise TrackError(path, None, None, f"malformed YAML{line}: {problem}") from error
    if not isinstance(raw, dict):
        raise TrackError(path, None, raw, "must be a YAML mapping of track fields")
    return raw


def track_files() -> dict[str, Path]:
    """name -> YAML file of every track found by name (user folders first, then shipped)."""
    return find_named_files(track_dirs(), TRACK_SUFFIX)


def list_tracks(scene: str | None = None, train: bool | None = None,
                eval: bool | None = None) -> list[str]:
    """Names of the tracks found by name (the user's and the shipped ones), sorted, optionally
    filtered by scene and train/eval flags."""
    names = []
    for name, path in track_files().items():
        raw = read_track_yaml(path)
        if scene is not None and raw.get("scene") != scene:
            continue
        if train is not None and bool(raw.get("train", False)) != train:
            continue
        if eval is not None and bool(raw.get("eval", False)) != eval:
            continue
        names.append(name)
    return names


def resolve_track_path(name_or_path) -> Path:
    """Path of a track name (see list_tracks) or of an existing .yaml file; TrackError if neither."""
    text = str(name_or_path)
    path = Path(text).expanduser()
    if text.endswith((".yaml", ".yml")) or path.is_file():
        if not path.is_file():
            raise TrackError(path, None, None, "track file does not exist")
        return path.resolve()
    found = track_files().get(text)
    if found is not None:
        return found
    raise TrackError(text, None, None, unknown_track_reason())


def unknown_track_reason() -> str:
    """Why a name is no track: the names there are and the folders searched."""
    available = ", ".join(track_files()) or "(none)"
    folders = ", ".join(str(folder) for folder in track_dirs())
    return f"unknown track; available tracks: {available} (searched {folders})"


def parse_track_file(name_or_path) -> Track:
    """Read and parse a track file without scene checks or planning."""
    path = resolve_track_path(name_or_path)
    return track_from_dict(read_track_yaml(path), path)
