"""Build steps that pyproject.toml cannot express.

1. The CTBR controller is a MuJoCo plugin written in C (mjquad/quad/ctbr_plugin.c). It is compiled
   as a shared library against the headers and libmujoco that the mujoco-core wheel ships, and is
   loaded at run time with mujoco.mj_loadPluginLibrary (it is not a Python extension module, it
   only borrows setuptools' compiler driver). The CPU backend's helpers (ray casting against the
   static scene and against per-track obstacles, one uniform from each env's NumPy Generator, a
   zero clock for MuJoCo's timers,
   mjquad/backends/*.c) and the compiled SDF lookups (trilinear values, lines of sight through a
   grid and past per-track obstacles, mjquad/sdf/*.c) and two steps of the task's array math
   (mjquad/task/task_math.c) are built the same way and loaded with ctypes.
2. models/, tracks/ and policies/ live at the top of the repository (the design fixes that layout);
   a wheel carries copies of them under mjquad/_data/ so an installed package finds them too.
3. train/ is installed as the leaf package mjquad_train, so `mjquad train` works from a wheel.
"""

import importlib.util
import os
import shutil

from setuptools import Extension, find_packages, setup
from setuptools.command.build_py import build_py

DATA_DIRS = ("models", "tracks", "policies")


def _mujoco_dir() -> str:
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building mjquad needs mujoco-core==4.0.1 installed (it ships mjplugin.h)")
    return list(spec.submodule_search_locations)[0]


class BuildPyWithData(build_py):
    """Copy the top-level data folders into the built package (wheel installs)."""

    def run(self):
        super().run()
        if self.editable_mode:  # an editable install reads them from the checkout
            return
        for name in DATA_DIRS:
            if os.path.isdir(name):
                target = os.path.join(self.build_lib, "mjquad", "_data", name)
                shutil.rmtree(target, ignore_errors=True)
                shutil.copytree(name, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


mujoco_dir = _mujoco_dir()
ctbr_plugin = Extension(
    "mjquad.quad.libmjquad_ctbr",
    sources=["mjquad/quad/ctbr_plugin.c"],
    include_dirs=[os.path.join(mujoco_dir, "include")],
    extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra"],
    # Link against the wheel's libmujoco by soname; at run time `import mujoco` has already loaded it,
    # and the runpath finds it beside site-packages/mjquad for wheel installs.
    extra_objects=[os.path.join(mujoco_dir, "libmujoco.so.4.0.1")],
    extra_link_args=["-Wl,-rpath,$ORIGIN/../../mujoco"],
    libraries=["m"],
)

# The ray caster's inner loops are written to be vectorized, which -O3 does. No FMA contraction:
# the trunk rays must round exactly as the NumPy expressions they replace.
cpu_backend = Extension(
    "mjquad.backends.libmjquad_cpu",
    sources=["mjquad/backends/static_rays.c", "mjquad/backends/trunk_rays.c",
             "mjquad/backends/obstacle_rays.c", "mjquad/backends/uniform_draws.c",
             "mjquad/backends/zero_clock.c"],
    include_dirs=[os.path.join(mujoco_dir, "include"), "mjquad/csrc"],
    depends=["mjquad/csrc/thread_split.h", "mjquad/csrc/obstacle_distance.h",
             "mjquad/csrc/upright_line.h"],
    extra_compile_args=["-O3", "-std=c11", "-Wall", "-Wextra", "-ffp-contract=off"],
    extra_objects=[os.path.join(mujoco_dir, "libmujoco.so.4.0.1")],
    extra_link_args=["-Wl,-rpath,$ORIGIN/../../mujoco", "-pthread"],
    libraries=["m"],
)
# No FMA contraction: the lookups must round exactly as the NumPy expressions they replace.
sdf_lookup = Extension(
    "mjquad.sdf.libmjquad_sdf",
    sources=["mjquad/sdf/trilinear.c", "mjquad/sdf/line_of_sight.c", "mjquad/sdf/trunk_sight.c",
             "mjquad/sdf/obstacle_sight.c"],
    include_dirs=["mjquad/csrc"],
    depends=["mjquad/csrc/thread_split.h", "mjquad/csrc/path_point.h",
             "mjquad/csrc/sight_walk.h", "mjquad/csrc/obstacle_distance.h"],
    extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-ffp-contract=off"],
    extra_link_args=["-pthread"],  # the line-of-sight search splits environments over threads
    libraries=["m"],
)

# The task's per-step array math for NumPy batches (closest path point, depth pooling); no FMA
# contraction, for the same reason.
task_math = Extension(
    "mjquad.task.libmjquad_task",
    sources=["mjquad/task/task_math.c"],
    extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-ffp-contract=off"],
    libraries=["m"],
)

setup(
    packages=find_packages(include=["mjquad", "mjquad.*"]) + ["mjquad_train"],
    package_dir={"mjquad_train": "train"},
    ext_modules=[ctbr_plugin, cpu_backend, sdf_lookup, task_math],
    cmdclass={"build_py": BuildPyWithData},
)
