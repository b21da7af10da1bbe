"""vicjax.render: MuJoCo's offscreen renderer replays qpos trajectories into MP4 and GIF files.

The rendering tests need a headless OpenGL (Mesa EGL on CI, from `.ci/install_gl.sh`; NVIDIA
EGL on the GPU machine). They skip, saying why, only where vicjax.render raises
RenderUnavailable (no backend can exist here); with VICJAX_REQUIRE_RENDER=1 (set by CI) that is
a failure instead, so a broken GL install cannot pass as a skip. Small frames (96 x 72) keep the
module at a few seconds, most of it the one-off backend probe.
"""

import os

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from vicjax import render
from vicjax.robot import assets_dir

# One worker runs them all under pytest-xdist, so the backend probe and the scene load happen once.
pytestmark = pytest.mark.xdist_group("render")

W, H = 96, 72
DT = 0.04


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(assets_dir() / "lift_scene.xml"))


@pytest.fixture(scope="module")
def backend(model):
    """The chosen backend, checked by making one renderer; skips (or fails under
    VICJAX_REQUIRE_RENDER=1) only on RenderUnavailable."""
    try:
        name = render.choose_backend()
        render.make_renderer(model, 8, 8).close()
    except render.RenderUnavailable as err:
        if os.environ.get("VICJAX_REQUIRE_RENDER") == "1":
            pytest.fail(f"VICJAX_REQUIRE_RENDER=1 but no OpenGL backend renders: {err}")
        pytest.skip(f"no headless OpenGL backend on this machine: {err}")
    return name


def _jnt(model, name):
    return int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)])


def _episodes(model):
    """Two episodes in T = 4 frames: episode 0 at home for 3 frames, episode 1 with the shoulder
    panned 1 rad and the elbow bent, valid for frames 0..2 only (frame 3 is past its end)."""
    t, b = 4, 2
    qpos = np.tile(model.key_qpos[0], (t, b, 1))
    qpos[:, 1, _jnt(model, "shoulder_pan")] += 1.0
    qpos[:, 1, _jnt(model, "elbow")] -= 0.6
    valid = np.ones((t, b), bool)
    valid[3, :] = False
    stiffness = np.stack(
        [np.linspace([1200.0, -300.0, 50.0], [-600.0, 900.0, 400.0], t)] * b, axis=1
    )
    goals = np.array([[0.45, 0.1, 0.3], [0.5, -0.1, 0.2]])
    return qpos, valid, stiffness, goals


def test_mp4_and_gif_decode_with_one_frame_per_valid_step(model, backend, tmp_path):
    """Catches: frames dropped, duplicated or not flushed by the encoder, the valid mask ignored
    (frame 3 rendered), the GIF writer losing frames, and the returned sizes not being the
    file's."""
    qpos, valid, stiffness, goals = _episodes(model)
    out = render.render_episodes(
        model,
        qpos,
        goals=goals,
        masses=np.array([0.5, 3.2]),
        stiffness=stiffness,
        valid=valid,
        dt=DT,
        path_mp4=tmp_path / "ep.mp4",
        path_gif=tmp_path / "ep.gif",
        width=W,
        height=H,
        gif_width=W,
        gif_fps=1.0 / DT,  # keep every frame in the GIF too
    )
    assert out["frames"] == 6 and out["gif_frames"] == 6 and out["episodes"] == 2
    assert out["backend"] == backend
    video = iio.imread(tmp_path / "ep.mp4", index=None, plugin="FFMPEG")
    assert video.shape == (6, out["height"], out["width"], 3)
    assert out["height"] == H and out["width"] > W  # the side panel is beside the render
    gif = iio.imread(tmp_path / "ep.gif", index=None)
    assert gif.shape[0] == 6 and gif.shape[2] == W


def test_decoded_frames_show_the_scene_and_the_pose(model, backend, tmp_path):
    """Catches: blank (black or uniform) frames from a GL context that never drew, and a replay
    that does not set qpos or skips mj_forward (then both episodes show the same, stale arm)."""
    qpos, valid, stiffness, goals = _episodes(model)
    render.render_episodes(
        model,
        qpos,
        goals=goals,
        masses=np.array([1.0, 2.0]),
        stiffness=stiffness,
        valid=valid,
        dt=DT,
        path_mp4=tmp_path / "ep.mp4",
        width=W,
        height=H,
    )
    video = iio.imread(tmp_path / "ep.mp4", index=None, plugin="FFMPEG").astype(np.float64)
    scene = video[:, :, :W]  # the rendered part, left of the panel
    assert all(f.std() > 10.0 for f in scene), [round(f.std(), 1) for f in scene]
    # Same pose within an episode: the scene stays put (only H.264 noise) ...
    same = np.abs(scene[0] - scene[1]).mean()
    # ... while the other episode's arm is elsewhere.
    other = np.abs(scene[0] - scene[3]).mean()
    assert other > 3.0 and other > 5 * same, (same, other)


def test_goal_marker_and_stiffness_panel(model, backend):
    """Catches: the goal geom never reaching the scene (ngeom not advanced, geom left
    uninitialised) and a panel that ignores the stiffness it is given."""
    q = model.key_qpos[0]
    k = np.array([1200.0, -600.0, 300.0])
    with render.SceneRenderer(model, W, H, k_scale=1200.0) as sr:
        seen = sr.frame(q, [0.45, -0.15, 0.15], ("episode 1/1",), k).astype(np.int64)
        hidden = sr.frame(q, [0.45, -0.15, -2.0], ("episode 1/1",), k).astype(np.int64)
        other_k = sr.frame(q, [0.45, -0.15, 0.15], ("episode 1/1",), -k).astype(np.int64)
    assert np.abs(seen[:, :W] - hidden[:, :W]).sum(axis=2).astype(bool).sum() > 10
    assert np.array_equal(seen[:, :W], other_k[:, :W])  # same scene ...
    assert not np.array_equal(seen[:, W:], other_k[:, W:])  # ... other bars and numbers


def test_no_backend_raises_render_unavailable_naming_what_was_tried(monkeypatch):
    """Catches: a failed probe passed off as a working backend, and an error that does not say
    which backends were tried or how to install one. Needs no OpenGL."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_chosen", None)
    monkeypatch.setattr(render, "_probe", lambda b: f"{b} is not installed")
    with pytest.raises(render.RenderUnavailable) as info:
        render.choose_backend()
    msg = str(info.value)
    assert "egl" in msg and "osmesa" in msg and "install_gl.sh" in msg
    assert info.value.tried == {"egl": "egl is not installed", "osmesa": "osmesa is not installed"}
    assert "MUJOCO_GL" not in os.environ


def test_inconsistent_shapes_are_refused_before_rendering(model, tmp_path):
    """Catches: stiffness or masses of the wrong shape broadcast silently onto the frames.
    Needs no OpenGL (the shapes are checked before a renderer is made)."""
    qpos, valid, stiffness, goals = _episodes(model)
    with pytest.raises(ValueError, match="stiffness"):
        render.render_episodes(
            model,
            qpos,
            goals=goals,
            masses=np.ones(2),
            stiffness=stiffness[:, :1],
            valid=valid,
            dt=DT,
            path_mp4=tmp_path / "x.mp4",
        )
    assert not (tmp_path / "x.mp4").exists()
