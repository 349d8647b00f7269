"""`sicdsl render` and `sicdsl run`: look at a scene, and watch one chained episode."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from sicdsl.commands.common import at_least, load_checked, load_skill_sets, require_task, valid_seed
from sicdsl.errors import UserError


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

    from sicdsl.runtime.env import make_env

    at_least("--width", width, 1)
    valid_seed("--seed", seed)
    at_least("--height", height, 1)
    checked = load_checked(spec)
    env = make_env(spec, task=require_task(checked, task), seed=seed, checked=checked)
    env.reset(seed=seed)
    iio.imwrite(out, env.render(width=width, height=height, camera=camera))
    print(out)
    return 0


def run(spec: Path, /, task: str, skills: Path | None = None, seed: int = 0, video: Path | None = None,
        open_loop: bool = False, fps: int = 10, width: int = 320, height: int = 240,
        stop: Literal["goal", "effects"] = "goal", allow_mismatch: bool = False) -> int:
    """Plan a task, chain the (shipped) skills, print each skill's outcome, and write a video of the episode.

    Args:
        spec: The .sic file.
        task: The task to run.
        skills: A skill set or a directory of seeds (default: the shipped skills, default seed).
        seed: Episode seed.
        video: Output video, .gif or .mp4 (default: ./<task>.gif).
        open_loop: Do not re-plan.
        fps: Frames per second of the video (one frame per control step at 25).
        width: Video width.
        height: Video height.
        stop: When a skill stops early: `goal` (reached what it was asked for) or `effects` (its fluents hold).
        allow_mismatch: Use --skills whose skill hash is not this spec's operator's (a warning names the difference).
    """
    import imageio.v3 as iio

    from compilers.dmc.render import render_frame
    from compilers.dmc.tasks import CONTROL_DT
    from sicdsl.chaining.executor import Executor

    at_least("--fps", fps, 1)
    valid_seed("--seed", seed)
    at_least("--width", width, 1)
    at_least("--height", height, 1)
    checked = load_checked(spec)
    require_task(checked, task)
    (d, policies), = load_skill_sets(spec, checked, skills, every_seed=False, allow_mismatch=allow_mismatch).items()
    video = video or Path(f"{task}.gif")
    if video.suffix.lower() not in (".gif", ".mp4"):
        raise UserError(f"video {video} must end in .gif or .mp4")
    frames = []
    every = max(1, round(1 / (CONTROL_DT * fps)))  # control steps per frame
    frame_s = every * CONTROL_DT  # simulated time per frame: the video plays in real time
    count = [0]

    def grab(physics) -> None:
        if count[0] % every == 0:
            frames.append(render_frame(physics, width, height, "overview"))
        count[0] += 1

    print(f"skills: {d}")
    ex = Executor(checked, task, policies, mode="open" if open_loop else "closed", frame_hook=grab, log=print, stop=stop)
    r = ex.run(seed)
    n = len(r.replans)
    print(f"{task}: {'SUCCESS' if r.success else 'FAILURE'}" + (f" ({r.failure})" if r.failure else "") +
          f", {r.env_steps} env steps, {n} re-plan{'s' * (n != 1)}")
    video.parent.mkdir(parents=True, exist_ok=True)
    if video.suffix.lower() == ".gif":
        iio.imwrite(video, frames, duration=1000 * frame_s, loop=0)
    else:
        try:
            iio.imwrite(video, frames, fps=1 / frame_s)
        except Exception as e:  # noqa: BLE001 - imageio raises several kinds when no ffmpeg plugin is installed
            raise UserError(f"cannot write {video}: {e}; use a .gif or `pip install imageio-ffmpeg`") from None
    print(f"video: {video.resolve()}")
    return 0
