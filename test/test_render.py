"""MuJoCo offscreen rendering of the robot (EGL, headless): frames, films, and no effect on the simulation.

These tests must fail, not skip, when rendering breaks: the machines this runs
on have no display, so a broken EGL set-up shows up here first.
"""
import xml.etree.ElementTree as ET

import sim_bridge.world as world_module  # first: sim_bridge picks MuJoCo's EGL backend before mujoco is imported

import imageio.v2 as imageio
import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

from dpo_ros.experiments import video
from dpo_ros.experiments.replay import ShownPolicy
from dpo_ros.experiments.setups import load_factory_theta
from sim_bridge.world import World

FAULTY = ShownPolicy("factory θ, 20° fault", load_factory_theta(), 20.0)
HEALTHY = ShownPolicy("factory θ, no fault", load_factory_theta(), 0.0)
ENV = {"compass_offset_deg": 20.0}
SMALL = {"height": 96, "width": 128}


def stripped_model_xml() -> str:
    """point_robot.xml without anything that only rendering uses: the model as it was before them."""
    root = ET.parse(world_module.MODEL_PATH).getroot()
    for tag in ("visual", "asset"):
        root.remove(root.find(tag))
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "camera" or child.get("name") == "goal_marker":
                parent.remove(child)
    floor = root.find(".//geom[@name='floor']")
    floor.attrib.pop("material")
    floor.set("size", "5 5 0.1")
    floor.set("rgba", "0.8 0.8 0.8 1")
    root.find(".//geom[@name='pointarrow']").attrib.pop("rgba")
    root.find(".//light").attrib.pop("castshadow")
    return ET.tostring(root, encoding="unicode")


def trajectory(world: World, steps: int, camera=None) -> bytes:
    """Observations, rewards and the full physics state of a faulty factory run that reaches goals."""
    theta, chunks = load_factory_theta(), []
    obs = world.reset(seed=3)
    for _ in range(steps):
        obs, reward, _ = world.step(np.clip(theta @ obs, -1, 1))
        if camera is not None:
            camera.render(world)
        chunks += [obs.tobytes(), np.float64(reward).tobytes(), world.data.qpos.tobytes(), world.data.qvel.tobytes(),
                   world.goal.tobytes()]
    assert world.goals_reached > 0  # goal respawns are covered too
    return b"".join(chunks)


def test_rendering_and_its_model_additions_change_no_simulated_number(tmp_path, monkeypatch):
    steps = 400
    plain = trajectory(World(ENV), steps)
    camera = video.PolicyCamera(World(ENV).model, **SMALL)
    try:
        rendered = trajectory(World(ENV), steps, camera)  # a frame after every step
    finally:
        camera.close()
    assert rendered == plain
    stripped = tmp_path / "point_robot.xml"
    stripped.write_text(stripped_model_xml())
    monkeypatch.setattr(world_module, "MODEL_PATH", stripped)
    bare = World(ENV)
    assert bare.model.ncam == 0 and bare.model.nmat == 0  # the strip removed what rendering added
    assert trajectory(bare, steps) == plain


def test_frames_render_headless_with_egl_and_show_the_robot():
    assert gl_context.GLContext.__module__ == "mujoco.egl"
    world = World(ENV)
    world.reset(seed=0)
    camera = video.PolicyCamera(world.model, **SMALL)
    try:
        frame = camera.render(world)
    finally:
        camera.close()
    height, width = SMALL["height"], SMALL["width"]
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
    # The follow camera looks at the robot: a red sphere in the middle of a grey floor.
    middle = frame[height // 2 - 2:height // 2 + 3, width // 2 - 2:width // 2 + 3].reshape(-1, 3).astype(int)
    assert np.any((middle[:, 0] > 120) & (middle[:, 0] > 2 * middle[:, 1]) & (middle[:, 0] > 2 * middle[:, 2]))
    corner = frame[-10:, :10].reshape(-1, 3).astype(int)
    assert np.all(np.abs(corner[:, 0] - corner[:, 1]) < 10) and corner.mean() > 100


def test_film_frames_put_the_policies_side_by_side_with_the_overlay():
    frames = list(video.film_frames([HEALTHY, FAULTY], ENV, seed=0, episodes=1, steps=4, stride=2, **SMALL))
    assert len(frames) == 3  # steps 0, 2 and 4
    height, width = SMALL["height"], SMALL["width"]
    for frame in frames:
        assert frame.shape == (height, 2 * width, 3) and frame.dtype == np.uint8
        for tile in (frame[:, :width], frame[:, width:]):
            text = tile[:height // 3, :width // 2]
            assert (text == 255).all(axis=2).mean() > 0.3 and (text < 60).all(axis=2).any()  # black on white


def test_the_film_is_an_mp4_with_one_frame_per_stride(tmp_path):
    out = video.write_video([HEALTHY, FAULTY], ENV, 0, 2, 6, tmp_path / "robot.mp4", stride=2, **SMALL)
    assert out == tmp_path / "robot.mp4"
    with imageio.get_reader(out) as reader:
        assert reader.get_meta_data()["codec"] == "h264"
        frames = [frame for frame in reader]
    assert len(frames) == 2 * 4  # steps 0, 2, 4, 6 of two episodes
    assert frames[0].shape == (SMALL["height"], 2 * SMALL["width"], 3)


def test_without_an_encoder_the_film_is_an_animated_gif(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(video, "ffmpeg_available", lambda: False)
    out = video.write_video([FAULTY], ENV, 0, 1, 4, tmp_path / "robot.mp4", stride=2, **SMALL)
    assert out == tmp_path / "robot.gif" and not (tmp_path / "robot.mp4").exists()
    assert "animated GIF" in capsys.readouterr().out
    assert len(imageio.mimread(out)) == 3


def test_the_model_has_what_rendering_needs():
    model = World().model
    assert model.camera(video.CAMERA).mode == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM  # follows the robot
    assert model.camera(video.CAMERA).bodyid == model.body("robot").id
    assert model.site("goal_marker").bodyid == model.body("goal").id
