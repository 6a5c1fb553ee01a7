"""Shared test set-up."""

import os

# MuJoCo picks its OpenGL backend when first imported: headless EGL for the render tests.
os.environ.setdefault("MUJOCO_GL", "egl")

# Procedural forest variants are cached per machine (mjquad.scene.random_forest.cache_dir): the
# tests draw theirs into a fresh folder of their own, never a user's cache.
if "MJQUAD_CACHE" not in os.environ:
    import tempfile

    os.environ["MJQUAD_CACHE"] = tempfile.mkdtemp(prefix="mjquad-test-cache-")

# Imported scenes and the user's tracks go to the user data folder (mjquad.paths): the tests use
# a fresh one of their own, never a user's, and never the repository's models/ or tracks/.
if "MJQUAD_USER_DIR" not in os.environ:
    import tempfile

    os.environ["MJQUAD_USER_DIR"] = tempfile.mkdtemp(prefix="mjquad-test-user-")
os.environ.pop("MJQUAD_PATH", None)
