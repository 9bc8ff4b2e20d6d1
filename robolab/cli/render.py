"""``robolab render``: any policy's episodes to a video (:func:`robolab.training.tasks.record_video`)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import (
    CLIError,
    add_env_settings,
    add_episode_seed,
    add_final,
    add_json,
    add_mode,
    add_trust,
    check_count,
    check_seed,
    env_settings,
    which,
)

# Videos of more episodes than this are several videos (each episode's frames are encoded).
MAX_RENDER_EPISODES = 1_000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="record episodes of a policy to a video (MP4 or GIF)")
    p.add_argument(
        "--env", default=None, help="environment id (default: the run's, or robolab/CartPole-v0)"
    )
    p.add_argument(
        "--policy",
        default="random",
        help="a run directory, a shipped policy (pretrained:NAME), or a built-in: random, lqr "
        "(cart-pole), boustrophedon, exact, bounce (cleaner)",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes to record")
    add_episode_seed(p)
    p.add_argument("--out", default="runs/render/video.mp4", help="output file, .mp4 or .gif")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--camera", default=None, help="camera name or index (default: the env's)")
    p.add_argument("--layout", default=None, help="room layout for the cleaner and grid envs")
    p.add_argument("--max-steps", type=int, default=None, help="end each episode after N steps")
    p.add_argument("--depth", action="store_true", help="record the depth image instead")
    p.add_argument("--no-overlay", action="store_true", help="no step/return text on frames")
    add_env_settings(p)
    add_final(p)
    add_mode(p)
    add_trust(p)
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.checks import MAX_EPISODE_STEPS
    from robolab.fileio import check_output
    from robolab.render import VIDEO_SUFFIXES, check_frame_size

    check_output(args.out, "file", suffixes=VIDEO_SUFFIXES)
    check_frame_size(args.width, args.height, what="video")  # before any GL setup
    check_count("--episodes", args.episodes, MAX_RENDER_EPISODES, "episodes in one video")
    check_count("--max-steps", args.max_steps, MAX_EPISODE_STEPS, "env steps per episode")
    check_seed(args.seed)
    # ``robolab render RUN`` as ``robolab evaluate RUN``: a positional without "=" is the policy.
    named = [o for o in args.overrides if "=" not in o]
    if named:
        if len(named) > 1 or args.policy != "random":
            raise CLIError(f"render one policy: --policy RUN or RUN, got {named + [args.policy]}")
        args.policy = named[0]
    stats = record(
        args.policy,
        args.out,
        env_id=args.env,
        layout=args.layout,
        env_kwargs=env_settings([o for o in args.overrides if "=" in o]),
        episodes=args.episodes,
        seed=args.seed,
        width=args.width,
        height=args.height,
        camera=args.camera,
        overlay=not args.no_overlay,
        depth=args.depth,
        max_steps=args.max_steps,
        which=which(args),
        trust_pickles=args.trust_pickles,
        deterministic=args.mode,
    )
    if args.json:
        print(json.dumps(stats))
        return 0
    returns = ", ".join(f"{r:.1f}" for r in stats["returns"])
    coverage = f"; coverage {stats['coverage']:.3f}" if "coverage" in stats else ""
    print(f"wrote {stats['path']} ({stats['frames']} frames; returns: {returns}{coverage})")
    return 0


def record(
    policy: str,
    out,
    *,
    env_id: str | None = None,
    layout: str | None = None,
    env_kwargs: dict | None = None,
    which: str = "best",
    trust_pickles: bool = False,
    seed: int = 0,
    deterministic: bool | None = None,
    **video,
) -> dict:
    """Resolve ``policy`` (:func:`robolab.training.policies.resolve`) and record its video."""
    from robolab.training.policies import resolve
    from robolab.training.tasks import record_video

    resolved = resolve(
        policy,
        env_id,
        layout=layout,
        env_kwargs=env_kwargs,
        which=which,
        trust_pickles=trust_pickles,
        seed=seed,
        deterministic=deterministic,
    )
    return record_video(resolved, out, seed=seed, **video)
