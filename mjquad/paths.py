"""Where the data lives: the shipped models/, tracks/ and policies/, and the user's own folders.

In a checkout or an editable install the shipped data are the repository's top-level folders; a
wheel carries copies under mjquad/_data/ (see setup.py). Nothing is ever written there by a
command: imported scenes and the user's tracks live in data folders outside the package, each
holding `scenes/<name>.xml` and `tracks/<name>.yaml`. Scenes and tracks are found by name in

1. every folder of $MJQUAD_PATH, in order (separated by the platform's path separator, ':' on
   Linux and macOS);
2. the user data folder: $MJQUAD_USER_DIR, else the platform's user-data directory
   (platformdirs: ~/.local/share/mjquad on Linux, ~/Library/Application Support/mjquad on
   macOS), which is where `mjquad scene import` writes;
3. the shipped data.

The first folder holding a name wins.
"""

import os
from pathlib import Path

import platformdirs

_PACKAGE_DIR = Path(__file__).resolve().parent
USER_DIR_ENV = "MJQUAD_USER_DIR"
SEARCH_PATH_ENV = "MJQUAD_PATH"


def _data_dir(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / "_data" / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"mjquad data folder '{name}' not found: looked in {_PACKAGE_DIR / '_data' / name} "
        f"and {_PACKAGE_DIR.parent / name}; reinstall the package"
    )


def models_dir() -> Path:
    """Folder of the shipped MJCF models, platform parameters and baked SDFs."""
    return _data_dir("models")


def tracks_dir() -> Path:
    """Folder of the shipped track YAML files."""
    return _data_dir("tracks")


def policies_dir() -> Path:
    """Folder of shipped trained policies."""
    return _data_dir("policies")


def user_data_dir() -> Path:
    """The user's data folder (scenes/ and tracks/): $MJQUAD_USER_DIR or the platform's."""
    override = os.environ.get(USER_DIR_ENV, "").strip()
    if override:
        return Path(override).expanduser().resolve()
    return Path(platformdirs.user_data_dir("mjquad", appauthor=False))


def user_scenes_dir() -> Path:
    """Where `mjquad scene import` writes scenes by default."""
    return user_data_dir() / "scenes"


def user_tracks_dir() -> Path:
    """Where the user's own tracks go to be found by name."""
    return user_data_dir() / "tracks"


def user_folders() -> list[Path]:
    """The data folders searched before the shipped data: $MJQUAD_PATH's, then the user's."""
    listed = os.environ.get(SEARCH_PATH_ENV, "")
    folders = [Path(entry).expanduser().resolve() for entry in listed.split(os.pathsep)
               if entry.strip()]
    return folders + [user_data_dir()]


def scene_dirs() -> list[Path]:
    """Folders searched for scene MJCF files, first match wins (module docstring)."""
    return [folder / "scenes" for folder in user_folders()] + [models_dir() / "scenes"]


def track_dirs() -> list[Path]:
    """Folders searched for track YAML files, first match wins (module docstring)."""
    return [folder / "tracks" for folder in user_folders()] + [tracks_dir()]


def find_named_files(folders, suffix: str) -> dict[str, Path]:
    """name -> file of every `<name><suffix>` in folders; the first folder holding a name wins.

    Sorted by name. Folders that do not exist are skipped; files whose name starts with '.'
    (temporary files of an unfinished write) are not names.
    """
    found: dict[str, Path] = {}
    for folder in folders:
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob(f"*{suffix}")):
            name = path.name[: -len(suffix)]
            if not name.startswith(".") and path.is_file():
                found.setdefault(name, path)
    return dict(sorted(found.items()))
