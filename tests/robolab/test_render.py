from __future__ import annotations

import copy
import os
import signal

import gymnasium as gym
import imageio_ffmpeg
import numpy as np
import pytest

from robolab import _gl, render
from robolab.controllers import LQRController, RandomPolicy
from robolab.render import VideoWriter, overlay_text, record_episodes
from tests.processes import alive, command_line, descendants, start_robolab, wait_until


def _count_frames(path) -> int:
    reader = imageio_ffmpeg.read_frames(str(path))
    next(reader)  # metadata
    return sum(1 for _ in reader)


def _frames(n: int, size=(48, 64)) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, size=(*size, 3), dtype=np.uint8) for _ in range(n)]


@pytest.mark.parametrize(
    "environ, libraries, expected",
    [
        ({"MUJOCO_GL": "osmesa"}, {"EGL"}, "osmesa"),  # the user's choice stands
        ({"DISPLAY": ":0"}, {"EGL"}, "glfw"),
        ({}, {"EGL", "OSMesa"}, "egl"),
        ({}, {"OSMesa"}, "osmesa"),
        ({}, set(), None),
    ],
)
def test_gl_backend_selection(environ, libraries, expected) -> None:
    env = dict(environ)
    chosen = _gl.select_gl_backend(
        env, find_library=lambda name: name if name in libraries else None
    )
    assert chosen == expected
    if expected in ("egl", "osmesa") and "MUJOCO_GL" not in environ:
        assert env["MUJOCO_GL"] == expected and env["PYOPENGL_PLATFORM"] == expected
    if expected is None:
        assert "MUJOCO_GL" not in env
    _gl.select_gl_backend(dict(os.environ))  # restore the real decision for the other tests


def test_importing_mujoco_first_is_explained() -> None:
    import subprocess
    import sys

    script = (
        "import mujoco, robolab, gymnasium as gym\n"
        "env = gym.make('robolab/CartPole-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "try:\n    env.render()\nexcept RuntimeError as err:\n    print(err)\n"
    )
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")
    }
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env
    ).stdout
    assert "Import robolab before mujoco" in out


def test_no_backend_gives_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_gl, "chosen", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    env = gym.make("robolab/CartPole-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="libEGL"):
        env.render()


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_decodes_to_the_frames_written(tmp_path, suffix: str) -> None:
    path = tmp_path / f"clip{suffix}"
    with VideoWriter(path, fps=25) as video:
        for frame in _frames(37):
            video.write(frame)
    assert video.frames == 37
    assert _count_frames(path) == 37
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_interrupted_recording_keeps_a_complete_shorter_video(tmp_path) -> None:
    path = tmp_path / "cut.mp4"
    with pytest.raises(KeyboardInterrupt):
        with VideoWriter(path, fps=25) as video:
            for i, frame in enumerate(_frames(30)):
                if i == 12:
                    raise KeyboardInterrupt
                video.write(frame)
    assert _count_frames(path) == 12


def test_a_failed_recording_ends_ffmpeg_and_leaves_no_file(tmp_path) -> None:
    path = tmp_path / "failed.mp4"
    with pytest.raises(ValueError, match="the policy broke"):
        with VideoWriter(path, fps=25) as video:
            for i, frame in enumerate(_frames(30)):
                if i == 12:
                    proc = video._proc
                    raise ValueError("the policy broke")
                video.write(frame)
    assert proc.poll() is not None  # ffmpeg has ended
    assert list(tmp_path.iterdir()) == []


def test_a_second_interrupt_while_ffmpeg_finishes_ends_it_and_leaves_no_file(tmp_path) -> None:
    video = VideoWriter(tmp_path / "cut.mp4", fps=25)
    for frame in _frames(5):
        video.write(frame)
    proc = video._proc
    real_wait = proc.wait
    calls = []

    def wait(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:  # Ctrl-C again while ffmpeg writes the file's end
            raise KeyboardInterrupt
        return real_wait(*args, **kwargs)

    proc.wait = wait
    with pytest.raises(KeyboardInterrupt):
        video.close()
    assert proc.poll() is not None
    assert list(tmp_path.iterdir()) == []


def test_a_dead_ffmpeg_leaves_no_file(tmp_path) -> None:
    path = tmp_path / "broken.mp4"
    video = VideoWriter(path, fps=25)
    frames = _frames(5)
    video.write(frames[0])
    video._proc.kill()  # the ffmpeg process
    with pytest.raises(RuntimeError, match="ffmpeg stopped with exit status -9"):
        for frame in frames * 2000:  # fills the pipe until the write fails
            video.write(frame)
    video.close()
    assert list(tmp_path.iterdir()) == []


def test_video_writer_rejects_bad_input(tmp_path) -> None:
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        VideoWriter(tmp_path / "clip.avi", fps=25)
    with pytest.raises(ValueError, match="fps"):
        VideoWriter(tmp_path / "clip.mp4", fps=0)
    video = VideoWriter(tmp_path / "odd.mp4", fps=25)
    with pytest.raises(ValueError, match="even"):
        video.write(np.zeros((33, 64, 3), dtype=np.uint8))
    video = VideoWriter(tmp_path / "x.mp4", fps=25)
    with pytest.raises(ValueError, match="uint8"):
        video.write(np.zeros((32, 64, 3), dtype=np.float32))
    video.write(np.zeros((32, 64, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="shape changed"):
        video.write(np.zeros((64, 64, 3), dtype=np.uint8))
    video.close()


def test_overlay_draws_text() -> None:
    frame = np.full((120, 160, 3), 200, dtype=np.uint8)
    out = overlay_text(frame, ["step 3", "return 2.0"])
    assert out.shape == frame.shape
    assert np.any(out != frame)
    assert np.all(out[-20:, -40:] == 200)  # far from the text: untouched
    assert np.all(frame == 200)  # the input is not modified


def test_record_episodes_writes_every_step(tmp_path) -> None:
    env = gym.make("robolab/CartPole-v0", render_mode="rgb_array", width=160, height=120)
    policy = LQRController(env)
    stats = record_episodes(
        env, policy, tmp_path / "lqr.mp4", episodes=2, seed=0, progress=False, max_steps=60
    )
    assert stats["returns"] == [60.0, 60.0] and stats["lengths"] == [60, 60]
    assert stats["frames"] == 2 * 61 == _count_frames(tmp_path / "lqr.mp4")
    random = gym.make("robolab/CartPole-v0", render_mode="rgb_array", width=160, height=120)
    stats = record_episodes(
        random, RandomPolicy(random, 0), tmp_path / "r.mp4", seed=0, progress=False
    )
    assert stats["lengths"][0] < 60  # a random episode ends by termination, every step drawn
    assert stats["frames"] == stats["lengths"][0] + 1 == _count_frames(tmp_path / "r.mp4")


def test_camera_resolution() -> None:
    env = gym.make("robolab/CartPole-v0").unwrapped
    assert render.camera_id(env.model, "fixed") == 0
    assert render.camera_id(env.model, "track") == 1
    assert render.camera_id(env.model, -1) == -1
    with pytest.raises(ValueError, match="no camera named"):
        render.camera_id(env.model, "top")
    with pytest.raises(ValueError, match="index"):
        render.camera_id(env.model, 5)


def test_large_frames_grow_the_offscreen_buffer() -> None:
    env = gym.make("robolab/CartPole-v0", render_mode="rgb_array", width=1600, height=900)
    env.reset(seed=0)
    assert env.render().shape == (900, 1600, 3)
    env.close()


@pytest.mark.parametrize("env_id", ["robolab/Cleaner-v0", "robolab/CartPole-v0"])
def test_a_frame_depends_on_the_state_alone(env_id: str) -> None:
    """A new renderer's first frame is the frame every later render of that state gives (a
    fresh context once drew its first frame lighter), and a second renderer's agrees."""
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120).unwrapped
    env.reset(seed=0)
    frames = [env.render() for _ in range(3)]
    twin = copy.deepcopy(env)
    for frame in [*frames[1:], twin.render()]:
        np.testing.assert_array_equal(frame, frames[0])
    env.close()
    twin.close()


def test_a_decoration_takes_its_own_camera_distance() -> None:
    """A slot that held another geom last frame gets the decoration's own sort distance and
    category, not what the slot held (MuJoCo sorts translucent geoms by that distance)."""
    import mujoco

    env = gym.make("robolab/Cleaner-v0", render_mode="rgb_array", width=64, height=48).unwrapped
    env.reset(seed=0)
    env.render()
    scene = env._renderer.scene
    slot = scene.geoms[scene.ngeom]
    slot.camdist, slot.category, slot.objid = 123.0, int(mujoco.mjtCatBit.mjCAT_DYNAMIC), 7
    pos = np.array([1.0, 1.0, 0.003])
    rgba = np.array([0.2, 0.4, 1.0, 0.5], dtype=np.float32)
    assert render.add_decor(scene, mujoco.mjtGeom.mjGEOM_BOX, rgba, size=np.full(3, 0.1), pos=pos)
    head = (np.asarray(scene.camera[0].pos) + np.asarray(scene.camera[1].pos)) / 2
    assert slot.camdist == pytest.approx(np.linalg.norm(pos - head), rel=1e-6)
    assert slot.category == mujoco.mjtCatBit.mjCAT_DECOR and slot.objid == -1
    scene.ngeom = scene.maxgeom
    assert not render.add_decor(scene, mujoco.mjtGeom.mjGEOM_BOX, rgba, pos=pos)
    env.close()


@pytest.mark.parametrize(
    ("signum", "raised"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, None)]
)
def test_an_interrupt_python_dropped_still_stops_the_next_frame(
    tmp_path, request, signum, raised
) -> None:
    """A Ctrl-C or SIGTERM whose exception was raised where Python drops it (inside a
    ``__del__``) stops the video at the next frame, and the frames so far are kept."""
    from robolab.interrupts import Terminated, sigterm_as_interrupt

    class Dropping:
        def __del__(self) -> None:
            os.kill(os.getpid(), signum)  # its exception is raised here, and dropped

    out = tmp_path / "clip.mp4"
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as a command has it
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, before))
    with sigterm_as_interrupt():
        with pytest.raises(raised or Terminated):
            with render.FrameWriter(out, 25, overlay=False, label="", progress=False) as writer:
                writer.write(_frames(1)[0], [""])
                Dropping()  # collected at once: the signal lands in its __del__
                for frame in _frames(50):
                    writer.write(frame, [""])
    assert _count_frames(out) >= 1
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _tiny_tmpfs(path) -> bool:
    """Mount a 200 kB tmpfs at ``path`` (root only); False where mounting is not permitted."""
    import subprocess

    path.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(path)], capture_output=True
    )
    return done.returncode == 0


def test_a_full_disk_is_named_and_leaves_no_file(tmp_path) -> None:
    import subprocess

    from robolab.fileio import DiskFullError

    disk = tmp_path / "tiny"
    if not _tiny_tmpfs(disk):
        pytest.skip("cannot mount a tmpfs here (not root); the simulated test covers it")
    try:
        with pytest.raises(DiskFullError, match=f"no space left on {disk}"):
            with VideoWriter(disk / "full.mp4", fps=25) as video:
                for frame in _frames(400, size=(128, 128)):  # incompressible noise: ~10 MB
                    video.write(frame)
        assert list(disk.iterdir()) == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_ffmpeg_saying_no_space_is_a_disk_full_error(tmp_path, monkeypatch) -> None:
    """The same on any machine: an 'ffmpeg' that reports ENOSPC and exits, as a full disk makes it."""
    import sys

    from robolab.fileio import DiskFullError

    script = (
        "import sys; sys.stdin.buffer.read(1000); "
        "sys.stderr.write('av_interleaved_write_frame(): No space left on device\\n'); sys.exit(1)"
    )

    def fake_ffmpeg(self, width, height, out):
        out.write_bytes(b"partial")  # what ffmpeg had written before the disk filled
        return [sys.executable, "-c", script]

    monkeypatch.setattr(VideoWriter, "_command", fake_ffmpeg)
    for count in (1, 2000):  # ffmpeg fails at close, or while frames still stream in
        with pytest.raises(DiskFullError, match=f"no space left on {tmp_path}"):
            with VideoWriter(tmp_path / "clip.mp4", fps=25) as video:
                for frame in _frames(1) * count:
                    video.write(frame)
        assert list(tmp_path.iterdir()) == []


def test_a_failing_ffmpeg_is_a_runtime_error_with_its_words(tmp_path, monkeypatch) -> None:
    import sys

    script = "import sys; sys.stderr.write('Unknown encoder libx264\\n'); sys.exit(1)"
    monkeypatch.setattr(
        VideoWriter, "_command", lambda self, w, h, out: [sys.executable, "-c", script]
    )
    with pytest.raises(RuntimeError, match="Unknown encoder libx264"):
        with VideoWriter(tmp_path / "clip.mp4", fps=25) as video:
            video.write(_frames(1)[0])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_stopped_render_ends_its_ffmpeg_and_keeps_a_shorter_valid_video(
    tmp_path, sig: int, code: int
) -> None:
    out = tmp_path / "long.mp4"
    proc = start_robolab(
        *("render", "--env", "robolab/CartPoleSwingup-v0", "--episodes", "1000"),
        *("--width", "64", "--height", "64", "--out", str(out)),
        cwd=tmp_path,
    )
    part = tmp_path / ".long.part.mp4"  # robolab.fileio.atomic_path's temporary name

    def ffmpeg() -> list[int]:
        return [p for p in descendants(proc.pid) if "ffmpeg" in command_line(p)]

    # Frames are being written: ffmpeg runs and has put bytes in the temporary file.
    wait_until(proc, lambda: part.is_file() and part.stat().st_size > 0 and ffmpeg(), "frames")
    children = ffmpeg()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == code, err
    assert "files written so far are kept" in err and "Traceback" not in err
    # ffmpeg ended before robolab did (robolab waited for it to finish the file) ...
    assert not any(alive(p) for p in children)
    # ... and the video is under its final name, whole, with no temporary file beside it.
    assert [p.name for p in tmp_path.iterdir()] == ["long.mp4"]
    assert _count_frames(out) > 0


def test_a_ctrl_c_inside_an_egl_call_is_a_keyboard_interrupt() -> None:
    # ctypes wraps a KeyboardInterrupt raised while it converts an argument of a GL call
    import ctypes

    from robolab.render import FrameRenderer

    class Raising:
        scene = None

        def __init__(self, error: BaseException) -> None:
            self.error = error

        def update_scene(self, data, camera) -> None:
            pass

        def render(self):
            raise self.error

    renderer = object.__new__(FrameRenderer)
    renderer._renderer = Raising(ctypes.ArgumentError("argument 1: KeyboardInterrupt: "))
    with pytest.raises(KeyboardInterrupt):
        renderer.render(None, 0)
    renderer._renderer = Raising(ctypes.ArgumentError("argument 1: TypeError: wrong type"))
    with pytest.raises(ctypes.ArgumentError):
        renderer.render(None, 0)
