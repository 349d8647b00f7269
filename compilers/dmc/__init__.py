"""dm-control compilers: MJCF scenes, L, L⁻¹, goal encodings and Task classes from a checked spec.

MuJoCo's renderer picks its OpenGL backend when dm_control is first imported, from `MUJOCO_GL`. Unless the
user chose one, this package chooses before any of its modules imports dm_control: EGL (offscreen, on a GPU
or Mesa's software EGL) where libEGL is installed, else OSMesa where it is, else none (rendering then fails
with a clear error, see `compilers/dmc/render.py`, while everything else works). A display is never needed.
"""

import ctypes.util
import os


def _choose_gl_backend() -> str:
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return "disable"


if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = _choose_gl_backend()
