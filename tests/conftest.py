"""Shared test set-up."""

import os

# MuJoCo picks its OpenGL backend when first imported: headless EGL for the render tests.
os.environ.setdefault("MUJOCO_GL", "egl")
