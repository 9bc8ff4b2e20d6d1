"""Video speed: step + render frames/s of robolab's envs against Gymnasium's InvertedPendulum-v5.

Prints one JSON object per measurement, all measured in this one process, side by side:

* ``inverted_pendulum``: ``gymnasium.make("InvertedPendulum-v5", render_mode="rgb_array")``,
  random actions, ``env.step`` + ``env.render()`` at ``--width`` x ``--height``: the peer;
* ``cartpole``: the same with ``robolab/CartPole-v0`` (camera ``fixed``);
* ``cleaner_top``: ``robolab/Cleaner-v0`` (camera ``top``, its painted floor and trail);
* ``cartpole_old`` / ``cleaner_top_old``: the same with the model files of git revision
  ``--old-models`` (default ``ebb8e4a``, the scenes before they were drawn for software GL),
  read with ``git show``, so the two models' figures come from one run on one machine;
* ``cli_render``: ``robolab render`` end to end (``robolab.cli.render.record``: env, policy,
  overlays, ffmpeg H.264 encoding to an MP4 in a temporary directory), per frame written.

Each case lives in its own worker process: MuJoCo's and Gymnasium's renderers each make their
GL context current only when created, so two of them in one process draw into each other's
context (and Gymnasium's then reads back a frame it never drew, at several hundred frames/s).
The timed runs are interleaved: every repeat times each case once, in a rotated order, so
load from other processes on a shared machine hits all cases alike. Each record gives the
median over repeats of frames per second (wall clock), of the CPU time per frame (this
process and its GL threads), and of the ratio to ``inverted_pendulum`` in the same repeat.

Run: ``python benchmarks/render.py`` (or ``make bench``); ``--frames`` and ``--repeats`` trade
time for steadiness. Targets: ``cartpole`` ratio >= 1.0, ``cleaner_top`` >= 2x
``cleaner_top_old``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import platform
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
from _record import add_arguments, record

import robolab
from robolab import assets

REPO = Path(__file__).resolve().parent.parent
MODEL_FILES = ("cartpole.xml", "cleaner.xml", "room.xml")


def _old_models(revision: str, into: Path) -> Path:
    """Write the model files of git ``revision`` into ``into`` and return it."""
    for name in MODEL_FILES:
        text = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{revision}:models/{name}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        (into / name).write_text(text)
    return into


@contextlib.contextmanager
def _models_from(directory: Path | None) -> Iterator[None]:
    """Make robolab load its models from ``directory`` while envs are built (None: as shipped)."""
    if directory is None:
        yield
        return
    original = assets.models_dir
    assets.models_dir = lambda: directory  # type: ignore[assignment]
    try:
        yield
    finally:
        assets.models_dir = original  # type: ignore[assignment]


class EnvCase:
    """A long-lived env stepped and rendered ``frames`` times per timed run."""

    def __init__(self, env_id: str, width: int, height: int, models: Path | None, **kwargs):
        with _models_from(models):
            self.env = gym.make(
                env_id, render_mode="rgb_array", width=width, height=height, **kwargs
            )
        self.env.action_space.seed(0)
        self.env.reset(seed=0)
        self.env.render()  # GL context and textures are made here, outside the timing

    def run(self, frames: int) -> None:
        env = self.env
        for _ in range(frames):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
            env.render()


class CliCase:
    """``robolab render`` end to end: one call of its ``record`` per timed run."""

    def __init__(self, width: int, height: int, out: Path):
        self.width, self.height, self.out = width, height, out

    def run(self, frames: int) -> None:
        from robolab.cli.render import record

        with contextlib.redirect_stderr(io.StringIO()):  # the progress bar
            stats = record(
                "lqr",
                self.out / "video.mp4",
                env_id="robolab/CartPole-v0",
                episodes=1,
                seed=0,
                width=self.width,
                height=self.height,
                max_steps=frames - 1,  # the reset frame and frames - 1 steps
            )
        assert stats["frames"] == frames, stats


def _timed(run: Callable[[int], None], frames: int) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    run(frames)
    return time.perf_counter() - wall, time.process_time() - cpu


def _make_case(name: str, width: int, height: int, old: Path | None, tmp: Path):
    if name == "inverted_pendulum":
        return EnvCase("InvertedPendulum-v5", width, height, None)
    if name.startswith("cartpole"):
        return EnvCase("robolab/CartPole-v0", width, height, old if name.endswith("_old") else None)
    if name.startswith("cleaner_top"):
        models = old if name.endswith("_old") else None
        return EnvCase("robolab/Cleaner-v0", width, height, models, camera="top")
    return CliCase(width, height, tmp)


def _worker(conn, name: str, width: int, height: int, old: Path | None, tmp: Path) -> None:
    """Build one case, then time ``frames`` frames each time the parent asks."""
    case = _make_case(name, width, height, old, tmp)
    conn.send("ready")
    while (frames := conn.recv()) is not None:
        conn.send(_timed(case.run, frames))


CASES = (
    "inverted_pendulum",
    "cartpole",
    "cartpole_old",
    "cleaner_top",
    "cleaner_top_old",
    "cli_render",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100, help="frames per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved timed runs per case")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument(
        "--old-models", default="ebb8e4a", help="git revision for the *_old cases ('' to skip)"
    )
    parser.add_argument(
        "--cases",
        default=",".join(CASES),
        help="comma-separated cases (inverted_pendulum is always measured: ratios need it)",
    )
    add_arguments(parser)
    args = parser.parse_args()
    names = ["inverted_pendulum"] + [
        c for c in args.cases.split(",") if c and c != "inverted_pendulum"
    ]
    unknown = [n for n in names if n not in CASES or (n.endswith("_old") and not args.old_models)]
    if unknown:
        raise SystemExit(f"unknown or unavailable cases: {', '.join(unknown)}")
    w, h = args.width, args.height
    spawn = multiprocessing.get_context("spawn")  # a fresh process: no inherited GL state
    with tempfile.TemporaryDirectory(prefix="robolab-bench-render-") as tmp:
        old = None
        if any(n.endswith("_old") for n in names):
            old = _old_models(args.old_models, Path(tmp))
        pipes, workers = {}, []
        for name in names:
            parent, child = spawn.Pipe()
            proc = spawn.Process(target=_worker, args=(child, name, w, h, old, Path(tmp)))
            proc.start()
            workers.append(proc)
            pipes[name] = parent
        try:
            for name in names:
                assert pipes[name].recv() == "ready"
            walls: dict[str, list[float]] = {n: [] for n in names}
            cpus: dict[str, list[float]] = {n: [] for n in names}
            for repeat in range(args.repeats):
                k = repeat % len(names)
                for name in names[k:] + names[:k]:
                    pipes[name].send(args.frames)
                    wall, cpu = pipes[name].recv()
                    walls[name].append(wall)
                    cpus[name].append(cpu)
        finally:
            for name in names:
                with contextlib.suppress(OSError):
                    pipes[name].send(None)
            for proc in workers:
                proc.join(timeout=30)
    for name in names:
        fps = [args.frames / t for t in walls[name]]
        ratios = [p / t for t, p in zip(walls[name], walls["inverted_pendulum"], strict=True)]
        record(
            "render",
            case=name,
            frames_per_s=round(statistics.median(fps), 2),
            frames_per_s_all=[round(f, 2) for f in fps],
            cpu_ms_per_frame=round(1000 * statistics.median(cpus[name]) / args.frames, 2),
            ratio_to_inverted_pendulum=round(statistics.median(ratios), 3),
            width=w,
            height=h,
            frames=args.frames,
            repeats=args.repeats,
            robolab=robolab.__version__,
            machine=platform.machine(),
        )


if __name__ == "__main__":
    main()
