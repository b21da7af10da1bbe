"""Rendered episodes: MuJoCo's own offscreen renderer replaying trajectories the evaluation made.

Owns every picture of the scene: choosing a headless OpenGL backend for `mujoco.Renderer`
(MUJOCO_GL), replaying (T, B, nq) qpos trajectories frame by frame on a host `MjData`, the fixed
camera, the goal marker, the side panel (episode, cube mass, time, stiffness per axis), and
writing the frames as MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg binary) and GIF
(Pillow, smaller and slower, for READMEs). It never touches JAX or MJX: callers hand it NumPy
arrays that the evaluation already produced, so the video shows exactly those states.

Backends: an MUJOCO_GL already set is respected; otherwise `choose_backend` tries "egl" (an NVIDIA
GPU's EGL, or Mesa's llvmpipe software EGL on a CPU machine) and then "osmesa", each in a short
subprocess (a failed OpenGL initialisation cannot be undone inside a process), and sets
MUJOCO_GL for this process before the first `mujoco.Renderer` is made. `RenderUnavailable` says
which backends were tried, why each failed, and how to install one.
"""

from __future__ import annotations

import copy
import importlib
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

BACKENDS = ("egl", "osmesa")  # tried in this order when MUJOCO_GL is not set

# The fixed free camera: in front of the robot and to its right (world x points forward from the
# base), looking down a little at the workspace, so the arm, the table and the goals are in view.
CAMERA_LOOKAT = (0.4, 0.0, 0.2)  # m
CAMERA_DISTANCE = 1.35  # m
CAMERA_AZIMUTH = 150.0  # deg; 180 would look straight back along -x at the robot
CAMERA_ELEVATION = -22.0  # deg

GOAL_RADIUS = 0.025  # m, the goal marker's sphere (the cube is 5 cm wide)
GOAL_RGBA = (1.0, 0.75, 0.1, 0.5)  # amber: the scene's TCP site is already green
AXIS_RGB = ((220, 70, 60), (70, 190, 80), (80, 130, 230))  # k_x, k_y, k_z bars
PANEL_BG = (24, 26, 30)
PANEL_FG = (235, 235, 235)

INSTALL_HINT = (
    "Install a headless OpenGL: on Debian/Ubuntu run `bash .ci/install_gl.sh` (Mesa EGL: "
    "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0) or apt-get install "
    "libosmesa6 for OSMesa; a GPU machine with the NVIDIA driver has EGL. Or set MUJOCO_GL to a "
    "backend that works here (egl, osmesa, glfw with a display)."
)

_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 1"/><geom type="sphere" size="0.1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
img = r.render()
r.close()
assert img.max() > 0, "the probe rendered a black image"
"""

_chosen: str | None = None  # the backend in force for this process
_probed = False  # whether vicjax chose it (True) or found it in MUJOCO_GL (False)


class RenderUnavailable(RuntimeError):
    """No OpenGL backend can create MuJoCo's offscreen context here. `tried` maps each backend
    tried to why it failed."""

    def __init__(self, tried: dict[str, str], preset: bool = False):
        self.tried = dict(tried)
        why = "; ".join(f"MUJOCO_GL={b}: {e}" for b, e in self.tried.items())
        if preset:
            head = "MUJOCO_GL is set, and that backend cannot render"
        elif len(self.tried) == 1:
            head = "the chosen OpenGL backend cannot render here"
        else:
            head = f"no headless OpenGL backend works (tried {', '.join(self.tried)})"
        super().__init__(f"{head}: {why}. {INSTALL_HINT}")


# The shared libraries each backend loads (through PyOpenGL), and the Debian packages with them.
_LIBS = {
    "egl": (
        (("EGL",), "libEGL.so.1", "libegl1 libegl-mesa0 libgl1-mesa-dri"),
        (("OpenGL", "GL"), "libOpenGL.so.0", "libopengl0"),
    ),
    "osmesa": ((("OSMesa",), "libOSMesa.so", "libosmesa6"),),
}


def _missing_library(backend: str) -> str | None:
    """Why `backend` cannot load, when one of its shared libraries is not installed."""
    import ctypes
    import ctypes.util

    for names, soname, debs in _LIBS.get(backend, ()):
        found = False
        for name in names:
            path = ctypes.util.find_library(name)
            try:
                ctypes.CDLL(path or f"lib{name}.so")
                found = True
                break
            except OSError:
                continue
        if not found:
            return f"{soname} is not installed (Debian/Ubuntu: apt-get install {debs})"
    return None


def _probe(backend: str, timeout: float = 120.0) -> str | None:
    """None when a fresh Python renders a tiny scene with MUJOCO_GL=backend, else the reason."""
    missing = _missing_library(backend)
    if missing is not None:
        return missing
    env = dict(os.environ, MUJOCO_GL=backend)
    env.setdefault("PYOPENGL_PLATFORM", backend)
    try:
        res = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            close_fds=False,  # lets subprocess use posix_spawn: no fork of a JAX process
        )
    except subprocess.TimeoutExpired:
        return f"the probe took more than {timeout:.0f} s"
    if res.returncode == 0:
        return None
    lines = [ln.strip() for ln in res.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"the probe exited with status {res.returncode}"


def _activate(backend: str) -> None:
    """Points MuJoCo's GL context class at `backend`. MuJoCo reads MUJOCO_GL once, when it is
    first imported (vicjax.robot imports it long before anything renders), so its context module
    is reloaded when it was imported under another value; `mujoco.Renderer` looks the class up
    in that module each time it is created."""
    os.environ["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    # mujoco 4 keeps the context module in rendering.classic (mujoco.gl_context re-exports it);
    # mujoco 3 has it as mujoco.gl_context itself. Reload both, in that order, when either is
    # stale.
    names = ("mujoco.rendering.classic.gl_context", "mujoco.gl_context")
    mods = [sys.modules[n] for n in names if n in sys.modules]
    if not any(getattr(m, "_MUJOCO_GL", backend) != backend for m in mods):
        return
    for mod in mods:
        mod = importlib.reload(mod)
        if hasattr(mod, "GLContext"):
            mujoco.GLContext = mod.GLContext


def choose_backend(candidates: Sequence[str] = BACKENDS) -> str:
    """The OpenGL backend for `mujoco.Renderer`, set as MUJOCO_GL for this process.

    An MUJOCO_GL set beforehand is kept as it is (a failure then shows when the renderer is
    made); otherwise the first of `candidates` that renders in a subprocess probe is chosen.
    Raises RenderUnavailable when none does. The choice is made once per process.
    """
    global _chosen, _probed
    preset = os.environ.get("MUJOCO_GL", "").strip().lower()
    if _chosen is not None and preset == _chosen:
        return _chosen
    if preset:
        _activate(preset)
        _chosen, _probed = preset, False
        return preset
    tried = {}
    for backend in candidates:
        err = _probe(backend)
        if err is None:
            _activate(backend)
            _chosen, _probed = backend, True
            return backend
        tried[backend] = err
    raise RenderUnavailable(tried)


def make_renderer(mj_model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A `mujoco.Renderer` of width x height on the chosen backend; a model whose offscreen
    buffer is smaller than that is copied with a larger one (the caller's model is not changed).
    """
    backend = choose_backend()
    m = mj_model
    if width > m.vis.global_.offwidth or height > m.vis.global_.offheight:
        m = copy.copy(mj_model)
        m.vis.global_.offwidth = max(width, m.vis.global_.offwidth)
        m.vis.global_.offheight = max(height, m.vis.global_.offheight)
    try:
        return mujoco.Renderer(m, height, width)
    except (ImportError, RuntimeError, mujoco.FatalError) as err:
        why = f"{type(err).__name__}: {err}"
        if _probed:  # rendered in a fresh process, not in this one
            why += (
                " (it rendered in a fresh process: was PyOpenGL imported here under another"
                " PYOPENGL_PLATFORM before vicjax.render chose the backend?)"
            )
        raise RenderUnavailable({backend: why}, preset=not _probed) from err


_SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "software", "osmesa")


def gl_renderer_name(renderer: mujoco.Renderer) -> str:
    """GL_RENDERER of the renderer's context ("llvmpipe (LLVM 15.0.6, 256 bits)", "NVIDIA H100
    ..."), or "" where PyOpenGL cannot say."""
    try:
        from OpenGL import GL

        with renderer._gl_context.as_current():
            name = GL.glGetString(GL.GL_RENDERER)
        return name.decode() if isinstance(name, bytes) else str(name or "")
    except Exception:  # noqa: BLE001 - a name for the log only; no answer is fine
        return ""


def is_software(gl_name: str) -> bool:
    """Whether a GL_RENDERER name is a CPU rasteriser (Mesa llvmpipe/softpipe, OSMesa)."""
    return any(s in gl_name.lower() for s in _SOFTWARE_GL)


def make_camera() -> mujoco.MjvCamera:
    """The fixed free camera that frames the arm, the table and the goals."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = CAMERA_LOOKAT
    cam.distance = CAMERA_DISTANCE
    cam.azimuth = CAMERA_AZIMUTH
    cam.elevation = CAMERA_ELEVATION
    return cam


def _add_goal(scene: mujoco.MjvScene, goal: np.ndarray) -> None:
    """Appends the goal marker to a scene `update_scene` just filled: a translucent sphere at
    the goal and a thin line from it down to the table, so its height reads in a 2-D image."""
    rgba = np.asarray(GOAL_RGBA, dtype=np.float32)
    if scene.ngeom < scene.maxgeom:
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, GOAL_RADIUS), goal, np.eye(3).ravel(), rgba
        )
        scene.ngeom += 1
    if scene.ngeom < scene.maxgeom and goal[2] > GOAL_RADIUS:
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
        )
        mujoco.mjv_connector(
            g, mujoco.mjtGeom.mjGEOM_LINE, 2.0, goal, np.array([goal[0], goal[1], 0.0])
        )
        scene.ngeom += 1


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType: scalable
    except (TypeError, OSError, ImportError):
        return ImageFont.load_default()  # the fixed bitmap font


class _Panel:
    """The side panel drawn with Pillow next to each rendered frame: the episode, the cube's
    mass, the time, and k_x, k_y, k_z in N/m with bars around zero (stiffness may be negative)."""

    def __init__(self, height: int, k_scale: float):
        self.height = height
        self.fs = int(np.clip(height // 12, 6, 22))
        self.width = 8 * self.fs
        self.k_scale = max(float(k_scale), 1e-9)
        self.font = _font(self.fs)

    def draw(self, text: Sequence[str], k: np.ndarray, goal_note: bool = True) -> np.ndarray:
        from PIL import Image, ImageDraw

        img = Image.new("RGB", (self.width, self.height), PANEL_BG)
        dr = ImageDraw.Draw(img)
        fs, pad = self.fs, max(2, self.fs // 3)
        step = int(round(1.3 * fs))
        y = pad
        for line in text:
            dr.text((pad, y), line, fill=PANEL_FG, font=self.font)
            y += step
        y += fs // 3
        bar_h = max(2, fs // 2)
        x0, x1 = pad, self.width - pad
        mid = (x0 + x1) // 2
        for a in range(3):
            num = f"{int(round(k[a])):6d}" if np.isfinite(k[a]) else "   nan"
            dr.text((pad, y), f"k_{'xyz'[a]} {num}", fill=PANEL_FG, font=self.font)
            y += step
            frac = float(np.clip(np.nan_to_num(k[a] / self.k_scale), -1.0, 1.0))
            end = mid + int(round(frac * (x1 - mid)))
            dr.rectangle((x0, y, x1, y + bar_h), outline=(90, 90, 90))
            dr.rectangle((min(mid, end), y, max(mid, end), y + bar_h), fill=AXIS_RGB[a])
            dr.line((mid, y - 1, mid, y + bar_h + 1), fill=PANEL_FG)
            y += bar_h + fs // 2
        dr.text((pad, y), "N/m", fill=PANEL_FG, font=self.font)
        y += step
        if goal_note and y + fs <= self.height:
            r = fs // 3
            cy = y + fs // 2
            rgb = tuple(int(255 * c) for c in GOAL_RGBA[:3])
            dr.ellipse((pad, cy - r, pad + 2 * r, cy + r), fill=rgb)
            dr.text((pad + 3 * r, y), "goal", fill=PANEL_FG, font=self.font)
        return np.asarray(img)


def _even(frame: np.ndarray) -> np.ndarray:
    """Pads a frame to even width and height (H.264 in yuv420p needs both even)."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def _resize(frame: np.ndarray, width: int) -> np.ndarray:
    from PIL import Image

    h, w = frame.shape[:2]
    if w == width:
        return frame
    height = max(1, int(round(h * width / w)))
    return np.asarray(Image.fromarray(frame).resize((width, height), Image.Resampling.LANCZOS))


def write_gif(
    frames: Sequence[np.ndarray],
    path: str | Path,
    *,
    fps: float = 10.0,
    width: int | None = None,
    every: int = 1,
) -> int:
    """Writes frames (H, W, 3) uint8 as a looping GIF with Pillow, keeping every `every`-th frame
    and scaling to `width` pixels wide; returns the number of frames written. Pillow merges
    consecutive identical frames, so a static stretch plays as one longer frame."""
    import imageio.v3 as iio

    kept = [f if width is None else _resize(f, width) for f in list(frames)[:: max(1, every)]]
    if not kept:
        raise ValueError("write_gif needs at least one frame")
    duration = max(20, int(round(1000.0 / fps / 10.0)) * 10)  # GIF delays are in 10 ms units
    iio.imwrite(path, np.stack(kept), extension=".gif", plugin="pillow", duration=duration, loop=0)
    return len(kept)


def _check(qpos, goals, masses, stiffness, valid, nq):
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 3 or qpos.shape[2] != nq:
        raise ValueError(f"qpos must have shape (T, B, {nq}), got {qpos.shape}")
    t, b = qpos.shape[:2]
    goals = np.asarray(goals, dtype=np.float64)
    masses = np.asarray(masses, dtype=np.float64)
    stiffness = np.asarray(stiffness, dtype=np.float64)
    valid = np.ones((t, b), bool) if valid is None else np.asarray(valid, dtype=bool)
    for name, arr, want in (
        ("goals", goals, (b, 3)),
        ("masses", masses, (b,)),
        ("stiffness", stiffness, (t, b, 3)),
        ("valid", valid, (t, b)),
    ):
        if arr.shape != want:
            raise ValueError(
                f"{name} must have shape {want} for qpos {qpos.shape}, got {arr.shape}"
            )
    return qpos, goals, masses, stiffness, valid


class SceneRenderer:
    """Renders the scene at given joint positions from the fixed camera, with the goal marked
    and the side panel alongside: `frame(...)` -> (H, W, 3) uint8, both sides even. A context
    manager; `close()` frees the GL context.

    shadows: None draws them on a GPU and not on a CPU rasteriser, where MuJoCo's 4096 px shadow
    map costs llvmpipe about 0.25 s a frame (0.05 s without it at 480 x 360).
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        width: int = 480,
        height: int = 360,
        *,
        k_scale: float = 1.0,
        shadows: bool | None = None,
    ):
        self.model = mj_model
        self.data = mujoco.MjData(mj_model)
        self.camera = make_camera()
        self.panel = _Panel(height, k_scale)
        self.backend = choose_backend()
        self._renderer = make_renderer(mj_model, width, height)
        self.gl_renderer = gl_renderer_name(self._renderer)
        if shadows is None:
            shadows = not (is_software(self.gl_renderer) or self.backend == "osmesa")
        self.shadows = bool(shadows)

    def frame(self, qpos, goal, lines: Sequence[str], k) -> np.ndarray:
        """qpos (nq,) set on the host MjData and run through mj_forward; goal (3,) m; lines: the
        panel's text above the stiffness; k (3,) N/m."""
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        r = self._renderer
        r.update_scene(self.data, camera=self.camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        _add_goal(r.scene, np.asarray(goal, dtype=np.float64))
        img = r.render()
        side = self.panel.draw(lines, np.asarray(k, dtype=np.float64))
        return _even(np.concatenate([img, side], axis=1))

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _mp4_writer(path: Path, width: int, height: int, fps: float):
    """A seeded imageio-ffmpeg generator writing H.264 (yuv420p, CRF 20) with its own ffmpeg."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.write_frames(
        str(path),
        (width, height),
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p",
        quality=None,
        macro_block_size=1,
        ffmpeg_log_level="error",
        output_params=["-crf", "20", "-preset", "veryfast", "-movflags", "+faststart"],
    )
    with warnings.catch_warnings():
        # JAX warns on any fork; this one execs ffmpeg at once, which is safe.
        warnings.filterwarnings(
            "ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning
        )
        gen.send(None)  # starts ffmpeg
    return gen


def render_episodes(
    mj_model: mujoco.MjModel,
    qpos,
    *,
    goals,
    masses,
    stiffness,
    valid=None,
    dt: float,
    path_mp4: str | Path,
    path_gif: str | Path | None = None,
    width: int = 480,
    height: int = 360,
    fps: float | None = None,
    stride: int = 1,
    k_scale: float | None = None,
    shadows: bool | None = None,
    gif_width: int = 320,
    gif_fps: float = 10.0,
) -> dict:
    """Replays B episodes on a host MjData and writes them one after another as an MP4.

    qpos (T, B, nq): the states the evaluation produced (frame t of episode b); goals (B, 3) m;
    masses (B,) kg; stiffness (T, B, 3) N/m, the translational stiffness in force at frame t;
    valid (T, B) bool, True for the frames that belong to episode b (default all; evaluate's
    first-episode mask fits); dt: seconds between frames. Each frame sets qpos, runs mj_forward,
    renders width x height from the fixed camera with the goal marked, and adds a side panel
    (episode, mass, time, k_x k_y k_z with bars scaled by k_scale, default the largest |k|).
    Every `stride`-th valid frame is kept; fps defaults to real time, 1 / (dt stride). path_gif,
    when given, gets a GIF gif_width pixels wide at about gif_fps (see `SceneRenderer` for
    shadows).

    Returns {"path", "gif", "frames", "gif_frames", "episodes", "width", "height", "fps",
    "backend", "gl_renderer", "shadows", "seconds"}. Raises RenderUnavailable when no OpenGL
    backend works here, ValueError on inconsistent shapes.
    """
    t0 = time.perf_counter()
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    stride = int(stride)
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    qpos, goals, masses, stiffness, valid = _check(
        qpos, goals, masses, stiffness, valid, mj_model.nq
    )
    n_ep = qpos.shape[1]
    steps = [np.flatnonzero(valid[:, b])[::stride] for b in range(n_ep)]
    if not any(len(s) for s in steps):
        raise ValueError("valid marks no frame to render")
    fps = 1.0 / (dt * stride) if fps is None else float(fps)
    gif_every = max(1, int(round(fps / gif_fps)))
    if k_scale is None:
        k_scale = float(np.max(np.abs(stiffness[valid]), initial=0.0))
    path_mp4 = Path(path_mp4)
    path_mp4.parent.mkdir(parents=True, exist_ok=True)
    gif_frames: list[np.ndarray] = []
    n = 0
    writer = None
    with SceneRenderer(mj_model, width, height, k_scale=k_scale, shadows=shadows) as sr:
        try:
            for b in range(n_ep):
                for t in steps[b]:
                    lines = (
                        f"episode {b + 1}/{n_ep}",
                        f"mass {masses[b]:.2f} kg",
                        f"t {(t - steps[b][0]) * dt:5.2f} s",
                    )
                    frame = sr.frame(qpos[t, b], goals[b], lines, stiffness[t, b])
                    if writer is None:
                        shape = frame.shape
                        writer = _mp4_writer(path_mp4, shape[1], shape[0], fps)
                    writer.send(np.ascontiguousarray(frame))
                    if path_gif is not None and n % gif_every == 0:
                        gif_frames.append(_resize(frame, min(gif_width, shape[1])))
                    n += 1
        finally:
            if writer is not None:
                writer.close()
    n_gif = 0
    if path_gif is not None:
        Path(path_gif).parent.mkdir(parents=True, exist_ok=True)
        n_gif = write_gif(gif_frames, path_gif, fps=fps / gif_every)
    return {
        "path": str(path_mp4),
        "gif": None if path_gif is None else str(path_gif),
        "frames": n,
        "gif_frames": n_gif,
        "episodes": n_ep,
        "width": int(shape[1]),
        "height": int(shape[0]),
        "fps": fps,
        "backend": sr.backend,
        "gl_renderer": sr.gl_renderer,
        "shadows": sr.shadows,
        "seconds": time.perf_counter() - t0,
    }


def evaluation_video(mj_model, ev, dt: float, path_mp4, path_gif=None, episodes: int = 3):
    """render_episodes for the first `episodes` episodes of an evaluation round
    (`vicjax.trainer.Evaluation`, on the host): the reset state, then the state after every
    step of each first episode, each with the stiffness of the step that led to it."""
    n = min(int(episodes), int(np.asarray(ev.goal).shape[0]))
    qpos = np.concatenate([np.asarray(ev.start.qpos)[None], np.asarray(ev.frames.qpos)])
    k = np.concatenate([np.asarray(ev.start.stiffness)[None], np.asarray(ev.frames.stiffness)])
    live = np.asarray(ev.live, bool)
    valid = np.concatenate([np.ones((1, live.shape[1]), bool), live])
    return render_episodes(
        mj_model, qpos[:, :n], goals=np.asarray(ev.goal)[:n], masses=np.asarray(ev.mass)[:n],
        stiffness=k[:, :n], valid=valid[:, :n], dt=dt, path_mp4=path_mp4, path_gif=path_gif,
    )  # fmt: skip
