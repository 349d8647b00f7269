"""Offscreen frames of a compiled scene, with one clear error when OpenGL is missing or misconfigured."""

from __future__ import annotations

import os
import sys

import numpy as np

from sicdsl.errors import SicError

CAMERAS = ("overview", "side")
HOW_TO = ("install EGL (Debian: libegl1) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or MUJOCO_GL=osmesa "
          "before anything imports MuJoCo or dm_control")


class RenderError(SicError):
    """Offscreen rendering is not possible on this machine as configured."""


def backend() -> str:
    """The OpenGL backend dm-control loaded (`egl`, `osmesa`, `glfw`, or `disable`), or the one it will load."""
    render = sys.modules.get("dm_control._render")
    chosen = getattr(render, "BACKEND", None) if render is not None else None
    return str(chosen or os.environ.get("MUJOCO_GL") or "glfw")


def render_frame(physics, width: int, height: int, camera: str = "overview") -> np.ndarray:
    """An RGB frame (height x width x 3, uint8) of the scene from one of its cameras."""
    if camera not in CAMERAS:
        raise RenderError(f"unknown camera `{camera}` (cameras: {', '.join(CAMERAS)})")
    if width < 1 or height < 1:
        raise RenderError(f"a frame needs a positive size, not {width}x{height}")
    used = backend()
    if used in ("off", "disable", "disabled", "false", "0"):
        raise RenderError(f"no OpenGL backend for offscreen rendering was found; {HOW_TO}")
    if used == "glfw" and not os.environ.get("DISPLAY"):
        raise RenderError("MuJoCo was imported with MUJOCO_GL=glfw (a window system), and this machine has no display; "
                          f"{HOW_TO}")
    try:
        return physics.render(height=height, width=width, camera_id=camera)
    except Exception as e:  # noqa: BLE001 - PyOpenGL and dm-control fail in many ways; one sentence for all
        fallback = (" (libEGL is installed but gave no context, as in many containers: MUJOCO_GL=osmesa is the "
                    "software fallback)") if used == "egl" else ""
        raise RenderError(f"offscreen rendering with MuJoCo's {used} backend failed ({type(e).__name__}){fallback}; "
                          f"{HOW_TO}") from None
