"""robot.mp4: the shown policies side by side, filmed by MuJoCo from the camera that follows the robot.

Each policy's world is replayed exactly as for trajectories.png (``replay``);
every ``STRIDE``-th control step its ``follow`` camera (models/point_robot.xml)
is rendered offscreen (``mujoco.Renderer``; EGL unless MUJOCO_GL says
otherwise, see sim_bridge/__init__.py) with the path so far drawn on the floor,
and the policy, episode, step and return so far are written over the frame.
Rendering only reads the simulation's state, so it changes no trajectory.

Encoder: imageio-ffmpeg's wheel ships an ffmpeg binary, so robot.mp4 (H.264)
needs nothing from the system. Where no ffmpeg can be found (a platform
without that wheel), the film is written as an animated GIF, robot.gif, by
Pillow instead, and ``write_video`` returns that path.
"""
from __future__ import annotations

import functools
import itertools
import os
from pathlib import Path
from typing import Iterator, Sequence

import mujoco
import numpy as np

from .replay import ShownPolicy, replay_steps

HEIGHT, WIDTH = 336, 448  # one policy's frame; multiples of 16, as H.264's macro blocks want
STRIDE = 2  # control steps per frame: 50 Hz control, 25 frames per second, real time
FPS = 25
CAMERA = "follow"
TRAIL_RGBA = np.array([0.85, 0.1, 0.1, 1.0], np.float32)
TRAIL_HEIGHT = 0.005  # m: the path is drawn just above the floor


class PolicyCamera:
    """One offscreen renderer for one policy's world, with the path it has driven."""

    def __init__(self, model: mujoco.MjModel, height: int = HEIGHT, width: int = WIDTH) -> None:
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as error:  # MuJoCo raises its own FatalError, or ImportError from the GL binding
            raise RuntimeError(
                f"MuJoCo could not open an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                f"{error}. Headless EGL rendering needs Mesa's EGL libraries (Debian/Ubuntu: libegl1 "
                "libegl-mesa0 libgl1-mesa-dri libgbm1 libopengl0).") from error
        self.trail: list[np.ndarray] = []

    def render(self, world) -> np.ndarray:
        self.renderer.update_scene(world.data, camera=CAMERA)
        scene = self.renderer.scene
        points = self.trail[-(scene.maxgeom - scene.ngeom):]  # what the scene has room for
        for start, end in zip(points[:-1], points[1:]):
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                TRAIL_RGBA)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, 2.0, start, end)
            scene.ngeom += 1
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


@functools.lru_cache(maxsize=None)
def _font(size: int):
    from matplotlib import font_manager
    from PIL import ImageFont

    return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)  # matplotlib's font, which has θ


def _overlay(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    font = _font(max(8, frame.shape[0] // 24))
    text = "\n".join(lines)
    left, top, right, bottom = draw.multiline_textbbox((8, 6), text, font=font)
    draw.rectangle((left - 4, top - 3, right + 4, bottom + 3), fill=(255, 255, 255))
    draw.multiline_text((8, 6), text, font=font, fill=(0, 0, 0))
    return np.asarray(image)


def film_frames(policies: Sequence[ShownPolicy], world_config: dict, seed: int, episodes: int, steps: int,
                stride: int = STRIDE, height: int = HEIGHT, width: int = WIDTH) -> Iterator[np.ndarray]:
    """The film's frames: the policies side by side, every ``stride``-th step of every episode and its last."""
    replays = zip(*[replay_steps(p, world_config, seed, episodes, steps) for p in policies])
    first = next(replays)  # the resets: each policy's world, for its renderer
    cameras = [PolicyCamera(world.model, height, width) for _, _, world, _ in first]
    returns = np.zeros(len(policies))
    try:
        for states in itertools.chain([first], replays):
            tiles = []
            for i, (policy, camera, (episode, step, world, reward)) in enumerate(zip(policies, cameras, states)):
                if step == 0:
                    camera.trail, returns[i] = [], 0.0
                returns[i] += reward
                camera.trail.append(np.array([*world.position, TRAIL_HEIGHT]))
                if step % stride == 0 or step == steps:
                    tiles.append(_overlay(camera.render(world), [
                        policy.label, f"episode {episode}, step {step}/{steps}", f"return {returns[i]:.2f}"]))
            if tiles:
                yield np.hstack(tiles)
    finally:
        for camera in cameras:
            camera.close()


def ffmpeg_available() -> bool:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return False
    return True


def write_video(policies: Sequence[ShownPolicy], world_config: dict, seed: int, episodes: int, steps: int,
                out: Path, **frame_options) -> Path:
    """Write the film to ``out`` (mp4), or next to it as .gif without an encoder; returns the path written."""
    import imageio.v2 as imageio

    frames = film_frames(policies, world_config, seed, episodes, steps, **frame_options)
    if ffmpeg_available():
        out = Path(out).with_suffix(".mp4")
        writer = imageio.get_writer(out, fps=FPS, codec="libx264", quality=7, macro_block_size=16)
    else:
        out = Path(out).with_suffix(".gif")
        print(f"no ffmpeg encoder found (imageio-ffmpeg): writing an animated GIF, {out.name}, instead of mp4")
        writer = imageio.get_writer(out, mode="I", duration=1000 / FPS, loop=0)
    with writer:
        for frame in frames:
            writer.append_data(frame)
    return out
