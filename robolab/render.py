"""Headless rendering: GL backend choice, frame capture, text overlays, streaming video.

The backend is chosen by :mod:`robolab._gl` when ``robolab`` is imported (before mujoco is).
Videos stream frame by frame into an ffmpeg process (imageio-ffmpeg's binary), so memory does not
grow with episode length; a file appears under its final name only once it is complete.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import mujoco
import numpy as np

from robolab import _gl
from robolab.fileio import atomic_path, disk_full_error, is_disk_full
from robolab.interrupts import remembered_interrupts

__all__ = [
    "LOW_DISK_BYTES",
    "MAX_FRAME_SIDE",
    "VIDEO_SUFFIXES",
    "FrameRenderer",
    "VideoWriter",
    "backend_error",
    "camera_id",
    "check_frame_size",
    "depth_to_rgb",
    "overlay_text",
    "FrameWriter",
    "record_episodes",
]

VIDEO_SUFFIXES = (".mp4", ".gif")
# A failed ffmpeg with less free space than this in the video's directory is a full disk.
LOW_DISK_BYTES = 1 << 20


def camera_id(model: mujoco.MjModel, camera: str | int) -> int:
    """Resolve a camera name or index; -1 is MuJoCo's free camera."""
    names = [model.camera(i).name for i in range(model.ncam)]
    if isinstance(camera, str):
        index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if index < 0:
            raise ValueError(
                f"no camera named {camera!r} in this model; it has {names or 'none'} "
                "(or pass -1 for the free camera)"
            )
        return index
    if isinstance(camera, int) and -1 <= camera < model.ncam:
        return camera
    raise ValueError(f"camera must be a name in {names} or an index in [-1, {model.ncam - 1}]")


# Frames larger than this (50 MB each as RGB) are refused before any buffer is allocated:
# software EGL renders 4096 x 4096 at well under a frame a second, and ffmpeg's H.264
# level limits reject larger videos anyway.
MAX_FRAME_SIDE = 4096


def check_frame_size(width: Any, height: Any, what: str = "frame") -> tuple[int, int]:
    """``(width, height)`` as ints if each is an integer in [16, MAX_FRAME_SIDE], else ValueError."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{what} {name} must be an integer number of pixels, got {value!r}")
        if not 16 <= value <= MAX_FRAME_SIDE:
            raise ValueError(
                f"{what} {name} {value} is out of range: choose 16 to {MAX_FRAME_SIDE} pixels"
            )
    return int(width), int(height)


def backend_error(err: BaseException | None = None) -> RuntimeError:
    """The one message for 'offscreen rendering does not work here', with what to do."""
    if _gl.chosen is None:
        text = _gl.NO_BACKEND_HELP
    elif _gl.mujoco_imported_too_early():
        text = (
            "mujoco was imported before robolab, with MUJOCO_GL unset and no display, so it "
            "chose GLFW, which cannot open a window here. Import robolab before mujoco, or "
            f"set MUJOCO_GL={_gl.chosen} in the environment."
        )
    else:
        text = (
            f"MuJoCo could not create an OpenGL context with MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL')!r} ({_gl.reason}). Check that the GL library "
            "works (for EGL: Mesa's libegl1 and libgl1-mesa-dri), or set MUJOCO_GL to another "
            "backend (egl, osmesa, glfw)."
        )
    if err is not None:
        text += f" (MuJoCo said: {err})"
    return RuntimeError(text)


def add_decor(
    scene: mujoco.MjvScene,
    kind: int,
    rgba: np.ndarray,
    *,
    size: np.ndarray | None = None,
    pos: np.ndarray | None = None,
    mat: np.ndarray | None = None,
    connect: tuple[float, np.ndarray, np.ndarray] | None = None,
    head: tuple[float, float, float] | None = None,
) -> bool:
    """Add a decoration geom (not the model's) to ``scene``: a ``kind`` (``mjtGeom``) of
    ``size`` at ``pos``, or, with ``connect=(width, from, to)``, a connector between two
    points; False when the scene has no room left. ``head``: :func:`camera_head` of the
    scene, for a caller that adds many (it is the same for every geom of a frame).

    ``mjv_initGeom`` leaves a slot's category, object and camera distance as the last frame
    left them; MuJoCo sorts translucent geoms by that distance, so they are set here: a
    stale one drew a copy's frame unlike its original's.
    """
    if scene.ngeom >= scene.maxgeom:
        return False
    geom = scene.geoms[scene.ngeom]
    zero = np.zeros(3)
    mujoco.mjv_initGeom(
        geom,
        kind,
        zero if size is None else size,
        zero if pos is None else pos,
        _EYE if mat is None else mat,
        rgba,
    )
    if connect is not None:
        width, start, end = connect
        mujoco.mjv_connector(geom, kind, width, start, end)
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    geom.objtype = mujoco.mjtObj.mjOBJ_UNKNOWN
    geom.objid = -1
    geom.segid = -1
    hx, hy, hz = camera_head(scene) if head is None else head
    x, y, z = geom.pos
    geom.camdist = math.hypot(x - hx, y - hy, z - hz)
    scene.ngeom += 1
    return True


def camera_head(scene: mujoco.MjvScene) -> tuple[float, float, float]:
    """The point MuJoCo measures a geom's camera distance from: the middle of the scene's
    two (stereo) cameras."""
    a, b = scene.camera[0].pos, scene.camera[1].pos
    return (float(a[0] + b[0]) / 2, float(a[1] + b[1]) / 2, float(a[2] + b[2]) / 2)


_EYE = np.eye(3).ravel()


class FrameRenderer:
    """An offscreen ``mujoco.Renderer`` with a clear error when no GL backend works."""

    _drawn = False  # whether a frame was drawn yet (see __init__)

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        width, height = check_frame_size(width, height)
        if _gl.chosen is None and not os.environ.get("MUJOCO_GL"):
            raise backend_error()
        # Grow the offscreen buffer instead of refusing sizes the MJCF did not foresee.
        vis = model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # GL failures surface as several exception types
            raise backend_error(err) from err
        # A new renderer's first frame comes out lighter than every later one of the same
        # state (27,452 of 76,800 pixels of a 320 x 240 cleaner frame differ): the first
        # frame is drawn twice, so that a frame depends on the state alone.

    @property
    def scene(self) -> mujoco.MjvScene:
        return self._renderer.scene

    def render(
        self,
        data: mujoco.MjData,
        camera: int,
        *,
        depth: bool = False,
        decorate: Callable[[mujoco.MjvScene], None] | None = None,
    ) -> np.ndarray:
        if not self._drawn:
            self._draw(data, camera, decorate)
            self._drawn = True
        if depth:
            self._renderer.enable_depth_rendering()
            try:
                return self._draw(data, camera, decorate)
            finally:
                self._renderer.disable_depth_rendering()
        return self._draw(data, camera, decorate)

    def _draw(
        self,
        data: mujoco.MjData,
        camera: int,
        decorate: Callable[[mujoco.MjvScene], None] | None,
    ) -> np.ndarray:
        self._renderer.update_scene(data, camera=camera)
        if decorate is not None:
            decorate(self._renderer.scene)
        with _interrupts_as_such():
            return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


@contextmanager
def _interrupts_as_such() -> Iterator[None]:
    """A Ctrl-C (or SIGTERM, see :mod:`robolab.interrupts`) that lands while ctypes converts
    an argument of an EGL call comes out as ``ctypes.ArgumentError: argument 1:
    KeyboardInterrupt``; raise it as the KeyboardInterrupt it is, so that it stops the
    command the way every other Ctrl-C does."""
    try:
        yield
    except ctypes.ArgumentError as err:
        if "KeyboardInterrupt" in str(err):
            raise KeyboardInterrupt from None
        raise


@functools.lru_cache(maxsize=8)
def _font(size: int) -> Any:
    """PIL's default font at ``size`` px, loaded once (loading it cost a few ms a frame)."""
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def overlay_text(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """Draw ``lines`` in a dark box at the top left of an RGB frame (returns a new array)."""
    from PIL import Image, ImageDraw

    font = _font(max(12, frame.shape[0] // 28))
    text = "\n".join(lines)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    left, top, right, bottom = probe.multiline_textbbox((8, 6), text, font=font, spacing=4)
    # Only the box's corner of the frame goes through PIL: a full frame cost ~5 ms more.
    h, w = min(frame.shape[0], int(bottom) + 7), min(frame.shape[1], int(right) + 7)
    corner = Image.fromarray(np.ascontiguousarray(frame[:h, :w]))
    draw = ImageDraw.Draw(corner, "RGBA")
    draw.rectangle((left - 6, top - 4, right + 6, bottom + 6), fill=(0, 0, 0, 150))
    draw.multiline_text((8, 6), text, font=font, fill=(255, 255, 255, 255), spacing=4)
    out = frame.copy()
    out[:h, :w] = np.asarray(corner)
    return out


class VideoWriter:
    """Stream RGB frames to an MP4 (H.264) or GIF file.

    Frames go to an ffmpeg process (imageio-ffmpeg's binary) as they come. The file is written
    under a temporary name (:func:`robolab.fileio.atomic_path`) and renamed when the writer
    closes and ffmpeg has succeeded, so an interrupted recording (KeyboardInterrupt: Ctrl-C,
    or SIGTERM in the ``robolab`` command) leaves a complete, shorter video, and a failed one
    (any other exception) nothing, never a half-written file under the final name. Either
    way ffmpeg has ended when the writer has. A full disk raises
    :class:`robolab.fileio.DiskFullError` naming the directory.
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() not in VIDEO_SUFFIXES:
            raise ValueError(f"video file {str(path)!r} must end in {' or '.join(VIDEO_SUFFIXES)}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)
        self.frames = 0
        self._atomic: contextlib.AbstractContextManager[Path] | None = None
        self._tmp: Path | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._log: Any = None  # ffmpeg's stderr, a temporary file (a pipe could fill and block)
        self._shape: tuple[int, ...] | None = None

    def _command(self, width: int, height: int, out: Path) -> list[str]:
        gif = self.path.suffix.lower() == ".gif"
        fps = str(Fraction(self.fps).limit_denominator())
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo"]
        cmd += ["-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", fps, "-i", "-", "-an"]
        if gif:
            # Dithering noise defeats GIF's frame-to-frame compression (200x larger files).
            cmd += ["-vcodec", "gif", "-pix_fmt", "pal8", "-sws_dither", "none"]
        else:
            # veryfast: a third of the default preset's CPU, which rendering shares on a small
            # machine, for a slightly larger file at the same quality (crf 15).
            cmd += ["-vcodec", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p"]
            cmd += ["-crf", "15"]
        return [*cmd, str(out)]

    def _start(self, shape: tuple[int, ...]) -> None:
        height, width = shape[:2]
        if self.path.suffix.lower() != ".gif" and (height % 2 or width % 2):
            raise ValueError(f"MP4 frames need even width and height, got {width}x{height}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._atomic = atomic_path(self.path, fsync=False)
        self._tmp = self._atomic.__enter__()
        self._log = tempfile.TemporaryFile()
        try:
            # Its own session: Ctrl-C reaches Python, which then closes the pipe so that
            # ffmpeg finishes a shorter, valid video.
            self._proc = subprocess.Popen(
                self._command(width, height, self._tmp),
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                start_new_session=True,
            )
        except OSError as err:
            self._fail(RuntimeError(f"could not start ffmpeg to write {self.path}: {err}"), err)
        self._shape = shape

    def write(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(
                f"a video frame must be a uint8 array of shape (height, width, 3), "
                f"got {frame.dtype} {frame.shape}"
            )
        if self._proc is None:
            self._start(frame.shape)
        elif frame.shape != self._shape:
            raise ValueError(f"frame shape changed from {self._shape} to {frame.shape}")
        assert self._proc is not None and self._proc.stdin is not None
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame).data)
        except OSError as err:  # ffmpeg died: disk full, killed, ...
            self._proc.kill()
            self._proc.wait()
            self._fail(self._ffmpeg_error(err), err)
        self.frames += 1

    def _ffmpeg_said(self) -> str:
        if self._log is None:
            return ""
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def _ffmpeg_error(self, err: BaseException | None) -> OSError | RuntimeError:
        """DiskFullError when the disk filled (ffmpeg's words, the errno, or no free space
        left), else a RuntimeError with ffmpeg's last line."""
        said = self._ffmpeg_said()
        free = None
        with contextlib.suppress(OSError):
            free = shutil.disk_usage(self.path.parent).free
        full = "No space left on device" in said or (err is not None and is_disk_full(err))
        if full or (free is not None and free < LOW_DISK_BYTES):
            return disk_full_error(self.path)
        lines = [line for line in said.splitlines() if line.strip()]
        rc = None if self._proc is None else self._proc.returncode
        why = lines[-1].strip() if lines else f"ffmpeg stopped with exit status {rc}"
        return RuntimeError(f"ffmpeg could not write {self.path}: {why}")

    def _fail(self, error: BaseException, cause: BaseException | None) -> None:
        """Remove the temporary file and raise ``error``."""
        self._discard(error)
        raise error from cause

    def _discard(self, error: BaseException) -> None:
        """Stop ffmpeg if it still runs and remove the temporary file."""
        atomic, proc, self._atomic, self._proc = self._atomic, self._proc, None, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        if atomic is not None:
            with contextlib.suppress(BaseException):
                atomic.__exit__(type(error), error, None)  # removes the temporary file
        self._close_log()

    def abort(self) -> None:
        """Stop ffmpeg and keep nothing: no video, no temporary file."""
        self._discard(RuntimeError(f"the recording of {self.path} was abandoned"))

    def _close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def close(self) -> None:
        """Finish the file and give it its final name (or, if ffmpeg fails, remove it)."""
        proc = self._proc
        if proc is None:
            return
        assert proc.stdin is not None
        try:
            proc.stdin.close()  # ffmpeg finishes the file
            code = proc.wait()
        except OSError as err:
            proc.kill()
            proc.wait()
            self._fail(self._ffmpeg_error(err), err)
        except BaseException as err:  # a second Ctrl-C while ffmpeg finished: keep nothing
            self._fail(err, None)
        if code != 0:
            self._fail(self._ffmpeg_error(None), None)
        atomic, self._atomic, self._proc = self._atomic, None, None
        self._close_log()
        assert atomic is not None
        atomic.__exit__(None, None, None)  # the rename (a full disk: DiskFullError)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        if kind is None or issubclass(kind, KeyboardInterrupt):
            self.close()  # done, or stopped (Ctrl-C, SIGTERM): the video so far, whole
        else:
            self.abort()  # failed: nothing under the final name, nor beside it


def depth_to_rgb(depth: np.ndarray) -> np.ndarray:
    """Map a depth image (metres) to a grey uint8 RGB image, near bright, far dark."""
    near, far = float(np.min(depth)), float(np.percentile(depth, 99))
    scaled = 1.0 - np.clip((depth - near) / max(far - near, 1e-9), 0.0, 1.0)
    grey = (scaled * 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


@contextmanager
def _maybe_progress(desc: str, enabled: bool) -> Iterator[Any]:
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit="frame", disable=not enabled, file=sys.stderr, mininterval=0.5)
    try:
        yield bar
    finally:
        bar.close()


class FrameWriter:
    """Frames of episodes into a video, each with a label and lines of text drawn over it
    (unless ``overlay`` is False), and a progress bar on stderr (unless ``progress`` is
    False): what :func:`record_episodes` and :func:`robolab.team.record_team_video` share."""

    def __init__(
        self, path: str | Path, fps: float, *, overlay: bool, label: str, progress: bool
    ) -> None:
        self.path, self.fps = Path(path), fps
        self.overlay, self.label, self.progress = overlay, label, progress

    def __enter__(self) -> FrameWriter:
        self._stack = contextlib.ExitStack()
        try:
            # an interrupt Python dropped (raised inside a __del__) still stops the next frame
            self._interrupts = self._stack.enter_context(remembered_interrupts())
            self.video = self._stack.enter_context(VideoWriter(self.path, self.fps))
            self.bar = self._stack.enter_context(
                _maybe_progress(f"render {self.path.name}", self.progress)
            )
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc: Any) -> bool | None:
        return self._stack.__exit__(*exc)

    @property
    def frames(self) -> int:
        return self.video.frames

    def write(self, frame: np.ndarray, lines: list[str]) -> None:
        """One frame; ``lines`` under the label (the first line after it)."""
        self._interrupts.check()
        if self.overlay:
            head = f"{self.label}  " if self.label else ""
            frame = overlay_text(frame, [head + lines[0], *lines[1:]])
        self.video.write(frame)
        self.bar.update(1)


def record_episodes(
    env: Any,
    policy: Callable[[np.ndarray], Any],
    path: str | Path,
    *,
    episodes: int = 1,
    seed: int | None = None,
    overlay: bool = True,
    label: str = "",
    progress: bool = True,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Run ``policy`` for ``episodes`` episodes of ``env`` and stream the frames to ``path``.

    ``env`` must have ``render_mode="rgb_array"``. Returns per-episode returns and lengths
    and the number of frames written. ``max_steps`` ends each episode early. On Ctrl-C the
    video so far is kept.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if env.render_mode not in ("rgb_array", "depth_array"):
        raise ValueError("record_episodes needs an env made with render_mode='rgb_array'")
    fps = env.metadata.get("render_fps", 50)
    returns: list[float] = []
    lengths: list[int] = []
    with FrameWriter(path, fps, overlay=overlay, label=label, progress=progress) as writer:

        def emit(step: int, ret: float) -> None:
            frame = env.render()
            if env.render_mode == "depth_array":
                frame = depth_to_rgb(frame)
            lines = [f"episode {len(returns) + 1}/{episodes}", f"step {step}  return {ret:.1f}"]
            writer.write(frame, lines)

        for episode in range(episodes):
            obs, _ = env.reset(seed=None if seed is None else seed + episode)
            if hasattr(policy, "reset"):
                policy.reset()
            ret, step = 0.0, 0
            emit(step, ret)
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(policy(obs))
                ret += float(reward)
                step += 1
                emit(step, ret)
                done = terminated or truncated or (max_steps is not None and step >= max_steps)
            returns.append(ret)
            lengths.append(step)
            writer.bar.set_postfix(episode=f"{episode + 1}/{episodes}", last_return=f"{ret:.1f}")
    return {"path": str(path), "frames": writer.frames, "returns": returns, "lengths": lengths}
