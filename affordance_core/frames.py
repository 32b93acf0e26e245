"""PNG frames of one hammering trial, rendered offscreen by MuJoCo.

Rendering needs an OpenGL context: set ``MUJOCO_GL=egl`` (Mesa's EGL works
headless, with no GPU) before MuJoCo is first imported.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from affordance_core.io import atomic_path
from affordance_core.sim import Scene, Trial, TrialSetup, run_trial


def render_trial_frames(scene: Scene, setup: TrialSetup, out_dir: str | os.PathLike[str], *,
                        frame_interval_s: float = 0.01, max_frames: int = 200,
                        width: int = 640, height: int = 480) -> tuple[Trial, list[Path]]:
    """Run one trial and write a frame every ``frame_interval_s`` of simulated time as PNG.

    The camera looks at the nail from the side (-Y), so the swing and the
    blow are seen in profile. Returns the trial and the frame paths.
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
    nail_x = scene.params.target_distance_m
    # The elbow sits level with the nail head; the raised tool reaches up to tool_radius_m above it.
    camera.lookat[:] = [0.5 * (nail_x + scene.pivot_m[0]), 0.0, scene.pivot_m[2] + 0.3 * scene.tool_radius_m]
    camera.distance = 2.6 * max(scene.tool_radius_m, 0.15)
    camera.azimuth, camera.elevation = 90.0, -8.0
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
        next_time[0] = data.time + frame_interval_s

    try:
        trial = run_trial(scene, setup, observer=record)
    finally:
        renderer.close()
    return trial, frames
