"""Where the shipped data lives: models/, tracks/ and policies/.

In a checkout or an editable install they are the repository's top-level folders; a wheel carries
copies under mjquad/_data/ (see setup.py).
"""

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / "_data" / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"mjquad data folder '{name}' not found: looked in {_PACKAGE_DIR / '_data' / name} "
        f"and {_PACKAGE_DIR.parent / name}; reinstall the package"
    )


def models_dir() -> Path:
    """Folder of MJCF models, platform parameters and baked SDFs."""
    return _data_dir("models")


def tracks_dir() -> Path:
    """Folder of track YAML files."""
    return _data_dir("tracks")


def policies_dir() -> Path:
    """Folder of shipped trained policies."""
    return _data_dir("policies")
