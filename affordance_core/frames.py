"""PNG frames of one trial of a task, rendered offscreen by MuJoCo.

Rendering needs an OpenGL context: set ``MUJOCO_GL=egl`` (Mesa's EGL works
headless, with no GPU) before MuJoCo is first imported.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from affordance_core.io import atomic_path
from affordance_core.task import Task


def render_trial_frames(task: Task, scene, setup, out_dir: str | os.PathLike[str], *,
                        frame_interval_s: float | None = None, max_frames: int = 200,
                        width: int = 640, height: int = 480) -> tuple[object, list[Path]]:
    """Run one trial of ``task`` in its ``scene`` and write a frame every ``frame_interval_s`` of simulated
    time as PNG (the task's own when None: 10 ms of a blow, 50 ms of a scoop).

    The camera is the task's (``task.camera``): a side view (-Y), the swing in
    profile. Returns the trial and the frame paths.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.image
    import mujoco

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    renderer = mujoco.Renderer(scene.model, height, width)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    view = task.camera(scene)
    camera.lookat[:] = view["lookat"]
    camera.distance, camera.azimuth, camera.elevation = view["distance"], view["azimuth"], view["elevation"]
    interval = task.frame_interval_s if frame_interval_s is None else frame_interval_s
    frames: list[Path] = []
    next_time = [0.0]

    def record(model, data) -> None:
        if data.time + 1e-12 < next_time[0] or len(frames) >= max_frames:
            return
        renderer.update_scene(data, camera)
        path = out_dir / f"frame_{len(frames):04d}.png"
        with atomic_path(path) as tmp:
            matplotlib.image.imsave(tmp, np.asarray(renderer.render()), format="png")
        frames.append(path)
        next_time[0] = data.time + interval

    try:
        trial = task.run_trial(scene, setup, observer=record)
    finally:
        renderer.close()
    return trial, frames
