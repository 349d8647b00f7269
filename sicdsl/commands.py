"""Subcommands that need MuJoCo or torch: render, train, eval, run, test.

Kept apart from cli.py so that `sicdsl check` never imports them.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def render(spec: Path, /, task: str, out: Path = Path("scene.png"), seed: int = 0, width: int = 640, height: int = 480,
           camera: str = "overview") -> int:
    """Render a task's initial scene (with its goal markers) to a PNG, offscreen.

    Args:
        spec: The .sic file.
        task: The task whose scene to render.
        out: The PNG to write.
        seed: Seed of the scene sampler.
        width: Image width in pixels.
        height: Image height in pixels.
        camera: Camera: overview or side.
    """
    import imageio.v3 as iio

    from sicdsl.cli import _load, _task
    from sicdsl.runtime.env import make_env

    checked = _load(spec)
    env = make_env(spec, task=_task(checked, task), seed=seed, checked=checked)
    env.reset(seed=seed)
    iio.imwrite(out, env.render(width=width, height=height, camera=camera))
    print(out)
    return 0
