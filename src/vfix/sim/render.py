"""Offscreen PNG snapshots of a scene with ``mujoco.Renderer``.

Needs an OpenGL backend without a display: set ``MUJOCO_GL=egl`` (Mesa llvmpipe works on
CPU-only machines) before ``mujoco`` is first imported. Renderers hold GL contexts, so each
one is closed as soon as its image is taken.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from vfix._log import logger
from vfix.errors import SimulationError
from vfix.sim.scene import Scene

CAMERAS = ("overview", "site")


def render_image(
    scene: Scene, *, camera: str = "overview", width: int = 960, height: int = 720
) -> np.ndarray:
    """Render the scene's current state.

    Args:
        scene: The scene (its ``data`` must hold up-to-date kinematics).
        camera: Name of a camera of the scene: ``"overview"`` (arm and site) or ``"site"``.
        width: Image width [px], at most 1280.
        height: Image height [px], at most 960.

    Returns:
        (height, width, 3) uint8 RGB image.

    Raises:
        SimulationError: Unknown camera, bad size or no OpenGL context (set MUJOCO_GL=egl).
    """
    if camera not in CAMERAS:
        raise SimulationError(f"camera must be one of {CAMERAS}, got {camera!r}")
    if not (0 < width <= 1280 and 0 < height <= 960):
        raise SimulationError(f"image size must be within 1280x960 px, got {width}x{height}")
    try:
        renderer = mujoco.Renderer(scene.model, height=height, width=width)
    except Exception as e:  # GL context creation fails with assorted exception types
        raise SimulationError(f"cannot create an OpenGL context ({e}); set MUJOCO_GL=egl") from e
    try:
        option = mujoco.MjvOption()
        option.sitegroup[:] = 1
        renderer.update_scene(scene.data, camera=camera, scene_option=option)
        return renderer.render().copy()
    finally:
        renderer.close()


def save_png(
    scene: Scene,
    path: str | Path,
    *,
    camera: str = "overview",
    width: int = 960,
    height: int = 720,
) -> Path:
    """Render (see :func:`render_image`) and write a PNG to ``path``; returns the path."""
    from matplotlib.image import imsave  # no pyplot: the caller's backend is untouched

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imsave(path, render_image(scene, camera=camera, width=width, height=height))
    logger.info("wrote %s", path)
    return path
